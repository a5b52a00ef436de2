"""The paper's whole analysis of one or several run files: tables, a summary and Figs 4, 5, 7-13.

This is what ``simshear analyze | fabric | qp | dilatancy`` run; each command is one call of
:func:`analyze_runs`. The mathematics lives in the sibling modules (``tensors``: Eqs 1, 2, 15;
``fabric``: Eqs 3-8; ``stress_fabric``: Eqs 14, 16; ``dilatancy``: Eqs 21, 22); this module only reads
run files, lines the series up, chooses windows and frames, and writes files.

Output layout (``DIR``, default ``<run stem>_analysis`` beside the first run file):

- one run: ``DIR/series.csv``, ``DIR/fabric_frames.csv``, ``DIR/summary.json`` and the figures
  ``DIR/fig04_stress_strain.png`` ... ``DIR/fig13_stress_dilatancy.png``;
- several runs: the same per-run files in ``DIR/<label>/`` (label = the config's ``name``, made unique
  with a suffix ``-2``, ``-3``... if two runs share it), the overlaid Figs 4, 10, 12, 13 in ``DIR/``, and
  ``DIR/summary.json`` holding ``{"runs": {label: summary}}``.

Where the numbers come from (repeated in ``summary.json`` under ``"sources"``):

- q/p, p, theta_sigma: the PFC measurement-circle stress (``stress`` series); tau/sigma: the top wall;
- eps_v: from the specimen height (compression positive); eps_s: accumulated from the wall-based strain
  increments, d eps_s = sqrt(d gamma^2 + d eps_v^2), which is Eq (17)'s measure
  sqrt((de_xx - de_yy)^2 + (2 de_xy)^2) with a constant width. These are TOTAL strains: the elastic part
  is small (kn/p ~ 770) but not zero, mostly in the first percent of shear;
- d eps_v/d eps_s: :func:`simshear.analysis.dilatancy.local_derivative` (local quadratic) in a window of
  :func:`derivative_window` in eps_s; theta_eps for Eq (21): the major direction of the circle strain rate
  averaged over the same window (the raw per-record direction is noisy: it is in series.csv too);
- fabric: the 10-degree series stored in the file when ``bins == 10`` and they exist, otherwise
  recomputed from the frames (then the fabric columns of series.csv are filled only at the records of
  the frames, NaN elsewhere, and the summary says so).
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from simshear.analysis import dilatancy as dil
from simshear.analysis.fabric import FabricResult, analyse_fabric
from simshear.analysis.stress_fabric import stress_ratio_eq14, stress_ratio_eq16, stress_ratio_vector
from simshear.analysis.tensors import (
    major_direction,
    mean_stress,
    mobilised_friction_angle,
    non_coaxiality,
    stress_ratio,
)
from simshear.errors import ConfigError, RunFileError
from simshear.io.hdf5 import Run, read_run

__all__ = [
    "AnalysisResult",
    "RunAnalysis",
    "SeriesTable",
    "analyze_run",
    "analyze_runs",
    "derivative_window",
    "fabric_frames",
    "frame_fabric",
    "inertial_number",
    "observables",
    "parse_options",
    "run_label",
    "run_status",
    "select_frames",
    "series_table",
    "summarize",
    "write_figures",
    "write_series_csv",
]

PARTS = ("series", "fabric", "qp", "dilatancy")
FORMATS = ("png", "pdf", "svg")
REGIONS = ("circle", "all")
ESTIMATORS = ("binned", "tensor")
FABRIC_COLUMNS = ("a", "theta_a", "a_n", "theta_n", "a_t", "theta_t", "f0")  # as in the run file
STORED_BIN_DEG = 10.0  # bin width of the fabric series written by the simple-shear scene
# Quasi-static bound on the inertial number: below ~1e-3 the stress ratio of a sheared granular material
# no longer depends on the shear rate (GDR MiDi, Eur. Phys. J. E 14, 341-365, 2004), so a run above it
# is not comparable with the paper's (quasi-static) test.
QUASI_STATIC_I = 1e-3
FIGURE_DPI = 100
# Top wall index in the simple-shear scene (bottom 0, left 1, right 2, top 3).
_BOTTOM, _LEFT, _TOP = 0, 1, 3

_DEG_COLUMNS = {
    "theta_sigma",
    "theta_strain_rate",
    "theta_strain_rate_window",
    "theta_boundary_strain_rate",
    "non_coaxiality",
    "phi_mobilised",
}
_DEG_COLUMNS |= {f"{c}{s}" for c in ("theta_a", "theta_n", "theta_t") for s in ("", "_tensor")}


# ---------------------------------------------------------------------------------------------
# Options


def parse_options(
    strains: str = "0,0.04,0.09,0.13",
    bins: float = 10.0,
    region: str = "circle",
    formats: Sequence[str] = ("png",),
) -> dict[str, Any]:
    """Validate the command-line options; returns ``dict(strains=tuple, bins=float, region=str,
    formats=tuple)``. Raises :class:`ConfigError` naming the option, the value and what is allowed.

    strains: comma-separated shear strains (-) of the rose diagrams, finite and >= 0;
    bins: bin width [deg] of the distributions, must divide 180 (e.g. 5, 10, 15, 20, 30);
    region: 'circle' (contacts whose point lies in the measurement circle) or 'all';
    formats: figure formats among png, pdf, svg (repeats removed, order kept).
    """
    problems = []
    vals: list[float] = []
    for item in str(strains).split(","):
        item = item.strip()
        try:
            v = float(item)
        except ValueError:
            problems.append(
                f"--strains {strains!r}: {item!r} is not a number; allowed: comma-separated strains >= 0"
            )
            continue
        if not math.isfinite(v) or v < 0:
            problems.append(
                f"--strains {strains!r}: {item} is not allowed; allowed: finite shear strains >= 0"
            )
        else:
            vals.append(v)
    if not vals and not problems:
        problems.append(f"--strains {strains!r}: no strain given; allowed: e.g. 0,0.04,0.09,0.13")
    try:
        b = float(bins)
    except (TypeError, ValueError):
        b = math.nan
    n_half = 180.0 / b if (math.isfinite(b) and b > 0) else math.nan
    if not (math.isfinite(n_half) and abs(n_half - round(n_half)) < 1e-9 and round(n_half) >= 3):
        problems.append(
            f"--bins {bins}: the bin width [deg] must divide 180 into at least 3 bins; "
            "allowed: e.g. 5, 6, 9, 10, 12, 15, 18, 20, 30, 36, 45, 60"
        )
    if region not in REGIONS:
        problems.append(f"--region {region!r}: allowed: {', '.join(REGIONS)}")
    fmts: list[str] = []
    for f in formats or ["png"]:
        f = str(f).lower().lstrip(".")
        if f not in FORMATS:
            problems.append(f"--format {f!r}: allowed: {', '.join(FORMATS)}")
        elif f not in fmts:
            fmts.append(f)
    if problems:
        raise ConfigError(problems, "options")
    return {"strains": tuple(vals), "bins": b, "region": region, "formats": tuple(fmts)}


# ---------------------------------------------------------------------------------------------
# Reading a run


def run_label(run: Run) -> str:
    """The run's name from its config (the file stem if the config cannot be read)."""
    try:
        return str(run.config.name)
    except Exception:  # a config of an older schema still leaves the data readable
        return run.path.stem


