"""The inertial number of a shear: is the run quasi-static, i.e. comparable with the paper's test?

I = gamma_dot d_mean sqrt(rho / p) (GDR MiDi, Eur. Phys. J. E 14, 341-365, 2004): the shear rate
gamma_dot [1/s] is the mean over the shear, (gamma_end - gamma_start) / (t_end - t_start), d_mean [m]
the mean disk diameter by number, rho [kg/m^3] the solid density and p [Pa] the mean of the
measurement circle's mean stress over the shear. Below about 1e-3 the stress ratio of sheared disks
and spheres no longer depends on the rate (the mu(I) law is flat there to within ~0.01 in q/p).

Used by the analysis summary (:func:`run_inertial_number`), the run printout (``simshear.runner``) and
the accuracy study (``simshear.study``): one formula, one threshold.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from simshear.io.hdf5 import Run

__all__ = [
    "QUASI_STATIC_I",
    "inertial_number",
    "mean_shear_rate",
    "run_inertial_number",
    "shear_inertial_number",
]

# Quasi-static bound on the inertial number: below ~1e-3 the stress ratio of a sheared granular material
# no longer depends on the shear rate (GDR MiDi, Eur. Phys. J. E 14, 341-365, 2004), so a run above it
# is not comparable with the paper's (quasi-static) test.
QUASI_STATIC_I = 1e-3


def inertial_number(gamma_rate: float, d_mean: float, density: float, p: float) -> float:
    """I = gamma_dot d sqrt(rho / p) (-): shear rate [1/s], mean diameter [m], density [kg/m^3], mean
    stress [Pa]. Quasi-static below ~1e-3 (:data:`QUASI_STATIC_I`)."""
    return float(gamma_rate * d_mean * math.sqrt(density / p)) if p > 0 else math.nan


def mean_shear_rate(gamma, time) -> float:
    """Mean shear rate [1/s] of a series: (gamma_end - gamma_start) / (t_end - t_start) over shear strain
    (T,) and time (T,) [s]; NaN for fewer than two records or no elapsed time."""
    gamma, time = np.asarray(gamma, dtype=float), np.asarray(time, dtype=float)
    ok = len(gamma) > 1 and time[-1] > time[0]
    return float((gamma[-1] - gamma[0]) / (time[-1] - time[0])) if ok else math.nan


def shear_inertial_number(gamma, time, p, d_mean: float, density: float) -> dict[str, Any]:
    """The shear's inertial number from its series: shear strain (T,), time (T,) [s], mean stress p (T,)
    [Pa] (averaged, NaN ignored), mean diameter d_mean [m], density [kg/m^3]. A dict with I, its
    ingredients, and a ``warning`` when I >= :data:`QUASI_STATIC_I`."""
    g_rate = mean_shear_rate(gamma, time)
    p_mean = float(np.nanmean(p)) if len(p) else math.nan
    I = inertial_number(g_rate, d_mean, density, p_mean)
    res = {
        "I": I, "shear_rate": g_rate, "mean_diameter": d_mean, "density": density, "mean_stress": p_mean,
        "formula": "I = gamma_dot * d_mean * sqrt(rho / p)",
        "comment": "quasi-static if I < 1e-3 (GDR MiDi 2004: below it q/p does not depend on the shear rate)",
    }  # fmt: skip
    if not I < QUASI_STATIC_I:
        res["warning"] = (
            f"inertial number I = {I:.3g} >= {QUASI_STATIC_I:g}: the shear is not quasi-static "
            "(lower the rate of the shear stage: shear.side_wall_rate / shear.top_velocity, shear.shear_rate of a "
            "periodic cell, compression.axial_strain_rate; or material.density)"
        )
    return res


def run_inertial_number(run: Run, gamma, time, p) -> dict[str, Any]:
    """The shear's inertial number from a run's series (shear strain, time [s], mean stress p [Pa]):
    :func:`shear_inertial_number` with the mean diameter of the disks of the first frame (of the
    config's radii and counts without a frame) and the config's density."""
    cfg = run.config
    rho = float(cfg.material.density)
    r = (
        run.frame(0).particles["radius"]
        if run.n_frames
        else np.repeat(cfg.specimen.radii, cfg.specimen.counts)
    )
    return shear_inertial_number(gamma, time, p, 2.0 * float(np.mean(r)), rho)
