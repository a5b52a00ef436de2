"""Stiff and extreme cases of the tiny simple-shear scene (60 disks) and of the Engine.

Each case either completes with sane, stated results (finite series, servo stress within a few percent,
overlaps reported) or stops with a clear error naming the cause and the knob: NumericalError / exit 3
for a numerical failure, ConfigError / exit 2 for a config that cannot work. Never a traceback.
The shear is short (gamma = 0.005) so that the default part of this file stays under a minute.
"""

from __future__ import annotations

import math
import re
import subprocess

import numpy as np
import pytest
from conftest import ROOT, simshear

from simshear import config as cfgmod
from simshear.core import OVERLAP, NumericalError
from simshear.engine import Engine
from simshear.errors import ConfigError
from simshear.io.hdf5 import read_run
from simshear.plan import plan
from simshear.scenes.simple_shear import SimpleShear
from simshear.state import Particles

TINY = str(ROOT / "configs/tiny.yaml")
SHORT = ["shear.target_shear_strain=0.005", "output.frame_strains=[0.0]", "output.frame_interval=0.005"]


def stiffer(x: float) -> list[str]:
    # Stiffer contacts overlap less, so the densest packing this preparation makes is looser: with kn x 100
    # the frictionless preparation of the tiny specimen reaches e = 0.323 (0.267 at the paper's kn), so
    # the target void ratio moves with it.
    springs = (("kn", 1e8), ("ks", 6e7), ("wall_kn", 1e8), ("wall_ks", 6e7))
    return [f"material.{k}={v * x!r}" for k, v in springs] + [
        "specimen.void_ratio=0.33",
        "specimen.void_ratio_tolerance=0.03",
    ]


def run_tiny(tmp_path, extra: list[str], name: str = "run"):
    """Run the tiny scene with SHORT + extra overrides through the library; return (cfg, sim, run)."""
    cfg = cfgmod.load(TINY, SHORT + extra)
    out = tmp_path / f"{name}.h5"
    sim = SimpleShear(cfg, out)
    sim.run()
    return cfg, sim, read_run(out)


def cli(*args: str) -> subprocess.CompletedProcess:
    return simshear(*args)  # in this process: the exit code and messages of the command line


def assert_sane(cfg, run, servo_tol: float = 0.03) -> dict:
    """Finite series, the run complete at the target, the servo within servo_tol of the normal stress."""
    s = run.series
    assert run.status["state"] == "complete"
    for name in ("stress", "shear_strain", "volumetric_strain", "top_normal_stress", "fabric_circle"):
        assert np.all(np.isfinite(s[name])), name
    assert s["shear_strain"][-1] == pytest.approx(cfg.shear.target_shear_strain, abs=1e-4)
    servo = np.max(np.abs(s["top_normal_stress"] / cfg.shear.normal_stress - 1.0))
    assert servo < servo_tol, servo
    return {"servo_error": servo, "max_overlap_ratio": float(np.max(s["max_overlap_ratio"]))}