def observables(run: Run) -> dict[str, np.ndarray]:
    """The run's series cut to the length of the shortest one (T,) or (T, ...).

    A run killed between writing two datasets (or a file truncated by hand) can hold observables of
    unequal length; every record kept here has all of them.
    """
    s = run.series
    if not s:
        return {}
    T = min(len(v) for v in s.values())
    return {k: np.asarray(v[:T]) for k, v in s.items()}


def run_status(run: Run) -> dict[str, Any]:
    """``state`` (complete / running / interrupted / failed), ``complete`` (bool), ``message``,
    ``records`` (T), ``stopped_at_strain`` (last recorded shear strain, NaN without one),
    ``target_strain`` (from the config, NaN if unknown) and a one-line ``text``."""
    st = dict(run.status)
    obs = observables(run)
    T = len(obs.get("time", ()))
    gamma = obs.get("shear_strain")
    last = float(gamma[-1]) if gamma is not None and len(gamma) else math.nan
    target = math.nan
    try:
        target = float(run.config.shear.target_shear_strain)
    except Exception:
        pass
    state = str(st.get("state", "unknown"))
    # a file whose status says complete but whose series stop short of the target was cut afterwards
    truncated = state == "complete" and math.isfinite(target) and math.isfinite(last) and last < target - 1e-3
    complete = state == "complete" and not truncated
    where = (
        f"gamma = {last:.4g}"
        if math.isfinite(last)
        else f"t = {float(obs['time'][-1]):.4g} s"
        if T
        else "no record"
    )
    if complete:
        text = f"complete ({T} records, to {where})"
    else:
        why = "its series end early" if truncated else state
        msg = f": {st['message']}" if st.get("message") else ""
        text = f"NOT complete ({why}{msg}); analysed up to where it stopped, {where} ({T} records)"
    return {
        "state": "truncated" if truncated else state,
        "complete": bool(complete),
        "message": str(st.get("message", "")),
        "records": T,
        "stopped_at_strain": last,
        "target_strain": target,
        "text": text,
    }


def _frame_centre(walls: np.ndarray, width: float) -> np.ndarray:
    """Centre [m] of the parallelogram bounded by the walls of a frame (W, 2, 2) = (p0, p1) endpoints,
    as in ``simple_shear.specimen_corners`` (the measurement circle is centred there)."""
    p0, p1 = walls[:, 0], walls[:, 1]
    h = p0[_TOP, 1] - p0[_BOTTOM, 1]
    d = p1[_LEFT] - p0[_LEFT]
    t = d[0] / d[1]
    x0 = p0[_LEFT, 0]
    return np.array([x0 + 0.5 * width + 0.5 * h * t, p0[_BOTTOM, 1] + 0.5 * h])


def frame_fabric(run: Run, k: int, bins: float = 10.0, region: str = "circle") -> FabricResult:
    """Distributions and both fits (:func:`analyse_fabric`) of frame ``k``'s particle-particle contacts,
    in the measurement circle (contact point inside, as the stored series) or in the whole specimen."""
    fr = run.frame(k)
    c = fr.contacts
    mask = None
    if region == "circle":
        cfg = run.config
        centre = _frame_centre(fr.walls, cfg.specimen.width)
        R = cfg.measurement.circle_radius
        mask = np.sum((c["point"] - centre) ** 2, axis=1) <= R * R
    return analyse_fabric(c["normal"], c["fn"], c["ft"], c["j"], mask=mask, bin_deg=bins)


def fabric_frames(
    run: Run, bins: float = 10.0, region: str = "circle"
) -> list[tuple[int, float, FabricResult | None]]:
    """(frame index, shear strain, :class:`FabricResult` or None if it has too few contacts) per frame."""
    out = []
    strains = run.frame_strains()
    for k in range(run.n_frames):
        try:
            fab = frame_fabric(run, k, bins, region)
        except ValueError:  # no contact selected, or a >= 1
            fab = None
        out.append((k, float(strains[k]) if k < len(strains) else math.nan, fab))
    return out


def select_frames(frame_strains: np.ndarray, requested: Sequence[float]) -> list[tuple[float, int, float]]:
    """For each requested strain, (requested, index of the nearest frame, that frame's strain)."""
    fs = np.asarray(frame_strains, float)
    out = []
    for s in requested:
        if fs.size == 0:
            break
        k = int(np.nanargmin(np.abs(fs - s)))
        out.append((float(s), k, float(fs[k])))
    return out


def derivative_window(strain: np.ndarray) -> float:
    """Width (in eps_s) of the dilatancy-rate window: 0.01 or 8 record spacings, whichever is larger,
    and at most half the strain range (so that a short run still gets centred windows)."""
    x = np.asarray(strain, float)
    span = float(np.nanmax(x) - np.nanmin(x)) if x.size else 0.0
    dx = float(np.median(np.diff(x))) if x.size > 1 else 0.0
    w = max(0.01, 8.0 * dx)
    return min(w, 0.5 * span) if span > 0 else w


def _window_mean(x: np.ndarray, y: np.ndarray, width: float) -> np.ndarray:
    """Mean of y (T, ...) over the samples with |x - x_k| <= width/2, for each k."""
    out = np.empty_like(y, dtype=float)
    lo = np.searchsorted(x, x - 0.5 * width, side="left")
    hi = np.searchsorted(x, x + 0.5 * width, side="right")
    for k in range(x.size):
        out[k] = np.nanmean(y[lo[k] : max(hi[k], lo[k] + 1)], axis=0)
    return out


