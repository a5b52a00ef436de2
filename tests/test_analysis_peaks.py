"""The first-peak finder (simshear.analysis.peaks) on curves with a known first peak.

The curve: a rise to a quadratic first peak 0.40 at gamma = 0.03 (curvature y'' = -400), softening to
0.32, a plateau, then a late rise to 0.45 at 0.15, above the first peak (as the dense circle q/p does).
Records every 1e-3 like a run file, white noise sigma = 0.005. Tolerance on the peak's position: the
smoothed slope's standard error at the peak is sigma sqrt(12 / (n w^2)) = 0.52 for n = 11 points in
w = 0.01, so the zero of the slope scatters by 0.52 / 400 = 1.3e-3; 0.005 is about 4 of those (the
record spacing adds 0.5e-3). On the height: the smoothed value scatters by about 0.45 sigma; 0.01 is
more than 4 of those.
"""

import numpy as np
import pytest

from simshear.analysis.peaks import find_peaks, local_quadratic_smooth, peak_window

G = np.round(np.arange(0.0, 0.1505, 0.001), 6)
SIGMA = 0.005


def _curve(g=G):
    y = np.where(g < 0.01, 32.0 * g, 0.40 - 200.0 * (g - 0.03) ** 2)
    y = np.where(g > 0.05, 0.32, y)
    return np.where(g > 0.09, 0.32 + (0.45 - 0.32) * (g - 0.09) / 0.06, y)


@pytest.mark.parametrize("seed", range(20))
def test_first_peak_found_despite_late_rise(seed):
    rng = np.random.default_rng(seed)
    y = _curve() + SIGMA * rng.standard_normal(G.size)
    p = find_peaks(G, y)
    assert p.found
    assert p.first_x == pytest.approx(0.03, abs=0.005)
    assert p.first_y == pytest.approx(0.40, abs=0.01)
    assert p.first_y_raw == pytest.approx(y[np.argmin(np.abs(G - p.first_x))])
    # the global maximum is the late rise, reported separately
    assert p.max_x >= 0.14 and p.max_y == pytest.approx(0.45, abs=4 * SIGMA)
    # softening by 5% of 0.40 = 0.02 is reached on the way down, well before the plateau at 0.32
    assert 0.03 < p.drop_x < 0.05
    # the noise estimate is the white noise (MAD of the residuals; within 25% for 151 points)
    assert p.noise == pytest.approx(SIGMA, rel=0.25)


def test_noiseless_peak_is_exact():
    p = find_peaks(G, _curve())
    assert p.found and p.first_x == pytest.approx(0.03, abs=1e-9)
    assert p.first_y == pytest.approx(0.40, abs=1e-9)  # a local quadratic reproduces the quadratic


@pytest.mark.parametrize("seed", range(20))
def test_no_false_peak_on_a_rising_or_flat_curve(seed):
    rng = np.random.default_rng(100 + seed)
    rising = 0.4 * np.tanh(G / 0.02) + 0.2 * G
    flat = np.where(G < 0.01, 35.0 * G, 0.35)
    for y in (rising, flat):
        p = find_peaks(G, y + SIGMA * rng.standard_normal(G.size))
        assert not p.found and np.isnan(p.first_x)
        assert np.isfinite(p.max_x)


def test_small_early_wiggle_is_not_the_peak():
    # a 0.01 bump on the way up (2.5% of the peak) must not be taken for the first peak
    y = _curve() + 0.01 * np.exp(-(((G - 0.012) / 0.002) ** 2))
    p = find_peaks(G, y)
    assert p.found and p.first_x == pytest.approx(0.03, abs=0.002)


def test_early_transient_near_zero_is_not_the_peak():
    """A stress ratio that wobbles about 0 at the start (one period of 0.04 sin over gamma < 0.02: a
    maximum of 0.04, then a drop of 0.08) before it rises to its real peak of about 0.40 and softens:
    the transient is below half the maximum, so it is not a peak strength."""
    rise = 0.40 / (1.0 + np.exp(-(G - 0.028) / 0.002))
    dip = 0.08 * np.exp(-(((G - 0.06) / 0.012) ** 2))
    wobble = np.where(G < 0.02, 0.04 * np.sin(2 * np.pi * G / 0.02), 0.0)
    y = rise - dip + wobble
    p = find_peaks(G, y)
    assert p.found and 0.03 < p.first_x < 0.045 and p.first_y > 0.35
    raw = find_peaks(G, y, min_height_fraction=0.0)  # without the height criterion it would be taken
    assert raw.found and raw.first_x < 0.01


def test_smoother_and_window():
    assert peak_window(G) == pytest.approx(0.01)
    assert peak_window(np.linspace(0, 0.01, 11)) == pytest.approx(0.005)  # half the range at most
    x = np.linspace(0, 1, 50)
    np.testing.assert_allclose(
        local_quadratic_smooth(x, 1 + 2 * x - 3 * x**2, 0.2), 1 + 2 * x - 3 * x**2, atol=1e-12
    )
    p = find_peaks(G, np.full(G.size, np.nan))
    assert not p.found and np.isnan(p.max_x)
    with pytest.raises(ValueError):
        local_quadratic_smooth(x, x[:-1], 0.1)