def no_traceback(p: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in p.stderr, p.stderr
    assert "Traceback" not in p.stdout, p.stdout


# ---------------------------------------------------------------------------------------------
# Stiffness


def test_stiffness_100x_completes_with_smaller_overlaps(tmp_path):
    # kn, ks, wall_kn, wall_ks x 100 with the automatic timestep: dt shrinks by 10 (dt ~ sqrt(m/k)), so
    # the run is stable and 10x longer; overlaps shrink ~100x (same forces on stiffer springs): expected
    # to complete, servo within 3%, largest overlap below 0.1% of the smaller radius.
    cfg, sim, run = run_tiny(tmp_path, stiffer(100.0))
    got = assert_sane(cfg, run)
    assert got["max_overlap_ratio"] < 1e-3, got
    assert sim.eng.dt == pytest.approx(0.1 * plan(cfgmod.load(TINY)).timestep, rel=1e-6)


@pytest.mark.slow
def test_stiffness_10000x_completes_or_stops_naming_the_cause(tmp_path):
    # x 10,000: dt 100x smaller (1.08e-7 s), 100x more steps (3.6 million: 46 s on a quiet machine, 5 min
    # on a loaded one, the fast suite's longest test, so slow-marked). Expected: complete
    # like the 100x case (measured: servo within 2.2%, largest overlap 3.4e-6 of the radius), or stop with a
    # NumericalError whose message NAMES the cause (no bare "status N") and the knob to change. (Before
    # cb3533d the scene's energy-growth check compared the kinetic energy left from the consolidation,
    # 0.016 J/m, with the work and the tiny stored energy of such stiff springs, 2.8e-4 J/m, and stopped
    # here at the first record as a false alarm with an unnamed cause 6.)
    try:
        cfg, sim, run = run_tiny(tmp_path, stiffer(1.0e4))
    except NumericalError as exc:
        msg = str(exc)
        assert not msg.startswith("status "), msg
        assert "numerics.timestep_factor" in msg or "kn" in msg
        return
    # The top wall's stress in the shear is realisation-dependent at this stiffness: a 60-disk specimen
    # 10,000x stiffer than the paper's loses part of its top contacts for a record or two (overlaps of
    # 1e-6 of the radius; the servo speed limit caps the recovery). Measured, largest departure of the 6
    # records from 130 kPa: seed 3 2.2% and seed 4 40% (core before the one-sweep rewrite, 6e282b1),
    # 9.5% and 17% after it (round-off changes the specimen). So the bound here is 50%, which still
    # catches a servo that lost the specimen; the 100x case above keeps the 3% bound.
    got = assert_sane(cfg, run, servo_tol=0.5)
    assert got["max_overlap_ratio"] < 1e-5, got


# ---------------------------------------------------------------------------------------------
# Size ratio, friction, damping


def test_radius_ratio_10_gives_a_run_or_a_clear_message(tmp_path):
    # radii 1 mm and 10 mm (mass ratio 100) in a 12 cm frame (the 20 mm disks must stay below half the
    # specimen's size). The timestep follows the 1 mm disks (3x smaller than the paper's), the Verlet
    # skin is 0.3 mm. Expected: a completed run with sane results, or, if this bimodal mix cannot meet
    # the void ratio, exit 2 naming specimen.void_ratio; never a traceback or a numerical failure.
    args = [
        "specimen.radii=[0.001, 0.01]",
        "specimen.counts=[100, 20]",
        "specimen.width=0.12",
        "walls.length=0.18",
        "specimen.void_ratio=0.25",
        "specimen.void_ratio_tolerance=0.05",
        "measurement.circle_radius=0.025",
    ]
    out = tmp_path / "ratio.h5"
    p = cli("run", TINY, "-o", str(out), "--quiet", *(f"--set={a}" for a in SHORT + args))
    no_traceback(p)
    assert p.returncode in (0, 2), p.stderr
    if p.returncode == 0:
        cfg = cfgmod.load(TINY, SHORT + args)
        assert_sane(cfg, read_run(out))
    else:
        assert "specimen.void_ratio" in p.stderr


@pytest.mark.parametrize("mu", [0.0, 10.0])
def test_extreme_friction_completes(tmp_path, mu):
    # shear.friction 0 (frictionless disks: only geometry resists, q/p small but positive) and 10 (no
    # sliding at all in practice: contacts roll or stick). Neither changes the stability limit, which
    # depends on the stiffnesses and masses only: expected to complete with the servo within 5% (at mu = 0
    # the packing consolidated at mu = 1 loses its friction at once and settles: a servo transient of
    # 3.5% measured; 1% at mu = 10).
    cfg, _, run = run_tiny(tmp_path, [f"shear.friction={mu}"], name=f"mu{mu}")
    assert_sane(cfg, run, servo_tol=0.05)
    qp = run.series["stress"]
    assert np.all(np.isfinite(qp))


def test_no_damping_at_all_completes_or_names_the_consolidation(tmp_path):
    # local_damping 0 and no dashpots: only friction dissipates. The leapfrog is symplectic, so the
    # energy stays bounded (no blow-up); but the packing may never come to rest, in which case
    # consolidation stops at consolidation.max_time with a ConfigError naming it. Expected: one of
    # the two, and if it completes the energy balance closes to 1% of the boundary work.
    extra = [
        "material.local_damping=0.0",
        "material.normal_damping_ratio=0.0",
        "material.tangential_damping_ratio=0.0",
        "consolidation.max_time=1.0",
    ]
    try:
        cfg, _, run = run_tiny(tmp_path, extra)
    except ConfigError as exc:
        assert "consolidation.max_time" in str(exc)
        return
    assert_sane(cfg, run, servo_tol=0.05)
    err = abs(run.series["energy_error"][-1])
    assert err <= 0.01 * abs(run.series["energy_boundary_work"][-1]) + 1e-9


# ---------------------------------------------------------------------------------------------
# Overlaps: very high stress


def test_large_but_allowed_overlaps_are_flagged(tmp_path):
    # 1 MPa on contacts of kn = 5e7 N/m: about 8 times the paper's 130 kPa, so mean overlaps of ~5% of the
    # radius (forces ~ sigma d = 1e6 x 8e-3 N on 5e7 N/m) and 13% in the strongest force chains (measured).
    # Below the stop limit (25%; at 2 MPa the consolidation already stops on it), so the run completes,
    # but the scene must flag it (OVERLAP_WARNING = 5%): a warning in the run file's status and from the CLI.
    extra = ["consolidation.normal_stress=1.0e6", "shear.normal_stress=1.0e6"]
    out = tmp_path / "hi.h5"
    p = cli("run", TINY, "-o", str(out), *(f"--set={a}" for a in SHORT + extra))
    no_traceback(p)
    assert p.returncode == 0, p.stderr
    run = read_run(out)
    ratio = float(np.max(run.series["max_overlap_ratio"]))
    assert 0.05 < ratio < 0.25, ratio
    assert "overlap" in run.status["warnings"]
    assert "overlap" in (p.stderr + p.stdout)


def test_very_high_stress_stops_with_overlap_naming_the_knobs(tmp_path):
    # 1e8 Pa: contact forces ~ 1e8 x 8e-3 = 8e5 N on 5e7 N/m springs would need overlaps of several radii;
    # the engine stops at numerics.max_overlap_ratio (25% of the smaller radius) with exit 3, and the
    # message says why (excessive overlap) and which config keys to change (material.kn, the timestep factor,
    # numerics.max_overlap_ratio).
    extra = ["consolidation.normal_stress=1.0e8", "shear.normal_stress=1.0e8"]
    p = cli("run", TINY, "-o", str(tmp_path / "vhi.h5"), "--quiet", *(f"--set={a}" for a in SHORT + extra))
    no_traceback(p)
    assert p.returncode == 3, (p.returncode, p.stderr)
    assert "excessive overlap" in p.stderr
    assert "material.kn" in p.stderr and "numerics.max_overlap_ratio" in p.stderr  # the config keys


# ---------------------------------------------------------------------------------------------
# Hand-set timestep around the stability limit


def _dt_crit() -> float:
    return plan(cfgmod.load(TINY)).critical_timestep


def test_timestep_just_below_the_limit_runs(tmp_path):
    # 0.99 x the critical estimate: the estimate is a Gershgorin bound (conservative), so this is stable:
    # expected to complete with sane results (the servo within 3%).
    dt = 0.99 * _dt_crit()
    cfg, sim, run = run_tiny(tmp_path, [f"numerics.timestep={dt!r}"])
    assert sim.eng.dt == dt
    assert_sane(cfg, run)


def test_timestep_just_above_the_limit_is_refused_with_exit_2(tmp_path):
    # 1.01 x the limit: refused before running, exit 2, the message names numerics.timestep and the limit.
    crit = _dt_crit()
    p = cli("run", TINY, "-o", str(tmp_path / "x.h5"), f"--set=numerics.timestep={1.01 * crit!r}")
    no_traceback(p)
    assert p.returncode == 2, p.stderr
    assert "numerics.timestep" in p.stderr and "stability limit" in p.stderr
    assert f"{crit:.4g}" in p.stderr


def test_timestep_above_the_limit_is_refused_with_exit_2_when_quiet(tmp_path):
    # the same as above with --quiet: expected exit 2 and the same message, no traceback.
    p = cli(
        "run", TINY, "-o", str(tmp_path / "x.h5"), "--quiet", f"--set=numerics.timestep={1.01 * _dt_crit()!r}"
    )
    no_traceback(p)
    assert p.returncode == 2, p.stderr


# ---------------------------------------------------------------------------------------------
# Nearly empty specimen


def test_nearly_empty_specimen_is_a_clear_config_error(tmp_path):
    # counts [3, 2, 1]: six disks fill a 6 cm frame only 5.6 mm high, too low for the measurement
    # circle and the 10 mm disks: expected exit 2 naming the key, no traceback.
    p = cli("run", TINY, "-o", str(tmp_path / "e.h5"), "--quiet", "--set=specimen.counts=[3,2,1]")
    no_traceback(p)
    assert p.returncode == 2, p.stderr
    assert "measurement.circle_radius" in p.stderr or "specimen.radii" in p.stderr


# ---------------------------------------------------------------------------------------------
# Engine: heavily overlapping start

R = 0.003


def _overlapping(overlap_limit: float, alpha: float = 0.0) -> Engine:
    # two disks of r = 3 mm whose centres are 1.5 r apart: overlap 0.5 r (50% of the radius)
    p = Particles.from_disks([[0.0, 0.0], [1.5 * R, 0.0]], [R, R], 2700.0)
    return Engine(p, kn_pp=5e7, ks_pp=3e7, mu_pp=0.4, alpha=alpha, dt_factor=0.2, overlap_limit=overlap_limit)


def test_heavy_initial_overlap_stops_with_overlap_error():
    # the scene's limit (25% of the smaller radius) is below the initial 50%: the first step stops with
    # NumericalError OVERLAP, and the message says "excessive overlap" and names the knobs.
    eng = _overlapping(0.25)
    with pytest.raises(NumericalError) as info:
        eng.run(10)
    assert info.value.cause == OVERLAP
    assert "excessive overlap" in str(info.value) and "overlap_limit" in str(info.value)


def test_heavy_initial_overlap_is_pushed_apart_without_blow_up():
    # with the limit raised to 100% of the radius the disks are pushed apart. The spring energy
    # kn d^2 / 2 (d = 0.5 r) becomes kinetic energy: with no damping the leapfrog conserves it to O(dt^2)
    # (stated: within 2%); the disks separate and nothing is non-finite.
    eng = _overlapping(1.0)
    e0 = 0.5 * 5e7 * (0.5 * R) ** 2
    eng.run(2000)
    x = eng.particles.pos
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(eng.particles.vel))
    assert abs(x[1, 0] - x[0, 0]) > 2 * R
    assert eng.kinetic_energy() == pytest.approx(e0, rel=0.02)