def run_inertial_number(run: Run, gamma, time, p) -> dict[str, Any]:
    """The shear's inertial number from a run's series (shear strain, time [s], mean stress p [Pa]):
    mean rate over the series, mean diameter of the disks (by number), the config's density. A dict
    with I, its ingredients, and a `warning` when I >= QUASI_STATIC_I."""
    cfg = run.config
    rho = float(cfg.material.density)
    r = (
        run.frame(0).particles["radius"]
        if run.n_frames
        else np.repeat(cfg.specimen.radii, cfg.specimen.counts)
    )
    d_mean = 2.0 * float(np.mean(r))
    gamma, time = np.asarray(gamma, dtype=float), np.asarray(time, dtype=float)
    ok = len(gamma) > 1 and time[-1] > time[0]
    g_rate = float((gamma[-1] - gamma[0]) / (time[-1] - time[0])) if ok else math.nan
    p_mean = float(np.nanmean(p)) if len(p) else math.nan
    I = inertial_number(g_rate, d_mean, rho, p_mean)
    res = {
        "I": I, "shear_rate": g_rate, "mean_diameter": d_mean, "density": rho, "mean_stress": p_mean,
        "formula": "I = gamma_dot * d_mean * sqrt(rho / p)",
        "comment": "quasi-static if I < 1e-3 (GDR MiDi 2004: below it q/p does not depend on the shear rate)",
    }  # fmt: skip
    if not I < QUASI_STATIC_I:
        res["warning"] = (
            f"inertial number I = {I:.3g} >= {QUASI_STATIC_I:g}: the shear is not quasi-static "
            "(lower shear.side_wall_rate / shear.top_velocity or material.density)"
        )
    return res


def inertial_number(gamma_rate: float, d_mean: float, density: float, p: float) -> float:
    """I = gamma_dot d sqrt(rho / p) (-): shear rate [1/s], mean diameter [m], density [kg/m^3], mean
    stress [Pa]. Quasi-static below ~1e-3 (:data:`QUASI_STATIC_I`)."""
    return float(gamma_rate * d_mean * math.sqrt(density / p)) if p > 0 else math.nan


# ---------------------------------------------------------------------------------------------
# The series table


