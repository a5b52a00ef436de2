"""The first peak of a noisy stress-ratio curve, and its global maximum, reported separately.

A DEM q/p(gamma) curve is noisy (about 0.007 per record in the measurement circle of the dense test)
and can rise again late (the dense test's circle q/p softens from 0.37 to 0.30 and climbs to 0.41 at
gamma 0.15), so its global maximum is not the peak that the paper's "peak at gamma = 0.09" means. The
first peak is found as follows (:func:`find_peaks`):

1. smooth: a local quadratic least-squares fit in a sliding window of ``window`` in gamma (default
   0.01 or 8 record spacings, whichever is larger; shifted to stay inside the data at the ends), whose
   value at the centre keeps a peak's height unbiased to second order;
2. noise: sigma = 1.4826 x the median absolute deviation of the raw curve from the smoothed one (robust
   to the few large jumps of a DEM curve);
3. first peak: the first interior local maximum of the smoothed curve after which it falls by at least
   ``drop`` before it exceeds that maximum again (a maximum with that right-hand prominence), where
   drop = max(``drop_factor`` x sigma, ``min_drop_fraction`` x the maximum), defaults 3 and 0.05,
   and which reaches at least ``min_height_fraction`` (default 0.5) of the smoothed curve's global
   maximum: an earlier, lower maximum is a transient of the start, not a peak strength (the loose
   test's top-wall tau/sigma wobbles about 0 for the first percent of strain, with drops of 0.05 at
   values near 0, and then rises to 0.17-0.20).

Why both: the fluctuations of a DEM stress ratio are correlated over strain ("red"), so their size
depends on the scale looked at. In the dense test (seeds 1-4) q/p scatters by 0.002-0.003 from one
record to the next, by 0.003 about a 0.01-window smooth, by 0.006-0.009 about a 0.02 one and by
0.010-0.015 about a 0.03 one; no single noise level separates softening from fluctuation. A 3-sigma
drop guards against white noise (a noise-only drop between two smoothed values of about 11 records
each scatters by about 0.65 sigma, so 3 sigma is about 4.6 of its standard deviations), and a peak is
asked to soften by 5% of its value (0.019 at q/p = 0.38), which is 6x the wiggles of the smoothed curve
and about 2-3x the fluctuation at twice the window: the early 0.005-0.01 wiggles on the way up are not
peaks, the softening of 0.03-0.12 that the dense runs show after their first peak is.

Without such a maximum (a curve that rises to the end, or only wiggles) there is no first peak
(``found`` False, NaN values) and the report says so; the global maximum is always given.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from simshear.analysis.dilatancy import window_slices

__all__ = ["Peaks", "find_peaks", "local_quadratic_smooth", "peak_window"]

DROP_FACTOR = 3.0
MIN_DROP_FRACTION = 0.05
MIN_HEIGHT_FRACTION = 0.5


def peak_window(x) -> float:
    """Default smoothing window (unit of x): 0.01 or 8 record spacings, whichever is larger, and at most
    half the range (a short run still gets centred windows)."""
    x = np.asarray(x, float)
    span = float(np.nanmax(x) - np.nanmin(x)) if x.size else 0.0
    dx = float(np.median(np.diff(x))) if x.size > 1 else 0.0
    w = max(0.01, 8.0 * dx)
    return min(w, 0.5 * span) if span > 0 else w


def local_quadratic_smooth(x, y, width: float) -> np.ndarray:
    """Value at each x (T,) of a least-squares quadratic fitted to the finite y within [x - w/2, x + w/2]
    (shifted to stay inside the data at the ends); NaN where a window has fewer than 4 points.
    x non-decreasing."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if x.ndim != 1 or y.shape != x.shape:
        raise ValueError("x and y must be (T,) arrays of equal length")
    if not (math.isfinite(width) and width > 0):
        raise ValueError("width must be positive")
    out = np.full(x.size, np.nan)
    good = np.isfinite(x) & np.isfinite(y)
    xg, yg = x[good], y[good]
    if xg.size < 4:
        return out
    if np.any(np.diff(xg) < 0):
        raise ValueError("x must be non-decreasing")
    starts, ends = window_slices(x, xg, width, xg[0], xg[-1])
    for k in range(x.size):
        if not np.isfinite(x[k]):
            continue
        a, b = int(starts[k]), int(ends[k])
        if b - a < 4:
            continue
        u = (xg[a:b] - x[k]) / width
        coef, *_ = np.linalg.lstsq(np.vander(u, 3, increasing=True), yg[a:b], rcond=None)
        out[k] = coef[0]
    return out


