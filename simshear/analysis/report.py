"""The paper's whole analysis of one or several run files: tables, a summary and Figs 4, 5, 7-13.

This is what ``simshear analyze | fabric | qp | dilatancy`` run; each command is one call of
:func:`analyze_runs`. The mathematics lives in the sibling modules (``tensors``: Eqs 1, 2, 15;
``fabric``: Eqs 3-8; ``stress_fabric``: Eqs 14, 16; ``dilatancy``: Eqs 17-22; ``boundary``: the walls'
stress and strains; ``elastic``: plastic strains; ``peaks``: first peak and maximum; ``initial_state``:
gamma = 0; ``claims``: the paper's findings per run; ``ensemble``: statistics over realisations); this
module only reads run files, lines the series up, chooses windows and frames, and writes files.

Output layout (``DIR``, default ``<run stem>_analysis`` beside the first run file):

- one run: ``DIR/series.csv``, ``DIR/fabric_frames.csv``, ``DIR/summary.json``, ``DIR/initial_state.md``
  (the gamma = 0 state as a markdown table) and the figures ``DIR/fig04_stress_strain.png`` ...
  ``DIR/fig13_stress_dilatancy.png``, ``DIR/fig13b_dilatancy_error_vs_M.png``;
- several runs: the same per-run files in ``DIR/<label>/`` (label = the config's ``name``, made unique
  with a suffix ``-2``, ``-3``... if two runs share it), the overlaid Figs 4, 10, 12, 13 in ``DIR/``, and
  ``DIR/summary.json`` holding ``{"runs": {label: summary}}``; ``DIR/initial_state.md`` with one column
  per run and per ensemble;
- realisations (complete runs whose resolved configs agree but for ``seed`` and ``name``,
  :func:`realisation_ensembles`): ``DIR/ensemble.json``, ``DIR/ensemble.csv``, ``DIR/ensemble.md``,
  ``DIR/ensemble_curves.csv``, the band figures in ``DIR/ensemble/`` and ``"ensemble"`` in
  ``DIR/summary.json``; runs of several settings give one ``DIR/ensemble_<label>/`` per group of two or
  more and ``"ensembles"``; unlike runs are never averaged (the printout says how they differ).

Where the numbers come from (repeated in ``summary.json`` under ``"sources"``):

- q/p, p, theta_sigma: the PFC measurement-circle stress (``stress`` series); tau/sigma: the top wall;
  the walls' stress tensor (side walls' horizontal stress, top wall's vertical and shear stress) for K0
  and the boundary region;
- eps_v: from the specimen height (compression positive); eps_s accumulated from the wall-based strain
  increments, d eps_s = sqrt(d gamma^2 + d eps_v^2), which is Eq (17)'s measure
  sqrt((de_xx - de_yy)^2 + (2 de_xy)^2) with a constant width (TOTAL strains);
- stress-dilatancy (Eqs 21, 22) in four variants, each using ONE region's strains, stress and strain
  direction: ``circle_total``, ``circle_plastic`` (the default, as in the paper: the circle's strain rate
  integrated over time, the circle's stress), ``boundary_total``, ``boundary_plastic`` (the walls'
  strains and stress tensor); plastic = total minus the elastic increments from the stress increments
  and the affine isotropic moduli (``elastic``). d eps_v/d eps_s:
  :func:`simshear.analysis.dilatancy.local_derivative` (local quadratic) in a window of
  :func:`derivative_window` in the variant's eps_s; theta_eps: the major direction of the variant's
  strain increments summed over the same window (the raw per-record direction of the circle strain
  rate is noisy: it is in series.csv too, ``theta_strain_rate``; ``theta_strain_rate_window`` is the
  circle's windowed one, used in Fig 5). The MAE of each variant is also given against M over
  :data:`DILATANCY_M_GRID`, since the critical state is not reached by gamma 0.15;
- peaks: the first peak of a smoothed curve followed by softening and the global maximum, separately,
  for the circle q/p and the top wall's tau/sigma (:mod:`simshear.analysis.peaks`);
- fabric: the 10-degree series stored in the file when ``bins == 10`` and they exist, otherwise
  recomputed from the frames (then the fabric columns of series.csv are filled only at the records of
  the frames, NaN elsewhere, and the summary says so).
"""

from __future__ import annotations

import csv
import json
import math
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from simshear.analysis import dilatancy as dil
from simshear.analysis.boundary import (
    BOTTOM,
    boundary_average_stress,
    boundary_strain_increments,
    boundary_stress,
)
from simshear.analysis.boundary import TOP as TOP_WALL
from simshear.analysis.claims import paper_claims
from simshear.analysis.elastic import elastic_increments, voigt_moduli
from simshear.analysis.ensemble import Ensemble, ensemble_statistics, group_realisations, write_ensemble
from simshear.analysis.fabric import FabricResult, analyse_fabric, tangent
from simshear.analysis.initial_state import initial_state, initial_state_markdown
from simshear.analysis.peaks import find_peaks
from simshear.analysis.stress_fabric import stress_ratio_eq14, stress_ratio_eq16, stress_ratio_vector
from simshear.analysis.tensors import (
    major_direction,
    mean_stress,
    mobilised_friction_angle,
    non_coaxiality,
    stress_ratio,
)
from simshear.errors import ConfigError, RunFileError, SimshearError
from simshear.io.hdf5 import Run, check_series, read_run

__all__ = [
    "AnalysisResult",
    "RunAnalysis",
    "SeriesTable",
    "analyze_run",
    "analyze_runs",
    "derivative_window",
    "fabric_frames",
    "frame_fabric",
    "group_label",
    "inertial_number",
    "observables",
    "parse_options",
    "realisation_ensembles",
    "run_label",
    "run_status",
    "select_frames",
    "series_table",
    "summarize",
    "write_ensemble_figures",
    "write_figures",
    "write_series_csv",
]