def test_heavy_initial_overlap_with_local_damping_separates_slowly():
    # local damping 0.7 removes most of the released energy (the push acts like a half contact), so the
    # disks leave with less energy than the spring held, still finite: a stated bound of 0 < KE < e0.
    eng = _overlapping(1.0, alpha=0.7)
    e0 = 0.5 * 5e7 * (0.5 * R) ** 2
    eng.run(4000)
    assert np.all(np.isfinite(eng.particles.pos))
    ke = eng.kinetic_energy()
    assert 0.0 < ke < e0 and math.isfinite(ke)


# ---------------------------------------------------------------------------------------------
# Inertial number


def test_run_summary_reports_the_inertial_number_and_warns_outside_quasi_static(tmp_path):
    # the paper's rate on the tiny scene: I ~ 5e-5; with the density x 1000 (mass scaling) I grows by
    # sqrt(1000) ~ 32 to ~1.1e-3, above the quasi-static bound 1e-3: a warning that names the knobs
    ok = cli("run", TINY, "-o", str(tmp_path / "qs.h5"), *(f"--set={a}" for a in SHORT))
    assert ok.returncode == 0, ok.stderr
    i_qs = float(re.search(r", I ([0-9.eE+-]+)", ok.stdout + ok.stderr).group(1))
    assert 1e-5 < i_qs < 1e-4
    assert "not quasi-static" not in ok.stdout + ok.stderr
    fast = cli(
        "run",
        TINY,
        "-o",
        str(tmp_path / "fast.h5"),
        "--set=material.density=2.7e6",
        *(f"--set={a}" for a in SHORT),
    )
    no_traceback(fast)
    assert fast.returncode == 0, fast.stderr
    text = fast.stdout + fast.stderr
    assert "not quasi-static" in text and "shear.side_wall_rate" in text and "material.density" in text