@dataclass(frozen=True)
class Peaks:
    """First peak and global maximum of a curve y(x).

    found: whether a first peak exists; first_x, first_y: its position and SMOOTHED value (NaN if not
    found), first_y_raw: the raw value at that record; drop_x: where the smoothed curve has fallen by
    ``drop`` below it (the evidence of softening); max_x, max_y: the raw global maximum; window,
    noise, drop: the smoothing window (unit of x), the noise sigma and the drop required (unit of y).
    """

    found: bool
    first_x: float
    first_y: float
    first_y_raw: float
    drop_x: float
    max_x: float
    max_y: float
    window: float
    noise: float
    drop: float

    def as_dict(self) -> dict:
        return asdict(self)


def find_peaks(
    x, y, window: float | None = None, drop_factor: float = DROP_FACTOR,
    min_drop_fraction: float = MIN_DROP_FRACTION, min_height_fraction: float = MIN_HEIGHT_FRACTION,
) -> Peaks:  # fmt: skip
    """First peak (module docstring) and global maximum of y (T,) over x (T,) (non-decreasing, e.g. the
    shear strain). ``window`` in the unit of x (default :func:`peak_window`); a maximum v is a peak
    when the smoothed curve then falls by max(``drop_factor`` x noise sigma, ``min_drop_fraction`` x |v|)
    before exceeding v again, and v >= ``min_height_fraction`` x the smoothed global maximum (when that
    is positive). ``drop`` in the result is the 3-sigma part (the fraction part depends on the peak)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    nan = math.nan
    good = np.isfinite(x) & np.isfinite(y)
    if not good.any():
        return Peaks(False, nan, nan, nan, nan, nan, nan, nan, nan, nan)
    kmax = int(np.flatnonzero(good)[np.argmax(y[good])])
    w = peak_window(x[good]) if window is None else float(window)
    ys = local_quadratic_smooth(x, y, w)
    ok = np.isfinite(ys) & good
    resid = (y - ys)[ok]
    noise = float(1.4826 * np.median(np.abs(resid - np.median(resid)))) if resid.size else nan
    drop = drop_factor * noise
    first = drop_at = None
    if math.isfinite(drop):
        idx = np.flatnonzero(ok)
        v = ys[idx]
        top = float(np.max(v)) if v.size else nan
        floor = min_height_fraction * top if top > 0 else -np.inf
        for m in range(1, v.size - 1):
            if not (v[m] >= v[m - 1] and v[m] > v[m + 1]) or v[m] < floor:
                continue
            after = v[m + 1 :]
            above = np.flatnonzero(after > v[m])
            stop = above[0] if above.size else after.size  # the curve exceeds the maximum again here
            need = max(drop, min_drop_fraction * abs(v[m]))
            fell = np.flatnonzero(after[:stop] <= v[m] - need)
            if fell.size:
                first, drop_at = idx[m], idx[m + 1 + fell[0]]
                break
    if first is None:
        return Peaks(False, nan, nan, nan, nan, float(x[kmax]), float(y[kmax]), w, noise, drop)
    return Peaks(
        True, float(x[first]), float(ys[first]), float(y[first]), float(x[drop_at]),
        float(x[kmax]), float(y[kmax]), w, noise, drop,
    )  # fmt: skip