@dataclass
class SeriesTable:
    """One row per series record: ``columns`` name -> (T,) array (angles in RADIANS here; series.csv
    writes them in degrees). ``meta`` says where things came from (window, M, fabric source...)."""

    columns: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    @property
    def n_rows(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0


def _flat_columns(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Every observable as (T,) columns: vectors and tensors become name_0, name_1, ... (C order)."""
    cols: dict[str, np.ndarray] = {}
    for name in [k for k in ("time", "step") if k in obs] + sorted(
        k for k in obs if k not in ("time", "step")
    ):
        v = np.asarray(obs[name])
        if v.ndim == 1:
            cols[name] = v.astype(float) if v.dtype.kind in "biuf" else v
        elif v.dtype.kind in "biuf":
            flat = v.reshape(v.shape[0], -1)
            for j in range(flat.shape[1]):
                idx = np.unravel_index(j, v.shape[1:])
                cols[name + "_" + "".join(str(i) for i in idx)] = flat[:, j].astype(float)
    return cols


def series_table(
    run: Run,
    region: str = "circle",
    estimator: str = "binned",
    bins: float = STORED_BIN_DEG,
    frames: list | None = None,
) -> SeriesTable:
    """The analysis series of a simple-shear run, one row per record (see the module docstring).

    Columns (angles in rad): time [s], step, shear_strain, volumetric_strain, shear_strain_eps_s (eps_s),
    p [Pa], q [Pa], stress_ratio (q/p), sin_phi, phi_mobilised, boundary_stress_ratio (tau/sigma, top wall),
    theta_sigma, theta_strain_rate (raw, circle), theta_strain_rate_window (window-averaged tensor),
    theta_boundary_strain_rate, non_coaxiality (theta_sigma - theta_strain_rate_window), the fabric
    columns a ... f0 of ``estimator`` and the same with suffix ``_tensor`` / ``_binned`` for both,
    qp_eq14, qp_eq16, qp_vector, dilatancy_rate (d eps_v/d eps_s), dilatancy_rate_stderr,
    dilatancy_eq21, dilatancy_eq22, coordination_number, sliding_fraction, void_ratio, top_normal_stress,
    top_shear_stress [Pa], energy_error_relative (error / boundary work).
    ``frames``: a precomputed :func:`fabric_frames` list (recomputed when needed otherwise).
    """
    if region not in REGIONS:
        raise ValueError(f"region must be one of {REGIONS}, got {region!r}")
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {ESTIMATORS}, got {estimator!r}")
    obs = observables(run)
    need = ("shear_strain", "volumetric_strain", "stress", "strain_rate")
    missing = [k for k in need if k not in obs]
    if missing:
        raise RunFileError(f"{run.path}: no {', '.join(missing)} series; not a simple-shear run file")
    notes: list[str] = []
    meta: dict[str, Any] = {}
    t = obs["time"].astype(float)
    gamma = obs["shear_strain"].astype(float)
    eps_v = obs["volumetric_strain"].astype(float)
    sigma = obs["stress"].astype(float)
    rate = obs["strain_rate"].astype(float)
    T = t.size
    cols: dict[str, np.ndarray] = {"time": t, "step": obs["step"].astype(float)}
    cols["shear_strain"] = gamma
    cols["volumetric_strain"] = eps_v
    d_eps_s = np.hypot(np.diff(gamma), np.diff(eps_v))
    eps_s = np.concatenate([[0.0], np.cumsum(d_eps_s)]) if T else np.zeros(0)
    cols["shear_strain_eps_s"] = eps_s
    cols["p"] = mean_stress(sigma)
    qp = stress_ratio(sigma)
    cols["q"] = qp * cols["p"]
    cols["stress_ratio"] = qp
    cols["sin_phi"] = qp
    cols["phi_mobilised"] = mobilised_friction_angle(sigma)
    if "top_normal_stress" in obs and "top_shear_stress" in obs:
        with np.errstate(divide="ignore", invalid="ignore"):
            cols["boundary_stress_ratio"] = obs["top_shear_stress"] / obs["top_normal_stress"]
    else:
        cols["boundary_stress_ratio"] = np.full(T, np.nan)
    ts = major_direction(sigma)
    cols["theta_sigma"] = ts
    cols["theta_strain_rate"] = major_direction(rate)
    width = derivative_window(eps_s)
    meta["derivative_window_eps_s"] = width
    te = major_direction(_window_mean(eps_s, rate, width)) if T else np.zeros(0)
    cols["theta_strain_rate_window"] = te
    if "boundary_strain_rate" in obs:
        cols["theta_boundary_strain_rate"] = major_direction(obs["boundary_strain_rate"].astype(float))
    else:
        cols["theta_boundary_strain_rate"] = np.full(T, np.nan)
    cols["non_coaxiality"] = non_coaxiality(ts, te)

    # ---- fabric
    key = f"fabric_{region}"
    stored = key in obs and f"{key}_tensor" in obs
    fab: dict[str, np.ndarray] = {}
    if stored and bins == STORED_BIN_DEG:
        for suffix, name in (("", key), ("_tensor", f"{key}_tensor")):
            v = obs[name].astype(float)
            for j, c in enumerate(FABRIC_COLUMNS):
                fab[c + suffix] = v[:, j]
        meta["fabric_source"] = f"series stored in the run file ({key}, {key}_tensor; 10-degree bins)"
    else:
        why = (
            f"--bins {bins:g} differs from the stored {STORED_BIN_DEG:g}-degree series"
            if stored
            else "the run file holds no fabric series"
        )
        if frames is None:
            frames = fabric_frames(run, bins, region)
        fab, resid = _fabric_cols_from(frames, run, obs)
        fab.update(resid)
        meta["fabric_source"] = (
            f"frames ({why}): fabric columns only at the records of the {run.n_frames} frames"
        )
        notes.append(f"fabric series columns come from the frames ({why}); NaN between frames")
        if stored:
            # the tensor estimator does not depend on the bins: keep the stored per-record series
            v = obs[f"{key}_tensor"].astype(float)
            for j, c in enumerate(FABRIC_COLUMNS):
                fab[c + "_tensor"] = v[:, j]
            meta["fabric_source"] += "; tensor estimator (bin-independent) from the stored series"
    for c in FABRIC_COLUMNS:
        fab[c + "_binned"] = fab[c]
    chosen = "" if estimator == "binned" else "_tensor"
    for c in FABRIC_COLUMNS:
        cols[c] = fab[c + chosen]
    for k, v in fab.items():
        if k not in cols:
            cols[k] = v
    meta["estimator"] = estimator
    meta["region"] = region
    meta["bins_deg"] = bins

    # ---- stress-force-fabric (Eqs 14, 16)
    A = [cols[c] for c in ("a", "theta_a", "a_n", "theta_n", "a_t", "theta_t")]
    cols["qp_eq14"] = stress_ratio_eq14(*A, ts)
    cols["qp_eq16"] = stress_ratio_eq16(cols["a"], cols["a_n"], cols["a_t"])
    cols["qp_vector"] = stress_ratio_vector(*A)[0]

    # ---- stress-dilatancy (Eqs 21, 22)
    skip = min(0.01, 0.2 * float(np.nanmax(gamma))) if T else 0.0
    meta["dilatancy_compare_from_gamma"] = skip
    if T >= 5 and np.nanmax(eps_s) > 0:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sd = dil.stress_dilatancy(eps_s, eps_v, qp, ts, te, width=width, order=2, mask=gamma >= skip)
        for w in caught:
            notes.append(str(w.message))
        cols["dilatancy_rate"] = sd.rate
        cols["dilatancy_rate_stderr"] = sd.rate_stderr
        cols["dilatancy_eq21"] = sd.eq21
        cols["dilatancy_eq22"] = sd.eq22
        crit = sd.critical
        how = (
            f"mean q/p over the {crit.n_samples} records with |d eps_v/d eps_s| <= 0.05 in the last 20% of eps_s "
            f"(from {crit.strain_from:.4g})"
            if crit.method == "rate"
            else f"critical state NOT reached (fewer than 5 records with |d eps_v/d eps_s| <= 0.05 in the last "
            f"20% of eps_s): mean q/p over the last 20% (eps_s >= {crit.strain_from:.4g}, {crit.n_samples} records)"
        )
        meta["critical"] = {
            "M": crit.M,
            "method": crit.method,
            "reached": crit.reached,
            "how": how,
            "spread": crit.spread,
        }
        meta["mae_eq21"], meta["mae_eq22"] = sd.mae21, sd.mae22
        # diagnostic when the run has not reached its critical state: the M that fits each relation best
        # (the median minimises the mean absolute error), so the SHAPE of Eqs 21 and 22 can be compared
        use = sd.mask
        if use.any():
            cos2 = np.cos(2.0 * (ts - te))
            m21 = float(np.median(sd.rate[use] + qp[use] * cos2[use]))
            m22 = float(np.median(sd.rate[use] + qp[use]))
            meta["best_fit_M"] = {
                "M_eq21": m21, "mae_eq21": _mae(dil.eq21(m21, qp, ts, te), sd.rate, use),
                "M_eq22": m22, "mae_eq22": _mae(dil.eq22(m22, qp), sd.rate, use),
                "comment": "M fitted to the DEM rate (median), a diagnostic only: not the critical state",
            }  # fmt: skip
    else:
        for c in ("dilatancy_rate", "dilatancy_rate_stderr", "dilatancy_eq21", "dilatancy_eq22"):
            cols[c] = np.full(T, np.nan)
        meta["critical"] = {
            "M": math.nan,
            "method": "none",
            "reached": None,
            "how": "too few records",
            "spread": math.nan,
        }
        meta["mae_eq21"] = meta["mae_eq22"] = math.nan
        notes.append("too few records (or no shear) for a dilatancy rate")

    for c in (
        "coordination_number",
        "sliding_fraction",
        "void_ratio",
        "top_normal_stress",
        "top_shear_stress",
    ):
        cols[c] = obs[c].astype(float) if c in obs else np.full(T, np.nan)
    if "energy_error" in obs and "energy_boundary_work" in obs:
        bw = obs["energy_boundary_work"].astype(float)
        with np.errstate(divide="ignore", invalid="ignore"):
            cols["energy_error_relative"] = np.where(
                bw != 0, obs["energy_error"] / np.where(bw != 0, bw, 1), np.nan
            )
    return SeriesTable(cols, meta, notes)


def _fabric_cols_from(frames, run, obs):
    """Fabric columns (T,) of both estimators and their fit residuals from a :func:`fabric_frames`
    list, at the record nearest each frame (NaN elsewhere)."""
    T = len(obs["time"])
    cols = {f"{c}{s}": np.full(T, np.nan) for c in FABRIC_COLUMNS for s in ("", "_tensor")}
    resid = {
        f"{r}{s}": np.full(T, np.nan)
        for r in ("residual_E", "residual_fn", "residual_ft")
        for s in ("", "_tensor")
    }
    import h5py

    with h5py.File(run.path, "r") as f:
        ftimes = f["particles/all/position/time"][()] if "particles/all/position" in f else np.zeros(0)
    t = obs["time"]
    half = 0.5 * (np.median(np.diff(t)) if T > 1 else np.inf)
    for k, _, fab in frames:
        if fab is None or k >= len(ftimes) or T == 0:
            continue
        i = int(np.argmin(np.abs(t - ftimes[k])))
        if abs(t[i] - ftimes[k]) > half:
            continue
        for est, suffix in (("binned", ""), ("tensor", "_tensor")):
            an = fab.estimator(est)
            for c in FABRIC_COLUMNS:
                cols[c + suffix][i] = getattr(an, c)
            for r in ("residual_E", "residual_fn", "residual_ft"):
                resid[r + suffix][i] = getattr(an, r)
    return cols, resid


def write_series_csv(
    columns: dict[str, np.ndarray], path: Path, first: Sequence[str] = (), degrees=None
) -> Path:
    """Write (T,) columns as CSV, one row per record; the angle columns (``degrees``, default
    :data:`_DEG_COLUMNS`, given in rad) in degrees, the others as stored (SI). ``first``: columns first."""
    degrees = _DEG_COLUMNS if degrees is None else set(degrees)
    names = [c for c in first if c in columns] + [c for c in columns if c not in first]
    data = []
    for c in names:
        v = np.asarray(columns[c], dtype=float)
        data.append(np.degrees(v) if c in degrees else v)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*data, strict=True):
            w.writerow(["" if not np.isfinite(x) else repr(float(x)) for x in row])
    return path


SERIES_FIRST = (
    "time", "step", "shear_strain", "volumetric_strain", "shear_strain_eps_s", "p", "q", "stress_ratio",
    "sin_phi", "boundary_stress_ratio", "theta_sigma", "theta_strain_rate", "theta_strain_rate_window",
    "theta_boundary_strain_rate", "non_coaxiality", "a", "theta_a", "a_n", "theta_n", "a_t", "theta_t", "f0",
    "qp_eq14", "qp_eq16", "qp_vector", "dilatancy_rate", "dilatancy_eq21", "dilatancy_eq22",
    "coordination_number",
)  # fmt: skip


def _fabric_frames_csv(frames, path: Path) -> Path:
    cols: dict[str, list] = {"frame": [], "shear_strain": [], "n_contacts": []}
    keys = [*FABRIC_COLUMNS, "residual_E", "residual_fn", "residual_ft", "se_a", "se_theta_a", "se_a_n",
            "se_theta_n", "se_a_t", "se_theta_t"]  # fmt: skip
    for est in ESTIMATORS:
        for k in keys:
            cols[f"{k}_{est}"] = []
    for k, g, fab in frames:
        cols["frame"].append(k)
        cols["shear_strain"].append(g)
        cols["n_contacts"].append(fab.n_contacts if fab else np.nan)
        for est in ESTIMATORS:
            an = fab.estimator(est) if fab else None
            for key in keys:
                cols[f"{key}_{est}"].append(getattr(an, key) if an else np.nan)
    arr = {k: np.asarray(v, float) for k, v in cols.items()}
    deg = {f"{c}_{e}" for c in ("theta_a", "theta_n", "theta_t", "se_theta_a", "se_theta_n", "se_theta_t")
           for e in ESTIMATORS}  # fmt: skip
    return write_series_csv(arr, path, degrees=deg)


# ---------------------------------------------------------------------------------------------
# Summary


def _finite(x):
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python, recursively."""
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


def _mae(a, b, mask=None) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if mask is not None:
        ok &= mask
    return float(np.mean(np.abs(a[ok] - b[ok]))) if ok.any() else math.nan


def summarize(run: Run, table: SeriesTable, roses: list[dict], status: dict[str, Any]) -> dict[str, Any]:
    """The numbers of one simple-shear run (JSON-ready; see the module docstring for the sources).

    ``roses``: one dict per requested strain (from :func:`analyze_run`), with the frame used and the
    anisotropies of both estimators there.
    """
    c = table.columns
    m = table.meta
    qp, gamma = c["stress_ratio"], c["shear_strain"]
    T = table.n_rows
    kpk = int(np.nanargmax(qp)) if T and np.isfinite(qp).any() else None
    rate = c["dilatancy_rate"]
    fin_rate = np.isfinite(rate) & (gamma >= m["dilatancy_compare_from_gamma"])
    out: dict[str, Any] = {
        "run": run_label(run),
        "file": str(run.path),
        "status": {
            k: status[k]
            for k in ("state", "complete", "message", "records", "stopped_at_strain", "target_strain", "text")
        },
        "records": T,
        "peak_stress_ratio": float(qp[kpk]) if kpk is not None else math.nan,
        "shear_strain_at_peak": float(gamma[kpk]) if kpk is not None else math.nan,
        "peak_boundary_stress_ratio": float(np.nanmax(c["boundary_stress_ratio"])) if T else math.nan,
        "final_stress_ratio": float(qp[-1]) if T else math.nan,
        "final_volumetric_strain": float(c["volumetric_strain"][-1]) if T else math.nan,
        "critical_stress_ratio": m["critical"]["M"],
        "critical_state": m["critical"],
        # dilation is negative: the largest dilatancy is the most negative rate
        "max_dilatancy_rate": float(np.nanmin(rate[fin_rate])) if fin_rate.any() else math.nan,
        "max_dilatancy_rate_note": "most negative d eps_v/d eps_s (dilation < 0) for gamma >= "
        f"{m['dilatancy_compare_from_gamma']:.3g}",
        "mae_eq14": _mae(c["qp_eq14"], qp),
        "mae_eq16": _mae(c["qp_eq16"], qp),
        "mae_vector": _mae(c["qp_vector"], qp),
        "mean_error_eq14": float(np.nanmean(c["qp_eq14"] - qp))
        if np.isfinite(c["qp_eq14"]).any()
        else math.nan,
        "mean_error_eq16": float(np.nanmean(c["qp_eq16"] - qp))
        if np.isfinite(c["qp_eq16"]).any()
        else math.nan,
        "mae_eq21": m["mae_eq21"],
        "mae_eq22": m["mae_eq22"],
        "best_fit_M": m.get("best_fit_M"),
        "dilatancy_window_eps_s": m["derivative_window_eps_s"],
        "dilatancy_compared_from_gamma": m["dilatancy_compare_from_gamma"],
        "mean_non_coaxiality_deg": float(
            np.degrees(np.nanmean(c["non_coaxiality"][gamma >= m["dilatancy_compare_from_gamma"]]))
        )
        if T
        else math.nan,
        "fabric": {
            "source": m["fabric_source"],
            "region": m["region"],
            "estimator": m["estimator"],
            "bins_deg": m["bins_deg"],
        },
        "at_strains": roses,
        "sources": {
            "stress_ratio": "q/p of the PFC measurement-circle stress (porosity-corrected), sin(phi) = q/p",
            "boundary_stress_ratio": "tau/sigma on the top wall",
            "strains": "TOTAL strains (elastic part small: kn/p ~ 770, not removed): eps_v from the height "
            "(compression +), eps_s accumulated as sqrt(d gamma^2 + d eps_v^2)",
            "dilatancy_rate": f"local quadratic regression of eps_v on eps_s in a window of "
            f"{m['derivative_window_eps_s']:.4g} (simshear.analysis.dilatancy.local_derivative)",
            "theta_strain_rate": "major direction of the circle strain rate (least squares on particle "
            "velocities); Eq 21 uses the tensor averaged over the same eps_s window",
            "qp_eq14_eq16": f"fabric {m['estimator']} estimator, region {m['region']}; {m['fabric_source']}",
            "mae": "mean absolute error against the measured value over the records where both are finite; "
            f"Eqs 21, 22 only for gamma >= {m['dilatancy_compare_from_gamma']:.3g} (skips the elastic start)",
        },
        "notes": list(table.notes),
    }
    if "energy_error_relative" in c and T:
        out["energy_balance_error_relative"] = float(c["energy_error_relative"][-1])
        out["energy_balance_note"] = "energy_error / energy_boundary_work at the last record (shear stage)"
    # inertial number of the shear
    try:
        out["inertial_number"] = run_inertial_number(run, gamma, c["time"], c["p"])
        if "warning" in out["inertial_number"]:
            out.setdefault("warnings", []).append(out["inertial_number"]["warning"])
    except Exception as exc:  # noqa: BLE001 - an old config schema: report what is missing
        out["inertial_number"] = {"I": math.nan, "comment": f"not computed: {exc}"}
    return out


# ---------------------------------------------------------------------------------------------
# One run, several runs


@dataclass
class RunAnalysis:
    """Everything computed for one run file. ``table`` is None for a run without shear (particles scene)."""

    path: Path
    label: str
    scene: str
    status: dict[str, Any]
    table: SeriesTable | None
    summary: dict[str, Any]
    roses: list[dict] = field(default_factory=list)
    rose_fabrics: list[tuple[float, int, float, FabricResult]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    files: list[Path] = field(default_factory=list)
    observable_columns: dict[str, np.ndarray] | None = None  # scenes without shear: the raw series
    frames: list | None = None  # fabric_frames(...) when computed
    run: Run | None = None


def analyze_run(
    path,
    strains: Sequence[float] = (0.0, 0.04, 0.09, 0.13),
    bins: float = 10.0,
    region: str = "circle",
    estimator: str = "binned",
) -> RunAnalysis:
    """Read one run file and compute its series table, rose-diagram fabrics and summary (no writing)."""
    run = read_run(path)
    label = run_label(run)
    status = run_status(run)
    if run.scene != "simple_shear":
        obs = observables(run)
        table = SeriesTable(_flat_columns(obs), {"scene": run.scene})
        summary = {
            "run": label, "file": str(run.path), "scene": run.scene, "status": status, "records": table.n_rows,
            "supports": "series of the observables only: the scene has no shear, measurement circle or fabric",
        }  # fmt: skip
        if "energy_error" in obs and "energy_boundary_work" in obs and len(obs["time"]):
            bw = float(obs["energy_boundary_work"][-1])
            summary["energy_balance_error_relative"] = float(obs["energy_error"][-1]) / bw if bw else math.nan
            summary["energy_balance_error"] = float(obs["energy_error"][-1])
        note = f"{label}: scene '{run.scene}' supports only series.csv of its observables (no fabric, q/p or dilatancy figures)"
        return RunAnalysis(
            run.path,
            label,
            run.scene,
            status,
            None,
            summary,
            notes=[note],
            observable_columns=table.columns,
            run=run,
        )
    frames = None
    if bins != STORED_BIN_DEG or f"fabric_{region}" not in run.series:
        frames = fabric_frames(run, bins, region)
    table = series_table(run, region, estimator, bins, frames=frames)
    # roses at the requested strains: the nearest frame that has contacts
    fstrains = run.frame_strains()
    roses, rose_fabrics, notes = [], [], list(table.notes)
    used = set()
    for req, k, got in select_frames(fstrains, strains):
        fab = frames[k][2] if frames is not None else _safe_frame_fabric(run, k, bins, region)
        entry: dict[str, Any] = {"requested_strain": req, "frame": k, "shear_strain": got}
        if abs(got - req) > 2e-3:
            entry["note"] = f"no frame at gamma = {req:g}; the nearest is at {got:.4g}"
            notes.append(f"--strains {req:g}: no frame there, using the nearest at gamma = {got:.4g}")
        if fab is None:
            entry["note"] = "no contacts in the frame"
        else:
            entry["n_contacts"] = fab.n_contacts
            for est in ESTIMATORS:
                an = fab.estimator(est)
                entry[est] = {
                    "a": an.a, "theta_a_deg": an.theta_a_deg, "a_n": an.a_n, "theta_n_deg": an.theta_n_deg,
                    "a_t": an.a_t, "theta_t_deg": an.theta_t_deg, "f0": an.f0, "residual_E": an.residual_E,
                    "residual_fn": an.residual_fn, "residual_ft": an.residual_ft,
                }  # fmt: skip
            i = int(np.argmin(np.abs(table["shear_strain"] - got))) if table.n_rows else None
            if i is not None:
                entry["theta_sigma_deg"] = float(np.degrees(table["theta_sigma"][i]))
                entry["stress_ratio"] = float(table["stress_ratio"][i])
            if k not in used:
                rose_fabrics.append((req, k, got, fab))
                used.add(k)
        roses.append(entry)
    summary = summarize(run, table, roses, status)
    summary["notes"] = notes
    return RunAnalysis(
        run.path, label, run.scene, status, table, summary, roses, rose_fabrics, notes, frames=frames, run=run
    )


def _safe_frame_fabric(run, k, bins, region):
    try:
        return frame_fabric(run, k, bins, region)
    except ValueError:
        return None


@dataclass
class AnalysisResult:
    """What :func:`analyze_runs` did: the per-run analyses, the output directory and the files written."""

    runs: list[RunAnalysis]
    out: Path
    files: list[Path]
    parts: tuple[str, ...]

    def lines(self) -> list[str]:
        """A short human summary, one line per fact."""
        out = []
        for ra in self.runs:
            s = ra.summary
            out.append(f"{ra.label} ({ra.path.name}): {ra.status['text']}")
            if ra.table is None:
                out.extend(ra.notes)
                continue
            out.append(
                f"  peak q/p = {s['peak_stress_ratio']:.3f} at gamma = {s['shear_strain_at_peak']:.4f}; "
                f"final q/p = {s['final_stress_ratio']:.3f}, eps_v = {s['final_volumetric_strain']:.4g} (compression +)"
            )
            if "fabric" in self.parts or "qp" in self.parts:
                out.append(
                    f"  fabric: {s['fabric']['source']} (region {s['fabric']['region']}, {s['fabric']['estimator']} fit)"
                )
                for e in s["at_strains"]:
                    if "binned" in e:
                        b = e["binned"]
                        out.append(
                            f"    gamma = {e['shear_strain']:.4f} (asked {e['requested_strain']:g}): a = {b['a']:.3f} "
                            f"@ {b['theta_a_deg']:.1f} deg, a_n = {b['a_n']:.3f} @ {b['theta_n_deg']:.1f}, "
                            f"a_t = {b['a_t']:.3f} @ {b['theta_t_deg']:.1f}, theta_sigma = {e.get('theta_sigma_deg', math.nan):.1f}"
                        )
            if "qp" in self.parts:
                out.append(
                    f"  q/p vs fabric: MAE Eq 14 = {s['mae_eq14']:.4f}, Eq 16 = {s['mae_eq16']:.4f} "
                    f"(mean error {s['mean_error_eq14']:+.4f} / {s['mean_error_eq16']:+.4f})"
                )
            if "dilatancy" in self.parts:
                cs = s["critical_state"]
                out.append(f"  M = {cs['M']:.3f}: {cs['how']}")
                out.append(
                    f"  dilatancy (total strains, window {s['dilatancy_window_eps_s']:.3g} in eps_s): "
                    f"MAE Eq 21 = {s['mae_eq21']:.4f}, Eq 22 = {s['mae_eq22']:.4f} "
                    f"(gamma >= {s['dilatancy_compared_from_gamma']:.3g}); max dilatancy rate {s['max_dilatancy_rate']:.3f}"
                )
                bf = s.get("best_fit_M")
                if bf and not cs.get("reached"):
                    out.append(
                        f"  (diagnostic, M fitted to the DEM rate: Eq 21 M = {bf['M_eq21']:.3f} MAE {bf['mae_eq21']:.4f}; "
                        f"Eq 22 M = {bf['M_eq22']:.3f} MAE {bf['mae_eq22']:.4f})"
                    )
            inn = s.get("inertial_number", {})
            if inn.get("I") is not None and math.isfinite(inn.get("I", math.nan)):
                out.append(
                    f"  inertial number I = {inn['I']:.2g}"
                    + (f"  WARNING: {inn['warning']}" if "warning" in inn else " (quasi-static)")
                )
            if s.get("energy_balance_error_relative") is not None:
                out.append(
                    f"  energy balance error / boundary work = {s['energy_balance_error_relative']:.2e}"
                )
            for n in ra.notes:
                out.append(f"  note: {n}")
        out.append(f"wrote {len(self.files)} files to {self.out}")
        return out


def _unique_labels(labels: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for lab in labels:
        n = seen.get(lab, 0) + 1
        seen[lab] = n
        out.append(lab if n == 1 else f"{lab}-{n}")
    return out


def analyze_runs(
    paths: Sequence,
    out=None,
    parts: tuple[str, ...] = PARTS,
    strains: Sequence[float] = (0.0, 0.04, 0.09, 0.13),
    bins: float = 10.0,
    region: str = "circle",
    formats: Sequence[str] = ("png",),
    estimator: str = "binned",
) -> AnalysisResult:
    """Analyse run files and write series.csv, fabric_frames.csv, summary.json and the figures of
    ``parts`` (subset of :data:`PARTS`) into ``out`` (layout in the module docstring).

    Options as returned by :func:`parse_options`. Raises :class:`RunFileError` for a file that is not a
    simshear run, :class:`ConfigError` for invalid options.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise ConfigError("no run file given")
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise ConfigError(f"parts {bad}: allowed: {', '.join(PARTS)}")
    opts = parse_options(",".join(repr(float(s)) for s in strains), bins, region, list(formats))
    analyses = [analyze_run(p, opts["strains"], opts["bins"], opts["region"], estimator) for p in paths]
    for ra, lab in zip(analyses, _unique_labels([a.label for a in analyses]), strict=True):
        ra.label = lab
    out = Path(out) if out is not None else paths[0].with_name(paths[0].stem + "_analysis")
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    several = len(analyses) > 1
    for ra in analyses:
        d = out / ra.label if several else out
        d.mkdir(parents=True, exist_ok=True)
        if ra.table is None:
            ra.files.append(write_series_csv(ra.observable_columns, d / "series.csv", degrees=()))
        else:
            ra.files.append(write_series_csv(ra.table.columns, d / "series.csv", SERIES_FIRST))
            if "fabric" in parts:
                if ra.frames is None:
                    ra.frames = fabric_frames(ra.run, opts["bins"], opts["region"])
                ra.files.append(_fabric_frames_csv(ra.frames, d / "fabric_frames.csv"))
        ra.summary["output"] = str(d)
        files.extend(ra.files)
    files.extend(write_figures(analyses, out, opts["formats"], parts))
    if several:
        p = out / "summary.json"
        p.write_text(
            json.dumps(
                _finite(
                    {
                        "runs": {ra.label: ra.summary for ra in analyses},
                        "layout": "per-run files in <label>/, overlaid Figs 4, 10, 12, 13 here",
                    }
                ),
                indent=2,
            )
        )
        files.append(p)
        for ra in analyses:
            q = out / ra.label / "summary.json"
            q.write_text(json.dumps(_finite(ra.summary), indent=2))
            files.append(q)
    else:
        p = out / "summary.json"
        p.write_text(json.dumps(_finite(analyses[0].summary), indent=2))
        files.append(p)
    return AnalysisResult(analyses, out, files, tuple(parts))


# ---------------------------------------------------------------------------------------------
# Figures


def _overlay(x_list, y_specs, labels, xlabel, ylabel, size=(3.4, 2.6), hline=None):
    """One axes, several runs: y_specs is a list (one per run) of [(y, style, series name)]."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    from simshear.analysis.figures import _STYLE

    with plt.rc_context(_STYLE):
        fig = Figure(figsize=size)
        ax = fig.subplots()
        colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
        for r, (x, specs, lab) in enumerate(zip(x_list, y_specs, labels, strict=True)):
            for y, style, name in specs:
                ax.plot(
                    x, y, style, color=colors[r % len(colors)], ms=2.5, mfc="none", label=f"{lab}: {name}"
                )
        if hline is not None:
            ax.axhline(hline, color="0.6", lw=0.6)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.legend(frameon=False, fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        return fig


def _fabric_rows(t: SeriesTable) -> np.ndarray:
    return np.isfinite(t["a"])


def write_figures(
    analyses: list[RunAnalysis], out: Path, formats: Sequence[str], parts: Sequence[str] = PARTS
) -> list[Path]:
    """Write the figures of ``parts`` for the runs that support them; returns the paths.

    One run: Figs 4, 5 (series), 7-11 (fabric), 12 (qp), 13 (dilatancy) in ``out``. Several runs: the
    overlaid Figs 4, 10, 12, 13 in ``out`` and each run's Figs 5, 7-9, 11 in ``out/<label>/``.
    """
    from simshear.analysis import figures as F
    from simshear.render import specimen_pictures

    out = Path(out)
    shear = [ra for ra in analyses if ra.table is not None]
    if not shear:
        return []
    several = len(analyses) > 1
    paths: list[Path] = []
    g_lab = r"shear strain $\gamma$ (-)"

    def save(fig, stem):
        paths.extend(F.save(fig, stem, formats, dpi=FIGURE_DPI))

    def roses(*args):
        # figures.fig_roses packs the panels at 2.2 in each: the 90/270 deg labels of neighbours collide
        fig = F.fig_roses(*args)
        n = len(args[1])
        fig.set_size_inches(2.9 * n, 2.9)
        fig.subplots_adjust(wspace=0.45)
        return fig

    # Fig 4: q/p (circle), tau/sigma (top wall) and eps_v
    if "series" in parts:
        fig = F.fig_stress_strain(
            [ra.table["shear_strain"] for ra in shear],
            [ra.table["stress_ratio"] for ra in shear],
            [ra.table["volumetric_strain"] for ra in shear],
            labels=[ra.label for ra in shear] if several else None,
        )
        ax1 = fig.axes[0]
        for r, ra in enumerate(shear):
            ax1.plot(
                ra.table["shear_strain"],
                ra.table["boundary_stress_ratio"],
                ":",
                lw=0.9,
                color=ax1.lines[r].get_color(),
                label=(f"{ra.label}: " if several else "") + r"$\tau/\sigma$ (top wall)",
            )
        if not several:
            ax1.lines[0].set_label(r"$q/p$ (circle)")
        ax1.set_ylabel(r"$q/p$, $\tau/\sigma$ (-)")
        fig.axes[1].set_ylabel(r"$\varepsilon_v$ (-), compression +")
        ax1.legend(frameon=False, fontsize=6)
        save(fig, out / "fig04_stress_strain")
    for ra in shear:
        d = out / ra.label if several else out
        t = ra.table
        if "series" in parts:
            fig = F.fig_principal_directions(
                t["shear_strain"],
                t["theta_sigma"],
                t["theta_strain_rate_window"],
                labels=("stress", "strain rate, window mean"),
            )
            ax = fig.axes[0]
            ax.plot(
                t["shear_strain"],
                np.degrees(t["theta_strain_rate"]),
                ".",
                ms=1.5,
                color="0.6",
                label=r"$\theta_{\dot\varepsilon}$ per record",
            )
            ax.legend(frameon=False, fontsize=7)
            save(fig, d / "fig05_principal_directions")
        if "fabric" in parts and ra.rose_fabrics:
            fabs = [rf[3] for rf in ra.rose_fabrics]
            titles = [rf"$\gamma$ = {rf[2]:.3f}" for rf in ra.rose_fabrics]
            centres = fabs[0].centres
            save(
                roses(
                    centres, [f.E for f in fabs], [(f.binned.a, f.binned.theta_a) for f in fabs], titles, "E"
                ),
                d / "fig07_rose_normals",
            )
            save(
                roses(
                    centres,
                    [f.fn_mean for f in fabs],
                    [(f.binned.f0, f.binned.a_n, f.binned.theta_n) for f in fabs],
                    titles,
                    "fn",
                ),
                d / "fig08_rose_normal_forces",
            )
            save(
                roses(
                    centres,
                    [f.ft_mean for f in fabs],
                    [(f.binned.f0, f.binned.a_t, f.binned.theta_t) for f in fabs],
                    titles,
                    "ft",
                ),
                d / "fig09_rose_tangential_forces",
            )
            paths.extend(specimen_pictures(ra.run, [rf[1] for rf in ra.rose_fabrics], d, formats))
        if "fabric" in parts:
            m = _fabric_rows(t)
            g = t["shear_strain"][m]
            if not several:
                fig = F.fig_anisotropy(g, t["a"][m], t["a_n"][m], t["a_t"][m])
                fig.axes[0].legend(frameon=False, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
                save(fig, d / "fig10_anisotropy")
            fig = F.fig_anisotropy_directions(
                g, t["theta_a"][m], t["theta_n"][m], t["theta_t"][m], t["theta_sigma"][m]
            )
            save(fig, d / "fig11_directions")
        if not several and "qp" in parts:
            m = _fabric_rows(t)
            save(
                F.fig_stress_fabric(
                    t["shear_strain"][m], t["stress_ratio"][m], t["qp_eq14"][m], t["qp_eq16"][m]
                ),
                d / "fig12_stress_fabric",
            )
        if not several and "dilatancy" in parts:
            m = t["shear_strain"] >= ra.table.meta["dilatancy_compare_from_gamma"]
            fig = F.fig_stress_dilatancy(
                t["stress_ratio"][m], t["dilatancy_rate"][m], t["dilatancy_eq21"][m], t["dilatancy_eq22"][m]
            )
            fig.axes[0].legend(frameon=False, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
            fig.axes[0].set_title(
                f"M = {t.meta['critical']['M']:.3f}, total strains, "
                rf"$\gamma \geq$ {t.meta['dilatancy_compare_from_gamma']:.2g}",
                fontsize=7,
            )
            save(fig, d / "fig13_stress_dilatancy")
    if several:
        labs = [ra.label for ra in shear]
        if "fabric" in parts:
            xs = [ra.table["shear_strain"][_fabric_rows(ra.table)] for ra in shear]
            specs = [
                [
                    (ra.table[c][_fabric_rows(ra.table)], st, n)
                    for c, st, n in (("a", "-o", "$a$"), ("a_n", "-s", "$a_n$"), ("a_t", "-^", "$a_t$"))
                ]
                for ra in shear
            ]
            save(_overlay(xs, specs, labs, g_lab, "anisotropy coefficient (-)"), out / "fig10_anisotropy")
        if "qp" in parts:
            xs = [ra.table["shear_strain"][_fabric_rows(ra.table)] for ra in shear]
            specs = [
                [
                    (ra.table[c][_fabric_rows(ra.table)], st, n)
                    for c, st, n in (
                        ("stress_ratio", "-", "measured"),
                        ("qp_eq14", "o", "Eq (14)"),
                        ("qp_eq16", "s", "Eq (16)"),
                    )
                ]
                for ra in shear
            ]
            save(_overlay(xs, specs, labs, g_lab, r"stress ratio $q/p$ (-)"), out / "fig12_stress_fabric")
        if "dilatancy" in parts:
            xs, specs = [], []
            for ra in shear:
                t = ra.table
                m = t["shear_strain"] >= t.meta["dilatancy_compare_from_gamma"]
                o = np.argsort(t["stress_ratio"][m])
                xs.append(t["stress_ratio"][m][o])
                specs.append(
                    [
                        (t["dilatancy_rate"][m][o], ".", "DEM"),
                        (t["dilatancy_eq21"][m][o], "o", "Eq (21)"),
                        (t["dilatancy_eq22"][m][o], "-", f"Eq (22), M = {t.meta['critical']['M']:.3f}"),
                    ]
                )
            save(
                _overlay(
                    xs,
                    specs,
                    labs,
                    r"stress ratio $q/p$ (-)",
                    r"$d\varepsilon_v/d\varepsilon_s$ (-), dilation $<0$",
                    size=(3.6, 3.0),
                    hline=0.0,
                ),
                out / "fig13_stress_dilatancy",
            )
    return paths
