"""Scenes: what is simulated, as stages over the same engine."""

from __future__ import annotations

from typing import Any

from simshear.config import Material, Numerics
from simshear.core import ENERGY_GROWTH, NumericalError
from simshear.engine import Engine
from simshear.state import Particles, Walls

# the engine's parameter names as the user sets them in a config
_CONFIG_TERMS = {
    "dt_factor": "numerics.timestep_factor",
    "overlap_limit": "numerics.max_overlap_ratio",
    "raise kn": "raise material.kn",
    "vmax": "servo.max_velocity",
}


def in_config_terms(message: str) -> str:
    """An engine message with its parameter names replaced by the config keys that set them."""
    for name, key in _CONFIG_TERMS.items():
        message = message.replace(name, key)
    return message


def build_engine(
    particles: Particles,
    walls: Walls,
    material: Material,
    numerics: Numerics,
    friction: float,
    gravity=(0.0, 0.0),
    bbox=None,
) -> Engine:
    """The engine of a scene from its config sections; `friction` is the interparticle value of the
    stage (it changes between stages), stiffnesses are combined as `material.stiffness_convention` says."""
    k = material.contact_stiffness()
    return Engine(
        particles,
        walls,
        kn_pp=k["kn_pp"],
        ks_pp=k["ks_pp"],
        mu_pp=friction,
        kn_pw=k["kn_pw"],
        ks_pw=k["ks_pw"],
        mu_pw=material.wall_friction,
        alpha=material.local_damping,
        beta_n=material.normal_damping_ratio,
        beta_t=material.tangential_damping_ratio,
        gravity=gravity,
        dt=numerics.timestep,
        dt_factor=numerics.timestep_factor,
        threads=numerics.threads,
        overlap_limit=numerics.max_overlap_ratio,
        bbox=bbox,
    )


#: the energy terms whose magnitudes make up the turnover of a stage's budget [J/m]
_TURNOVER = ("boundary_work", "gravity_work", "kinetic", "elastic", "friction", "damping", "dashpot")


def check_energy_growth(step: int, row: dict[str, Any], elastic0: float) -> None:
    """Energy growing without a source (a record's health check, shared by the scenes with walls).

    Every joule the integration creates by itself shows up as the error of the energy budget (boundary
    work = d kinetic + d elastic + dissipation + error), while a stable run keeps it at O(dt^2) of the
    energy turned over (measured ~1e-4). An error above 10% of the turnover (work, stored and kinetic
    energy, dissipation, all in magnitude, plus `elastic0` [J/m], the elastic energy at the start of the
    stage) means the integration is injecting energy: a timestep too large for the stiffness, usually.
    `row` holds the `energy_*` entries of `Engine.energy` [J/m]; NumericalError at `step`."""
    turnover = elastic0 + sum(abs(float(row[f"energy_{k}"])) for k in _TURNOVER)
    if turnover > 0 and abs(row["energy_error"]) > 0.1 * turnover:
        raise NumericalError(
            ENERGY_GROWTH,
            step,
            f"energy budget error {row['energy_error']:.3g} J/m against {turnover:.3g} J/m turned over",
        )


def overlap_warning(ratio: float, warn_at: float, where: str) -> str:
    """The warning for an overlap of `ratio` of the smaller radius beyond `warn_at` (both [-]), at
    `where` (e.g. "gamma = 0.0120")."""
    return (
        f"overlaps reach {ratio:.1%} of the smaller radius at {where} "
        f"(more than numerics.overlap_warning_ratio = {warn_at:.0%}): contacts are soft for this stress; "
        "raise material.kn or lower the stress"
    )