PARTS = ("series", "fabric", "qp", "dilatancy")
#: bounds of the options: rose diagrams at no more than MAX_STRAINS strains in [0, 1] (the largest
#: target strain a config allows); bins of at least MIN_BIN_DEG (180 bins over a half turn)
MAX_STRAINS = 20
MIN_BIN_DEG = 1.0
#: a Fourier fit of the contact normals from M contacts has a standard error of about sqrt(2 / M) in
#: a (each normal contributes cos 2 theta, variance 1/2, and a = 2 <cos 2(theta - theta_a)>): below
#: 50 contacts that is 0.2 or more, the size of the anisotropy itself, and the fit is flagged; a > 1
#: is no distribution at all (E(theta) = (1 + a cos 2(theta - theta_a)) / 2 pi turns negative)
MIN_FIT_CONTACTS = 50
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
_DEG_COLUMNS |= {"theta_sigma_boundary"} | {f"theta_eps_{r}_{k}" for r in ("circle", "boundary")
                                         for k in ("total", "plastic")}  # fmt: skip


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
    items = str(strains).split(",")
    if len(items) > MAX_STRAINS:
        problems.append(f"--strains: {len(items)} strains given; allowed: at most {MAX_STRAINS}")
        items = []
    for item in items:
        item = item.strip()
        try:
            v = float(item)
        except ValueError:
            problems.append(
                f"--strains {strains!r}: {item!r} is not a number; allowed: comma-separated strains >= 0"
            )
            continue
        if not math.isfinite(v) or v < 0 or v > 1:
            problems.append(f"--strains {strains!r}: {item} is not allowed; allowed: shear strains in [0, 1]")
        else:
            vals.append(v)
    if not vals and not problems:
        problems.append(f"--strains {strains!r}: no strain given; allowed: e.g. 0,0.04,0.09,0.13")
    try:
        b = float(bins)
    except (TypeError, ValueError):
        b = math.nan
    n_half = 180.0 / b if (math.isfinite(b) and b >= MIN_BIN_DEG) else math.nan
    if not (math.isfinite(n_half) and abs(n_half - round(n_half)) < 1e-9 and round(n_half) >= 3):
        problems.append(
            f"--bins {bins}: the bin width [deg] must be at least {MIN_BIN_DEG:g} and divide 180 into at "
            "least 3 bins; allowed: e.g. 1, 2, 5, 6, 9, 10, 12, 15, 18, 20, 30, 36, 45, 60"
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
    sigma_xx_circle, sigma_yy_circle [Pa], k0_circle; sigma_xx_walls, sigma_yy_walls, sigma_yy_bottom
    [Pa], k0_walls (from the wall resultants); k0_boundary, stress_ratio_boundary, theta_sigma_boundary
    (the specimen's mean stress from the wall contacts); theta_sigma, theta_strain_rate (raw, circle),
    theta_strain_rate_window (the circle's strain increments summed over the derivative window, =
    theta_eps_circle_total), theta_boundary_strain_rate, non_coaxiality (theta_sigma -
    theta_strain_rate_window), the fabric columns a ... f0 of ``estimator`` and the same with suffix
    ``_tensor`` / ``_binned`` for both, qp_eq14, qp_eq16, qp_vector; per stress-dilatancy variant V in
    circle_total, circle_plastic, boundary_total, boundary_plastic: eps_v_V, eps_s_V (boundary_total's
    are volumetric_strain and shear_strain_eps_s), theta_eps_V, dilatancy_rate_V, dilatancy_rate_stderr_V,
    dilatancy_eq21_V, dilatancy_eq22_V, and the same without suffix for the default variant
    (:data:`DILATANCY_DEFAULT`); coordination_number, sliding_fraction, void_ratio, top_normal_stress,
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
    # the walls' strain increments: eps_s is Eq (17)'s measure, sqrt(d gamma^2 + d eps_v^2) summed
    d_boundary = boundary_strain_increments(gamma, eps_v)
    eps_s = dil.strain_path(d_boundary)[1] if T else np.zeros(0)
    cols["shear_strain_eps_s"] = eps_s
    cols["p"] = mean_stress(sigma)
    qp = stress_ratio(sigma)
    cols["q"] = qp * cols["p"]
    cols["stress_ratio"] = qp
    cols["sin_phi"] = qp
    cols["phi_mobilised"] = mobilised_friction_angle(sigma)
    cols["sigma_xx_circle"] = sigma[:, 0, 0]
    cols["sigma_yy_circle"] = sigma[:, 1, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cols["k0_circle"] = sigma[:, 0, 0] / sigma[:, 1, 1]
    if "top_normal_stress" in obs and "top_shear_stress" in obs:
        with np.errstate(divide="ignore", invalid="ignore"):
            cols["boundary_stress_ratio"] = obs["top_shear_stress"] / obs["top_normal_stress"]
    else:
        cols["boundary_stress_ratio"] = np.full(T, np.nan)
    # the walls (simshear.analysis.boundary): K0 from the resultants (side walls' horizontal stress over
    # the top wall's vertical stress), the specimen's mean stress from the wall contacts' first moment
    if "wall_force" in obs and "height" in obs and obs["wall_force"].shape[1:] == (4, 2):
        width_m = float(run.config.specimen.width)
        sigma_r = boundary_stress(
            obs["wall_force"].astype(float), obs["height"].astype(float), width_m, obs.get("side_wall_angle")
        )
        cols["sigma_xx_walls"] = sigma_r[:, 0, 0]
        cols["sigma_yy_walls"] = sigma_r[:, 1, 1]
        cols["sigma_yy_bottom"] = -obs["wall_force"][:, BOTTOM, 1].astype(float) / width_m
        with np.errstate(divide="ignore", invalid="ignore"):
            cols["k0_walls"] = sigma_r[:, 0, 0] / sigma_r[:, 1, 1]
    else:
        for c in ("sigma_xx_walls", "sigma_yy_walls", "sigma_yy_bottom", "k0_walls"):
            cols[c] = np.full(T, np.nan)
        notes.append("no wall_force series: K0 from the walls is not available")
    sigma_w, meta["boundary_stress_source"] = _boundary_stress_series(run, obs)
    if sigma_w is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            cols["k0_boundary"] = sigma_w[:, 0, 0] / sigma_w[:, 1, 1]
        cols["stress_ratio_boundary"] = stress_ratio(sigma_w)
        cols["theta_sigma_boundary"] = major_direction(sigma_w)
        if "interpolated" in meta["boundary_stress_source"]:
            notes.append(meta["boundary_stress_source"])
    else:
        for c in ("k0_boundary", "stress_ratio_boundary", "theta_sigma_boundary"):
            cols[c] = np.full(T, np.nan)
    ts = major_direction(sigma)
    cols["theta_sigma"] = ts
    cols["theta_strain_rate"] = major_direction(rate)
    # the circle's strain increments: its least-squares strain rate integrated over time (trapezoid)
    d_circle = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t)[:, None, None] if T else np.zeros((0, 2, 2))
    if "boundary_strain_rate" in obs:
        cols["theta_boundary_strain_rate"] = major_direction(obs["boundary_strain_rate"].astype(float))
    else:
        cols["theta_boundary_strain_rate"] = np.full(T, np.nan)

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

    # ---- stress-dilatancy (Eqs 21, 22), for each region and for total and plastic strains
    skip = min(0.01, 0.2 * float(np.nanmax(gamma))) if T else 0.0
    meta["dilatancy_compare_from_gamma"] = skip
    regions = {"circle": (d_circle, sigma, qp, ts)}
    if sigma_w is not None:
        regions["boundary"] = (
            d_boundary,
            sigma_w,
            cols["stress_ratio_boundary"],
            cols["theta_sigma_boundary"],
        )
    moduli = _elastic_moduli(run, obs)
    meta["elastic_moduli"] = moduli
    meta["dilatancy"] = {}
    for region_name, (d_total, sig, ratio, theta_s) in regions.items():
        for kind in DILATANCY_STRAINS:
            if kind == "plastic":
                if not math.isfinite(moduli["K"]):
                    continue
                d = d_total - elastic_increments(sig, moduli["K"], moduli["G"]) if T else d_total
            else:
                d = d_total
            v = f"{region_name}_{kind}"
            res = _dilatancy_variant(cols, gamma, skip, d, ratio, theta_s, region_name, kind, notes)
            meta["dilatancy"][v] = res
    default = meta["dilatancy"].get(DILATANCY_DEFAULT)
    meta["dilatancy_default"] = DILATANCY_DEFAULT if default is not None else None
    if default is not None:
        for c in ("dilatancy_rate", "dilatancy_rate_stderr", "dilatancy_eq21", "dilatancy_eq22"):
            cols[c] = cols[f"{c}_{DILATANCY_DEFAULT}"]
        meta["critical"] = default["critical"]
        meta["mae_eq21"], meta["mae_eq22"] = default["mae_eq21"], default["mae_eq22"]
        meta["best_fit_M"] = default.get("best_fit_M")
        meta["derivative_window_eps_s"] = default["window_eps_s"]
    else:
        for c in ("dilatancy_rate", "dilatancy_rate_stderr", "dilatancy_eq21", "dilatancy_eq22"):
            cols[c] = np.full(T, np.nan)
        meta["critical"] = {"M": math.nan, "method": "none", "reached": None, "how": "too few records",
                            "spread": math.nan}  # fmt: skip
        meta["mae_eq21"] = meta["mae_eq22"] = math.nan
        meta["derivative_window_eps_s"] = derivative_window(eps_s)
    # the circle's strain direction over the derivative window (Fig 5) is the circle_total variant's
    te = cols["theta_eps_circle_total"]
    cols["theta_strain_rate_window"] = te
    cols["non_coaxiality"] = non_coaxiality(ts, te)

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


# Stress-dilatancy variants: each region's strains with the same region's stress and strain direction.
DILATANCY_REGIONS = ("circle", "boundary")
DILATANCY_STRAINS = ("total", "plastic")
DILATANCY_DEFAULT = "circle_plastic"  # the paper's: measurement circle, plastic strains
DILATANCY_M_GRID = np.round(np.arange(0.0, 0.8001, 0.01), 2)  # M values of the MAE-against-M scan
_DILATANCY_SOURCES = {
    "circle": "circle: strain increments from the circle's least-squares strain rate of the particle "
    "velocities integrated over time (trapezoid); q/p, theta_sigma of the circle stress; theta_eps of "
    "the same increments summed over the derivative window",
    "boundary": "boundary: strain increments from the walls (d gamma, d eps_v from the height); q/p, "
    "theta_sigma of the specimen's mean stress from the first moment of the wall contact forces "
    "(simshear.analysis.boundary.boundary_average_stress): tau/sigma of the top wall is a ratio on one "
    "plane, not q/p, misses the shear that the rotating side walls carry, and Eq 21 needs q/p and "
    "theta_sigma of the same region as the strains; theta_eps of the walls' increments summed over the "
    "derivative window",
    "total": "total strains",
    "plastic": "plastic strains: total minus the elastic increments from the measured stress increments "
    "of the same region and the affine (Voigt) isotropic moduli at gamma = 0 (simshear.analysis.elastic; "
    "a lower bound of the elastic part)",
}


def _boundary_stress_series(run: Run, obs: dict[str, np.ndarray]) -> tuple[np.ndarray | None, str]:
    """The specimen's mean stress from its boundary (T, 2, 2) [Pa] and where it came from: the
    ``wall_stress`` series, or (older run files) :func:`boundary_average_stress` of each frame's wall
    contacts interpolated linearly in time between the frames; (None, reason) without either."""
    if "wall_stress" in obs:
        return obs["wall_stress"].astype(
            float
        ), "wall_stress series (first moment of the wall contact forces)"
    t = obs["time"].astype(float)
    if run.n_frames < 2 or t.size == 0:
        return None, "no wall_stress series and fewer than 2 frames"
    import h5py

    with h5py.File(run.path, "r") as f:
        ftimes = f["particles/all/position/time"][()]
    width = float(run.config.specimen.width)
    ts, ss = [], []
    for k in range(run.n_frames):
        fr = run.frame(k)
        c = fr.contacts
        w = c["j"] < 0
        if not w.any() or fr.walls.shape[0] < 4:
            continue
        h = fr.walls[TOP_WALL, 0, 1] - fr.walls[_BOTTOM, 0, 1]
        force = c["fn"][w, None] * c["normal"][w] + c["ft"][w, None] * tangent(c["normal"][w])
        ts.append(ftimes[k])
        ss.append(boundary_average_stress(c["point"][w], force, width * h))
    if len(ts) < 2:
        return None, "no wall_stress series and fewer than 2 frames with wall contacts"
    ts, ss = np.asarray(ts), np.asarray(ss)
    out = np.empty((t.size, 2, 2))
    for i in range(2):
        for j in range(2):
            out[:, i, j] = np.interp(t, ts, ss[:, i, j])
    return out, (
        f"the run file has no wall_stress series: the boundary stress is the first moment of the wall "
        f"contact forces of its {len(ts)} frames, interpolated linearly between them"
    )


def _window_direction(x: np.ndarray, d: np.ndarray, width: float) -> np.ndarray:
    """Major direction (T,) [rad] of the sum of the increments d (T-1, 2, 2) whose interval midpoints
    (in x (T,), non-decreasing) lie within width/2 of each record (the nearest interval if none)."""
    T = x.size
    if T < 2:
        return np.full(T, np.nan)
    xm = 0.5 * (x[1:] + x[:-1])
    c = np.concatenate([np.zeros((1, 2, 2)), np.cumsum(d, axis=0)])
    lo = np.searchsorted(xm, x - 0.5 * width, side="left")
    hi = np.searchsorted(xm, x + 0.5 * width, side="right")
    near = np.clip(np.searchsorted(xm, x), 0, xm.size - 1)
    empty = hi <= lo
    lo = np.where(empty, near, lo)
    hi = np.where(empty, near + 1, hi)
    return major_direction(c[hi] - c[lo])


def _elastic_moduli(run: Run, obs: dict[str, np.ndarray]) -> dict[str, Any]:
    """The affine isotropic moduli (simshear.analysis.elastic.voigt_moduli) at the first record."""
    try:
        stiff = run.config.material.contact_stiffness()
        z = float(obs["coordination_number"][0])
        e = float(obs["void_ratio"][0])
        K, G = voigt_moduli(stiff["kn_pp"], stiff["ks_pp"], z, 1.0 / (1.0 + e))
    except Exception as exc:  # noqa: BLE001 - an old config or no record: plastic strains not available
        return {"K": math.nan, "G": math.nan, "comment": f"not computed: {exc}"}
    return {
        "K": K, "G": G, "kn": stiff["kn_pp"], "kt": stiff["ks_pp"], "coordination_number": z,
        "solid_fraction": 1.0 / (1.0 + e),
        "formula": "K = z phi kn / (2 pi), G = z phi (kn + kt) / (4 pi) (affine, isotropic; at gamma = 0)",
    }  # fmt: skip


def _dilatancy_variant(cols, gamma, skip, d, ratio, theta_s, region, kind, notes) -> dict[str, Any]:
    """Eqs 21, 22 against the DEM rate for one region's increments d (T-1, 2, 2) with that region's q/p
    and theta_sigma (T,); writes the variant's columns into ``cols`` and returns its summary."""
    v = f"{region}_{kind}"
    T = gamma.size
    eps_v, eps_s = dil.strain_path(d) if T else (np.zeros(0), np.zeros(0))
    if v != "boundary_total":  # that one is volumetric_strain and shear_strain_eps_s
        cols[f"eps_v_{v}"], cols[f"eps_s_{v}"] = eps_v, eps_s
    w = derivative_window(eps_s)
    te = _window_direction(eps_s, d, w)
    cols[f"theta_eps_{v}"] = te
    out: dict[str, Any] = {
        "region": region, "strains": kind,
        "how": f"{_DILATANCY_SOURCES[region]}; {_DILATANCY_SOURCES[kind]}",
        "window_eps_s": w, "compared_from_gamma": skip,
    }  # fmt: skip
    if not (T >= 5 and np.nanmax(eps_s) > 0):
        for c in ("dilatancy_rate", "dilatancy_rate_stderr", "dilatancy_eq21", "dilatancy_eq22"):
            cols[f"{c}_{v}"] = np.full(T, np.nan)
        out.update(mae_eq21=math.nan, mae_eq22=math.nan, critical={"M": math.nan, "method": "none",
                   "reached": None, "how": "too few records", "spread": math.nan})  # fmt: skip
        notes.append(f"dilatancy {v}: too few records (or no shear) for a dilatancy rate")
        return out
    use_mask = gamma >= skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sd = dil.stress_dilatancy(eps_s, eps_v, ratio, theta_s, te, width=w, order=2, mask=use_mask)
    for wmsg in caught:
        notes.append(f"dilatancy {v}: {wmsg.message}")
    cols[f"dilatancy_rate_{v}"] = sd.rate
    cols[f"dilatancy_rate_stderr_{v}"] = sd.rate_stderr
    cols[f"dilatancy_eq21_{v}"] = sd.eq21
    cols[f"dilatancy_eq22_{v}"] = sd.eq22
    crit = sd.critical
    how = (
        f"mean q/p over the {crit.n_samples} records with |d eps_v/d eps_s| <= 0.05 in the last 20% of eps_s "
        f"(from {crit.strain_from:.4g})"
        if crit.method == "rate"
        else f"critical state NOT reached (fewer than 5 records with |d eps_v/d eps_s| <= 0.05 in the last "
        f"20% of eps_s): mean q/p over the last 20% (eps_s >= {crit.strain_from:.4g}, {crit.n_samples} records)"
    )
    out["critical"] = {"M": crit.M, "method": crit.method, "reached": crit.reached, "how": how,
                       "spread": crit.spread}  # fmt: skip
    out["mae_eq21"], out["mae_eq22"] = sd.mae21, sd.mae22
    use = sd.mask
    out["mean_eq21_minus_eq22"] = float(np.mean((sd.eq21 - sd.eq22)[use])) if use.any() else math.nan
    out["mean_dilatancy_rate"] = float(np.mean(sd.rate[use])) if use.any() else math.nan
    if use.any():
        # the M that fits each relation best (the median minimises the mean absolute error): a diagnostic
        # of the SHAPE of Eqs 21 and 22 when the critical state is not reached
        cos2 = np.cos(2.0 * (theta_s - te))
        m21 = float(np.median(sd.rate[use] + ratio[use] * cos2[use]))
        m22 = float(np.median(sd.rate[use] + ratio[use]))
        out["best_fit_M"] = {
            "M_eq21": m21, "mae_eq21": _mae(dil.eq21(m21, ratio, theta_s, te), sd.rate, use),
            "M_eq22": m22, "mae_eq22": _mae(dil.eq22(m22, ratio), sd.rate, use),
            "comment": "M fitted to the DEM rate (median), a diagnostic only: not the critical state",
        }  # fmt: skip
        r, q, c2 = sd.rate[use], ratio[use], cos2[use]
        Ms = DILATANCY_M_GRID[:, None]
        out["mae_vs_M"] = {
            "M": DILATANCY_M_GRID.tolist(),
            "eq21": np.mean(np.abs(Ms - q * c2 - r), axis=1).tolist(),
            "eq22": np.mean(np.abs(Ms - q - r), axis=1).tolist(),
        }
    return out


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


def _mean_deg(x) -> float:
    """Mean [deg] of the finite angles x [rad]; NaN without any (a run of one record)."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return float(np.degrees(np.mean(x))) if x.size else math.nan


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
    pk = find_peaks(gamma, qp)
    pkb = find_peaks(gamma, c["boundary_stress_ratio"])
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
        "initial_state": initial_state(c),
        # the first peak (smoothed, softening after it) and the global maximum are different numbers:
        # the dense circle q/p can rise again late above its first peak (simshear.analysis.peaks)
        "first_peak_stress_ratio": pk.first_y,
        "shear_strain_at_first_peak": pk.first_x,
        "max_stress_ratio": pk.max_y,
        "shear_strain_at_max_stress_ratio": pk.max_x,
        "first_peak_boundary_stress_ratio": pkb.first_y,
        "shear_strain_at_first_peak_boundary": pkb.first_x,
        "max_boundary_stress_ratio": pkb.max_y,
        "shear_strain_at_max_boundary_stress_ratio": pkb.max_x,
        "peaks": {
            "stress_ratio": pk.as_dict(),
            "boundary_stress_ratio": pkb.as_dict(),
            "how": "first peak: first local maximum of a local-quadratic smooth (window in gamma), at least "
            "half the smooth's global maximum, after which the smooth falls by max(3 x noise sigma, 5% of "
            "the maximum) before exceeding it again; "
            "first_y is the smoothed value, first_y_raw the record's; max: the raw global maximum "
            "(simshear.analysis.peaks)",
        },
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
        "dilatancy": {
            "default": m.get("dilatancy_default"),
            "comment": "mae_eq21, mae_eq22, critical_state, best_fit_M and the dilatancy_* columns without "
            "suffix are the default variant's; each variant uses one region's strains, stress and "
            "strain direction (no mixing)",
            "elastic_moduli": m.get("elastic_moduli"),
            "variants": m.get("dilatancy", {}),
        },
        "dilatancy_window_eps_s": m["derivative_window_eps_s"],
        "dilatancy_compared_from_gamma": m["dilatancy_compare_from_gamma"],
        "mean_non_coaxiality_deg": _mean_deg(c["non_coaxiality"][gamma >= m["dilatancy_compare_from_gamma"]]),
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
            "strains": "volumetric_strain, shear_strain_eps_s: TOTAL strains of the walls, eps_v from the "
            "height (compression +), eps_s accumulated as sqrt(d gamma^2 + d eps_v^2); the stress-dilatancy "
            f"variants (dilatancy.variants) use their own region's total or plastic strains; default "
            f"{m.get('dilatancy_default')}",
            "dilatancy_rate": f"local quadratic regression of eps_v on eps_s of the default variant in a "
            f"window of {m['derivative_window_eps_s']:.4g} (simshear.analysis.dilatancy.local_derivative)",
            "theta_strain_rate": "major direction of the circle strain rate (least squares on particle "
            "velocities); theta_strain_rate_window: of the circle's strain increments summed over the "
            "derivative window (used in Fig 5 and for the circle variants of Eq 21)",
            "qp_eq14_eq16": f"fabric {m['estimator']} estimator, region {m['region']}; {m['fabric_source']}",
            "mae": "mean absolute error against the measured value over the records where both are finite; "
            f"Eqs 21, 22 only for gamma >= {m['dilatancy_compare_from_gamma']:.3g} (skips the elastic start)",
        },
        "notes": list(table.notes),
    }
    out["claims"] = paper_claims(c, out)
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
    """Read one run file and compute its series table, rose-diagram fabrics and summary (no writing).

    Raises RunFileError for a file that is damaged, partial or interleaved (steps or strains out of
    order, non-finite strains), naming what is wrong."""
    with _reading(path):
        return _analyze_run(path, strains, bins, region, estimator)


class _reading:
    """Turn the errors of reading a damaged file (HDF5 errors, missing datasets, bad shapes) into a
    RunFileError naming the file; our own errors pass through."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if exc is None or isinstance(exc, SimshearError) or not isinstance(exc, Exception):
            return False
        if isinstance(exc, (OSError, KeyError, RuntimeError, IndexError, ValueError, TypeError)):
            text = " ".join(str(exc).split())[:200] or type(exc).__name__
            raise RunFileError(f"{self.path}: cannot be analysed, the file is damaged ({text})") from None
        return False


def _analyze_run(path, strains, bins, region, estimator) -> RunAnalysis:
    run = read_run(path)
    check_series(run)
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
            a_fit = fab.estimator("binned").a
            if fab.n_contacts < MIN_FIT_CONTACTS or not a_fit <= 1.0:
                entry["warning"] = (
                    f"unreliable fit: {fab.n_contacts} contacts (at least {MIN_FIT_CONTACTS} wanted), a = {a_fit:.3g}"
                    + (" > 1 is no distribution" if a_fit > 1.0 else "")
                )
                notes.append(f"gamma = {got:.4g}: {entry['warning']}")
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
    if "a" in table and np.any(np.asarray(table["a"]) > 1.0):
        k = int(np.argmax(np.asarray(table["a"]) > 1.0))
        notes.append(
            f"the contact-normal anisotropy a exceeds 1 from gamma = {float(table['shear_strain'][k]):.4g} "
            "(no distribution has a > 1): too few contacts for a Fourier fit; the fabric series is meaningless there"
        )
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
    ensembles: list[tuple[str, Ensemble]] = field(default_factory=list)  # (label, statistics) per group
    notes: list[str] = field(default_factory=list)  # why runs were not averaged

    def lines(self) -> list[str]:
        """A short human summary, one line per fact."""
        out = []
        for ra in self.runs:
            s = ra.summary
            out.append(f"{ra.label} ({ra.path.name}): {ra.status['text']}")
            if ra.table is None:
                out.extend(ra.notes)
                continue
            out.extend(_initial_state_lines(s["initial_state"]))
            out.extend(_peak_lines(s["peaks"]))
            out.append(
                f"  final q/p = {s['final_stress_ratio']:.3f}, eps_v = {s['final_volumetric_strain']:.4g} "
                "(compression +)"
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
                out.extend(_dilatancy_lines(s))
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
        for label, ens in self.ensembles:
            out.extend(_ensemble_lines(label, ens))
        for n in self.notes:
            out.append(f"note: {n}")
        out.append(f"wrote {len(self.files)} files to {self.out}")
        return out


def _fmt(x, spec: str) -> str:
    return "n/a" if x is None or not math.isfinite(x) else format(x, spec)


def _initial_state_lines(st: dict[str, Any]) -> list[str]:
    """The gamma = 0 state, two lines."""
    return [
        f"  at gamma = {_fmt(st['shear_strain'], '.3g')}: e = {_fmt(st['void_ratio'], '.4f')}, "
        f"K0 = sigma_xx/sigma_yy {_fmt(st['k0_circle'], '.3f')} (circle), {_fmt(st['k0_walls'], '.3f')} (walls); "
        f"q/p = {_fmt(st['stress_ratio'], '.3f')} @ {_fmt(st['theta_sigma_deg'], '.1f')} deg",
        f"    fabric a = {_fmt(st['a'], '.3f')} @ {_fmt(st['theta_a_deg'], '.1f')} deg, "
        f"a_n = {_fmt(st['a_n'], '.3f')} @ {_fmt(st['theta_n_deg'], '.1f')} deg, "
        f"coordination number {_fmt(st['coordination_number'], '.2f')}",
    ]


def _peak_lines(peaks: dict[str, Any]) -> list[str]:
    out = []
    for key, name in (("stress_ratio", "q/p (circle)"), ("boundary_stress_ratio", "tau/sigma (top wall)")):
        p = peaks[key]
        first = (
            f"first peak {_fmt(p['first_y'], '.3f')} at gamma = {_fmt(p['first_x'], '.4f')}"
            if p["found"]
            else "no first peak (no softening by 5% after a maximum)"
        )
        out.append(
            f"  {name}: {first}; maximum {_fmt(p['max_y'], '.3f')} at gamma = {_fmt(p['max_x'], '.4f')}"
        )
    return out


def _dilatancy_lines(s: dict[str, Any]) -> list[str]:
    """Eqs 21/22 per variant, the default first."""
    d = s["dilatancy"]
    out = []
    cs = s["critical_state"]
    out.append(f"  M = {_fmt(cs['M'], '.3f')} ({d['default']}): {cs['how']}")
    order = [d["default"]] + [v for v in d["variants"] if v != d["default"]]
    for v in order:
        r = d["variants"].get(v)
        if r is None:
            continue
        bf = r.get("best_fit_M") or {}
        out.append(
            f"  dilatancy {v}{' (default)' if v == d['default'] else ''}: M = {_fmt(r['critical']['M'], '.3f')}, "
            f"MAE Eq 21 = {_fmt(r['mae_eq21'], '.4f')}, Eq 22 = {_fmt(r['mae_eq22'], '.4f')}; "
            f"best-fit M {_fmt(bf.get('M_eq21'), '.3f')} / {_fmt(bf.get('M_eq22'), '.3f')} "
            f"(MAE {_fmt(bf.get('mae_eq21'), '.4f')} / {_fmt(bf.get('mae_eq22'), '.4f')})"
        )
    out.append(
        f"    (gamma >= {s['dilatancy_compared_from_gamma']:.3g}; max dilatancy rate {_fmt(s['max_dilatancy_rate'], '.3f')}; "
        "plastic = total - elastic from the affine isotropic moduli)"
    )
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
    with _reading(paths[0] if len(paths) == 1 else ", ".join(map(str, paths))):
        return _write_all(analyses, paths, out, parts, opts)


def _write_all(analyses, paths, out, parts, opts) -> AnalysisResult:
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
    ensembles, ens_notes = realisation_ensembles(analyses)
    for label, ens in ensembles:
        d = out if len(ensembles) == 1 else out / f"ensemble_{label}"
        files.extend(write_ensemble(ens, d))
        files.extend(
            write_ensemble_figures(ens, d / "ensemble" if len(ensembles) == 1 else d, opts["formats"], parts)
        )
    # the gamma = 0 states as a markdown table (one column per run, one per ensemble: mean +- se)
    states: dict[str, Any] = {
        ra.label: ra.summary["initial_state"] for ra in analyses if ra.table is not None
    }
    for label, ens in ensembles:
        pre = "initial_state."
        states[f"{label}, {ens.n} runs"] = {
            k[len(pre) :]: v for k, v in ens.scalars.items() if k.startswith(pre)
        }
    if states:
        p = out / "initial_state.md"
        p.write_text(initial_state_markdown(states) + "\n")
        files.append(p)
    if several:
        p = out / "summary.json"
        doc: dict[str, Any] = {
            "runs": {ra.label: ra.summary for ra in analyses},
            "layout": "per-run files in <label>/, overlaid Figs 4, 10, 12, 13 here; realisations of one "
            "setting: ensemble.json, ensemble.csv, ensemble_curves.csv and ensemble/ (figures with bands) "
            "here, or ensemble_<label>/ per group when the runs are several settings",
        }
        if len(ensembles) == 1:
            doc["ensemble"] = ensembles[0][1].as_dict()
        elif ensembles:
            doc["ensembles"] = {label: ens.as_dict() for label, ens in ensembles}
        if ens_notes:
            doc["ensemble_notes"] = ens_notes
        p.write_text(json.dumps(_finite(doc), indent=2))
        files.append(p)
        for ra in analyses:
            q = out / ra.label / "summary.json"
            q.write_text(json.dumps(_finite(ra.summary), indent=2))
            files.append(q)
    else:
        p = out / "summary.json"
        p.write_text(json.dumps(_finite(analyses[0].summary), indent=2))
        files.append(p)
    return AnalysisResult(analyses, out, files, tuple(parts), ensembles, ens_notes)


# ---------------------------------------------------------------------------------------------
# Realisations


def realisation_ensembles(analyses: Sequence[RunAnalysis]) -> tuple[list[tuple[str, Ensemble]], list[str]]:
    """Group complete simple-shear runs into realisations of one setting (resolved configs equal but for
    seed and name, :func:`simshear.analysis.ensemble.group_realisations`) and compute the statistics of
    each group of two or more (:func:`simshear.analysis.ensemble.ensemble_statistics`). Returns
    ([(group label, Ensemble)], notes saying which runs were left out and why)."""
    notes: list[str] = []
    if len(analyses) < 2:
        return [], notes
    members, configs = [], []
    for ra in analyses:
        if ra.table is None:
            continue
        if not ra.status.get("complete"):
            notes.append(f"{ra.label}: not complete ({ra.status.get('state')}), left out of the ensemble")
            continue
        try:
            configs.append(ra.run.config.model_dump(mode="json"))
        except Exception as exc:  # noqa: BLE001 - an older config schema cannot be compared
            notes.append(f"{ra.label}: config not comparable ({exc}), left out of the ensemble")
            continue
        members.append(ra)
    if len(members) < 2:
        return [], notes
    groups, diff_notes = group_realisations(configs, [ra.label for ra in members])
    notes.extend(diff_notes)

    def label_of(k):
        return members[k].label

    out, used = [], set()
    for g in groups:
        if len(g) < 2:
            if len(groups) > 1:
                notes.append(f"{label_of(g[0])}: no other realisation of its setting, not averaged")
            continue
        label = group_label([str(configs[k].get("name")) for k in g], len(out) + 1)
        while label in used:
            label += "+"
        used.add(label)
        runs = [members[k] for k in g]
        ens = ensemble_statistics(
            [ra.summary for ra in runs], [ra.table.columns for ra in runs], [ra.label for ra in runs]
        )
        out.append((label, ens))
    return out, notes


def group_label(names: Sequence[str], k: int) -> str:
    """Label of a group of realisations: their common name, or the common stem of names like dense_1,
    dense_2 (-> dense), else group<k>."""
    if len(set(names)) == 1:
        return names[0]
    return os.path.commonprefix(list(names)).rstrip("_-. 0123456789") or f"group{k}"


def _pm(st: dict[str, float], spec: str) -> str:
    m, se = st.get("mean", math.nan), st.get("se", math.nan)
    if m is None or not math.isfinite(m):
        return "n/a"
    return format(m, spec) + (f" +- {format(se, spec)}" if se is not None and math.isfinite(se) else "")


def _ensemble_lines(label: str, ens: Ensemble) -> list[str]:
    """The ensemble section of the printout: mean +- standard error of the main figures, the claims."""
    S = ens.scalar
    out = [f"ensemble {label}: {ens.n} realisations ({', '.join(ens.labels)}); mean +- standard error"]
    out.append(
        f"  at gamma = 0: e = {_pm(S('initial_state.void_ratio'), '.4f')}, K0 = {_pm(S('initial_state.k0_circle'), '.3f')} "
        f"(circle), {_pm(S('initial_state.k0_walls'), '.3f')} (walls); q/p = {_pm(S('initial_state.stress_ratio'), '.3f')}; "
        f"a = {_pm(S('initial_state.a'), '.3f')} @ {_pm(S('initial_state.theta_a_deg'), '.1f')} deg "
        f"(axial mean, resultant length R = {S('initial_state.theta_a_deg').get('R', math.nan):.2f}); "
        f"z = {_pm(S('initial_state.coordination_number'), '.2f')}"
    )
    fr = ens.fractions.get("peaks.stress_ratio.found", {}).get("fraction", math.nan)
    out.append(
        f"  q/p (circle): first peak {_pm(S('first_peak_stress_ratio'), '.3f')} at gamma = "
        f"{_pm(S('shear_strain_at_first_peak'), '.4f')} (found in {fr:.0%}); maximum "
        f"{_pm(S('max_stress_ratio'), '.3f')} at gamma = {_pm(S('shear_strain_at_max_stress_ratio'), '.4f')}"
    )
    out.append(
        f"  tau/sigma (top wall): first peak {_pm(S('first_peak_boundary_stress_ratio'), '.3f')} at gamma = "
        f"{_pm(S('shear_strain_at_first_peak_boundary'), '.4f')}; maximum {_pm(S('max_boundary_stress_ratio'), '.3f')}"
    )
    out.append(
        f"  final eps_v = {_pm(S('final_volumetric_strain'), '.4g')}; MAE Eq 14 = {_pm(S('mae_eq14'), '.4f')}, "
        f"Eq 16 = {_pm(S('mae_eq16'), '.4f')}; M = {_pm(S('critical_stress_ratio'), '.3f')}"
    )
    variants = sorted({k.split(".")[2] for k in ens.scalars if k.startswith("dilatancy.variants.")})
    for v in variants:
        b = f"dilatancy.variants.{v}"
        out.append(
            f"  dilatancy {v}: MAE Eq 21 = {_pm(S(b + '.mae_eq21'), '.4f')}, Eq 22 = {_pm(S(b + '.mae_eq22'), '.4f')}; "
            f"best-fit M {_pm(S(b + '.best_fit_M.M_eq21'), '.3f')} / {_pm(S(b + '.best_fit_M.M_eq22'), '.3f')}"
        )
    out.append("  the paper's findings, fraction of realisations in which they hold (mean value +- se):")
    for name, c in ens.claims.items():
        val = _pm({"mean": c["value_mean"], "se": c["value_se"]}, ".3g")
        out.append(f"    {name}: {c['holds_in']}/{c['decided']} ({val}) - {c['definition']}")
    for n in ens.notes:
        out.append(f"  note: {n}")
    return out


def write_ensemble_figures(
    ens: Ensemble, out: Path, formats: Sequence[str], parts: Sequence[str] = PARTS
) -> list[Path]:
    """Figs 4, 5, 10, 11, 12, 13 of an ensemble: mean curves with a band of +- one standard error on the
    common strain grid, and the MAE of Eqs 21, 22 against M (fig13b). Returns the paths."""
    from simshear.analysis import figures as F

    if not ens.grid.size:
        return []
    out = Path(out)
    x, C = ens.grid, ens.curves
    paths: list[Path] = []
    n = rf" (mean $\pm$ se, {ens.n} runs)"

    def cv(col, label, style="-", deg=False):
        if col not in C:
            return None
        f = np.degrees if deg else (lambda v: v)
        return (f(C[col]["mean"]), f(C[col]["se"]), label, style)

    def panel(curves, ylabel, hline=None):
        return ([c for c in curves if c is not None], ylabel, hline)

    def save(fig, stem):
        fig.axes[0].set_title(n.strip(), fontsize=7)
        paths.extend(F.save(fig, out / stem, formats, dpi=FIGURE_DPI))

    pk = ens.scalar("shear_strain_at_first_peak")
    se = pk["se"] if math.isfinite(pk["se"]) else 0.0
    span = (pk["mean"] - se, pk["mean"] + se, "first peak of q/p") if math.isfinite(pk["mean"]) else None
    if "series" in parts:
        save(F.fig_bands(x, [
            panel([cv("stress_ratio", "$q/p$ (circle)"), cv("boundary_stress_ratio", r"$\tau/\sigma$ (top wall)", "--")],
                  r"$q/p$, $\tau/\sigma$ (-)"),
            panel([cv("volumetric_strain", r"$\varepsilon_v$")], r"$\varepsilon_v$ (-), compression +", 0.0),
        ], vspan=span), "fig04_stress_strain")  # fmt: skip
        save(F.fig_bands(x, [panel([cv("theta_sigma", r"$\theta_\sigma$", deg=True),
                                    cv("theta_strain_rate_window", r"$\theta_{\dot\varepsilon}$", "--", deg=True)],
                                   "principal direction (deg)")]), "fig05_principal_directions")  # fmt: skip
    if "fabric" in parts:
        save(F.fig_bands(x, [panel([cv("a", "$a$"), cv("a_n", "$a_n$", "--"), cv("a_t", "$a_t$", ":")],
                                   "anisotropy coefficient (-)")]), "fig10_anisotropy")  # fmt: skip
        save(F.fig_bands(x, [panel([cv("theta_a", r"$\theta_a$", deg=True), cv("theta_n", r"$\theta_n$", "--", deg=True),
                                    cv("theta_t", r"$\theta_t$", ":", deg=True), cv("theta_sigma", r"$\theta_\sigma$", "k-", deg=True)],
                                   "principal direction (deg)")]), "fig11_directions")  # fmt: skip
    if "qp" in parts:
        save(F.fig_bands(x, [panel([cv("stress_ratio", "DEM"), cv("qp_eq14", "Eq (14)", "--"), cv("qp_eq16", "Eq (16)", ":")],
                                   r"stress ratio $q/p$ (-)")]), "fig12_stress_fabric")  # fmt: skip
    if "dilatancy" in parts:
        save(F.fig_bands(x, [panel([cv("dilatancy_rate", "DEM"), cv("dilatancy_eq21", "Eq (21)", "--"),
                                    cv("dilatancy_eq22", "Eq (22)", ":")],
                                   r"$d\varepsilon_v/d\varepsilon_s$ (-), dilation $<0$", 0.0)]),
             "fig13_stress_dilatancy")  # fmt: skip
        curves, marks = [], []
        for k, v in enumerate(
            sorted({key.split(".")[2] for key in ens.vectors if key.startswith("dilatancy.variants.")})
        ):
            b = f"dilatancy.variants.{v}.mae_vs_M"
            if f"{b}.eq21" not in ens.vectors:
                continue
            M = np.asarray(ens.vectors[f"{b}.M"]["mean"])
            Mc = ens.scalar(f"dilatancy.variants.{v}.critical.M")["mean"]
            for eq, st in (("eq21", "-"), ("eq22", "--")):
                vv = ens.vectors[f"{b}.{eq}"]
                curves.append((vv["mean"], vv["se"], f"{v}: Eq {eq[2:]} (M = {Mc:.3f})", f"C{k}{st}"))
            marks.append(Mc)
        if curves:
            fig = F.fig_error_vs_M(M, curves, marks)
            save(fig, "fig13b_dilatancy_error_vs_M")
    return paths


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


def _error_vs_M_figure(F, dil: dict[str, Any]):
    """MAE of Eqs 21 and 22 against M for each stress-dilatancy variant of one run (None without)."""
    curves, marks, M = [], [], None
    for k, (v, r) in enumerate(dil.get("variants", {}).items()):
        scan = r.get("mae_vs_M")
        if not scan:
            continue
        M = scan["M"]
        Mc = r["critical"]["M"]
        curves.append((scan["eq21"], None, f"{v}: Eq 21 (M = {Mc:.3f})", f"C{k}-"))
        curves.append((scan["eq22"], None, f"{v}: Eq 22", f"C{k}--"))
        marks.append(Mc)
    return F.fig_error_vs_M(M, curves, marks) if curves else None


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
        # first peaks (filled) and global maxima (open) of both curves, as in summary.json
        for r, ra in enumerate(shear):
            col = ax1.lines[r].get_color()
            for key in ("stress_ratio", "boundary_stress_ratio"):
                pk = ra.summary["peaks"][key]
                if pk["found"]:
                    ax1.plot(pk["first_x"], pk["first_y"], "v", color=col, ms=4)
                ax1.plot(pk["max_x"], pk["max_y"], "^", color=col, ms=4, mfc="none")
        ax1.plot([], [], "kv", ms=4, label="first peak (smoothed)")
        ax1.plot([], [], "k^", ms=4, mfc="none", label="maximum")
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
                f"M = {t.meta['critical']['M']:.3f}, {t.meta['dilatancy_default']} strains, "
                rf"$\gamma \geq$ {t.meta['dilatancy_compare_from_gamma']:.2g}",
                fontsize=7,
            )
            save(fig, d / "fig13_stress_dilatancy")
        if "dilatancy" in parts:
            fig = _error_vs_M_figure(F, ra.summary["dilatancy"])
            if fig is not None:
                save(fig, d / "fig13b_dilatancy_error_vs_M")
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
