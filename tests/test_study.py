"""The accuracy/speed study: knob parsing, knob overrides, outputs, Pareto front, recommendation, and a
small end-to-end study on the tiny scene: its runs a sweep (one file per realisation, named by the
hash of its config, one shared specimen), reused, resumed after a kill, stopped by a signal."""

from __future__ import annotations

import csv
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT, simshear

from simshear import config as cfgmod
from simshear import study
from simshear import sweep as sw
from simshear.errors import ConfigError
from simshear.io.hdf5 import read_run, results_digest
from simshear.scenes.preparation import perturb_velocities

TINY = str(ROOT / "configs/tiny.yaml")
SHORT = ["shear.target_shear_strain=0.01", "output.frame_strains=[0.0]", "output.frame_interval=0.005"]


def names(runs: Path) -> dict[str, Path]:
    """The run files of a study's runs directory by the name of their config (label, label_r<k>)."""
    return {read_run(p).config.name: p for p in runs.glob("*.h5")}


# ---------------------------------------------------------------------------------------------
# Knobs


def test_parse_knob_sorts_and_dedupes():
    assert study.parse_knob("timestep_factor=0.8,0.2,0.4,0.2") == ("timestep_factor", [0.2, 0.4, 0.8])


@pytest.mark.parametrize(
    "text, needle",
    [
        ("timestep=0.1", "unknown knob"),
        ("timestep_factor", "expected NAME=V1,V2"),
        ("timestep_factor=", "no values"),
        ("shear_rate=1,fast", "'fast' is not a number"),
        ("timestep_factor=1.5", "outside the allowed range (0, 1]"),
        ("local_damping=1.0", "outside the allowed range [0, 1)"),
        ("mass_scaling=-1", "outside the allowed range"),
    ],
)
def test_parse_knob_errors_name_the_knob_and_what_is_allowed(text, needle):
    with pytest.raises(ConfigError) as info:
        study.parse_knob(text)
    msg = str(info.value)
    assert needle in msg
    if "unknown" in needle or "expected" in needle:
        for name in study.KNOBS:  # the allowed names are listed
            assert name in msg


def _study_cli(*args: str) -> subprocess.CompletedProcess:
    """`simshear study` in this process (conftest's `simshear`), output captured."""
    return simshear("study", *args)


def test_unknown_knob_exits_2_without_traceback(tmp_path):
    p = _study_cli(TINY, "--knob", "dt=0.1", "-o", str(tmp_path))
    assert p.returncode == 2
    assert "unknown knob" in p.stderr and "timestep_factor" in p.stderr
    assert "Traceback" not in p.stderr


def test_knob_overrides_scale_what_they_say():
    base = cfgmod.load(TINY)
    for knob, v in (("shear_rate", 2.0), ("mass_scaling", 10.0), ("particles", 2.0), ("local_damping", 0.3)):
        cfg = cfgmod.load(TINY, study.knob_overrides(base, {knob: v}))
        if knob == "shear_rate":  # both rates together, so the top wall still follows the side walls
            assert cfg.shear.side_wall_rate == pytest.approx(2 * base.shear.side_wall_rate)
            assert cfg.shear.top_velocity == pytest.approx(2 * base.shear.top_velocity)
        elif knob == "mass_scaling":
            assert cfg.material.density == pytest.approx(10 * base.material.density)
        elif knob == "particles":  # twice the disks, same void ratio: every length x sqrt(2)
            assert cfg.specimen.n_particles == 2 * base.specimen.n_particles
            assert cfg.specimen.void_ratio == base.specimen.void_ratio
            assert cfg.specimen.width == pytest.approx(math.sqrt(2) * base.specimen.width)
            assert cfg.specimen.height == pytest.approx(math.sqrt(2) * base.specimen.height)
            assert cfg.measurement.circle_radius == pytest.approx(
                math.sqrt(2) * base.measurement.circle_radius
            )
        else:
            assert cfg.material.local_damping == 0.3


# ---------------------------------------------------------------------------------------------
# Outputs


def _series(gamma, qp, epsv, a, p=130e3, rate=0.05):
    """A synthetic series: stress with mean p and ratio qp (pure shear component), time from the rate."""
    T = len(gamma)
    s = np.zeros((T, 2, 2))
    s[:, 0, 0] = s[:, 1, 1] = p
    s[:, 0, 1] = s[:, 1, 0] = qp * p
    fab = np.zeros((T, 7))
    fab[:, 0] = a
    return {
        "shear_strain": gamma,
        "time": gamma / rate,
        "stress": s,
        "volumetric_strain": epsv,
        "fabric_circle": fab,
    }


def test_outputs_on_a_synthetic_curve():
    cfg = cfgmod.load(TINY)
    g = np.linspace(0.0, 0.15, 301)
    qp = 0.4 * np.exp(-(((g - 0.09) / 0.04) ** 2))  # peak 0.4 at gamma = 0.09
    ev = -0.1 * g
    a = 0.5 * qp
    o = study.outputs(_series(g, qp, ev, a), cfg)
    # the moving mean over 0.005 of strain lowers a smooth peak by < 1e-3 and does not move it
    assert o.peak_qp == pytest.approx(0.4, abs=1e-3)
    assert o.gamma_peak == pytest.approx(0.09, abs=1e-3)
    assert o.qp_end == pytest.approx(0.4 * math.exp(-1.0), abs=1e-3)  # at gamma = 0.13
    assert o.epsv_end == pytest.approx(-0.013, abs=1e-5)
    assert o.a_peak == pytest.approx(0.2, abs=1e-3)
    # I = gamma_dot d_mean sqrt(rho / p)
    sp = cfg.specimen
    d = 2 * np.average(sp.radii, weights=sp.counts)
    assert o.inertial_number == pytest.approx(0.05 * d * math.sqrt(cfg.material.density / 130e3), rel=1e-9)


def test_l2_distance_is_the_rms_difference():
    g = np.linspace(0, 0.1, 201)
    c1 = study.curves(_series(g, 0.3 + 0 * g, 0 * g, 0 * g))
    c2 = study.curves(_series(g, 0.32 + 0 * g, 0 * g, 0 * g))
    assert study.l2_distance(c1, c1) == 0.0
    assert study.l2_distance(c1, c2) == pytest.approx(0.02, rel=1e-9)


def _row(label, wall, l2, d=0.0, qs=True):
    r = study.Row(knob=label.split("_")[0], value=1.0, label=label, path="", wall_s=wall, steps=1)
    r.errors = {k: d for k in study.THRESHOLDS} | {"l2_qp": l2}
    r.quasi_static = qs
    return r


def test_pareto_front_and_recommendation():
    ref = _row("reference", 100.0, 0.0)
    rows = [
        _row("a_1", 10.0, 0.03),  # fastest, too inaccurate
        _row("b_1", 20.0, 0.01),  # FAST: cheapest under every threshold
        _row("c_1", 30.0, 0.02),  # beaten by b_1 in both
        _row("d_1", 50.0, 0.004, d=1e-4),  # ACCURATE: every error under a quarter of the thresholds
        _row("e_1", 5.0, 0.001, qs=False),  # cheap and close, but not quasi-static: not on the front
    ]
    study.mark_pareto(rows)
    assert [r.label for r in rows if r.pareto] == ["a_1", "b_1", "d_1"]
    rec = study.recommend(rows, ref)
    assert rec["fast"]["label"] == "b_1"
    assert rec["fast"]["speedup_vs_reference"] == pytest.approx(5.0)
    assert rec["accurate"]["label"] == "d_1"
    assert any(line.startswith("FAST: b = 1") for line in study.recommendation_lines(rec))


# ---------------------------------------------------------------------------------------------
# End to end on the tiny scene


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    res = study.run_study(
        TINY,
        ["timestep_factor=0.4,0.8", "shear_rate=1,4", "mass_scaling=1,100"],
        out,
        overrides=SHORT,
        quiet=True,
    )
    return out, res


def test_study_writes_its_files_and_keeps_the_runs(tiny_study):
    out, res = tiny_study
    for name in ("study.csv", "study.md", "study.png"):
        assert (out / name).stat().st_size > 0
    runs = names(out / "runs")
    # one shared base run (factor 0.8 = rate 1 = mass 1), the reference, the floor and the others
    assert sorted(runs) == ["base", "floor", "mass_scaling_100", "reference", "shear_rate_4"]
    for p in runs.values():
        run = read_run(p)
        assert run.status["state"] == "complete"  # readable by `simshear analyze`
        assert p.stem == sw.config_hash(run.config)  # a sweep's run file, named by its config
        assert run.config.study.prepared_with.density == 2700.0  # the base's, mass scaling or not
    # every setting sheared one specimen, made once and kept beside the runs
    assert len(list((out / "runs" / "specimens").glob("*.npz"))) == 1
    with (out / "study.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r["knob"] for r in rows} == {
        "reference",
        "floor",
        "timestep_factor",
        "shear_rate",
        "mass_scaling",
    }


def test_study_reference_and_rows(tiny_study):
    _, res = tiny_study
    # reference: factor 0.4 (smallest), rate x1 and mass x1 (smallest): it is the factor-0.4 ladder point
    by = {(r.knob, r.value): r for r in res.rows}
    assert by[("timestep_factor", 0.4)].label == "reference"
    assert by[("timestep_factor", 0.4)].errors["l2_qp"] == 0.0
    for r in res.rows:
        assert r.status == "ok"
        assert r.wall_s > 0 and r.steps > 0
        assert all(math.isfinite(v) for v in r.errors.values())
    # a faster shear takes fewer steps; mass x 100 makes the critical timestep 10x longer
    assert by[("shear_rate", 4.0)].steps < by[("shear_rate", 1.0)].steps / 3
    assert by[("mass_scaling", 100.0)].timestep == pytest.approx(
        10 * by[("mass_scaling", 1.0)].timestep, rel=1e-6
    )
    # I grows with sqrt(mass): x 10 for mass x 100
    i1 = by[("mass_scaling", 1.0)].outputs.inertial_number
    assert by[("mass_scaling", 100.0)].outputs.inertial_number == pytest.approx(10 * i1, rel=0.1)
    lines = res.lines()
    assert lines[0].startswith("| knob |")
    assert any(line.startswith("FAST:") for line in lines) and any(
        line.startswith("ACCURATE:") for line in lines
    )


def test_study_reuses_complete_runs(tiny_study):
    out, res = tiny_study
    again = study.run_study(
        TINY,
        ["timestep_factor=0.4,0.8", "shear_rate=1,4", "mass_scaling=1,100"],
        out,
        overrides=SHORT,
        quiet=True,
    )
    # the same runs with the same recorded timings: nothing was run again
    assert [r.wall_s for r in again.rows] == [r.wall_s for r in res.rows]


# ---------------------------------------------------------------------------------------------
# Realisations (--replicas)


def test_recommendation_falls_back_to_errors_within_the_noise():
    # no row is under the thresholds, but b_1's errors are within 2 standard errors of the scatter:
    # it is the cheapest setting that cannot be told from the reference; a_1's l2 error is resolved
    ref = _row("reference", 100.0, 0.0)
    a = _row("a_1", 10.0, 0.05, d=0.03)
    a.se = {k: 0.02 for k in study.THRESHOLDS} | {"l2_qp": 0.01}
    b = _row("b_1", 20.0, 0.03, d=0.03)
    b.se = {k: 0.02 for k in study.THRESHOLDS}
    ref.se, ref.replicas = {k: 0.02 for k in study.THRESHOLDS}, 4
    rec = study.recommend([a, b], ref)
    assert rec["fast"]["label"] == "b_1" and "within 2 standard errors" in rec["fast"]["why"]
    assert rec["accurate"]["label"] == "reference"
    assert rec["noise_floor"]["d_peak_qp"] == pytest.approx(0.04)
    assert any("ensembles of 4 realisations" in line for line in study.recommendation_lines(rec))


def test_perturbed_realisation_moves_free_particles_only():
    from simshear.engine import Engine
    from simshear.state import Particles

    pos = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.3, 0.0]] * 50) + np.arange(200)[:, None] * [0, 0.1]
    p = Particles.from_disks(pos, np.full(200, 0.004), 2700.0, fixed=np.arange(200) < 20)
    e = Engine(p, kn_pp=1e8, ks_pp=6e7, mu_pp=0.4)
    v0 = e.particles.vel.copy()
    assert np.array_equal(perturb_velocities(e, 0, study.PERTURB_VELOCITY).particles.vel, v0)
    dv = perturb_velocities(e, 3, study.PERTURB_VELOCITY).particles.vel - v0
    fixed = e.particles.fixed
    assert np.all(dv[fixed] == 0.0)
    # RMS of 360 normal draws: within 4 standard errors (1/sqrt(2 x 360) relative) of PERTURB_VELOCITY
    rms = float(np.sqrt(np.mean(dv[~fixed] ** 2)))
    assert rms == pytest.approx(study.PERTURB_VELOCITY, rel=4 / math.sqrt(720))


def test_study_with_replicas(tmp_path):
    res = study.run_study(
        TINY, ["timestep_factor=0.4,0.8"], tmp_path, overrides=SHORT, quiet=True, replicas=2
    )
    runs = names(tmp_path / "runs")
    # two realisations of each setting and no separate noise-floor run
    assert sorted(runs) == ["base", "base_r1", "reference", "reference_r1"]
    # the perturbation gives another realisation: the series differ
    s0, s1 = (read_run(runs[n]).series for n in ("base", "base_r1"))
    assert not np.array_equal(s0["stress"], s1["stress"])
    base = next(r for r in res.rows if r.label == "base")
    assert base.replicas == 2 and res.floor is None
    assert set(base.se) == set(study.THRESHOLDS)
    assert all(math.isfinite(v) and v >= 0 for v in base.se.values())
    assert res.reference.errors["d_peak_qp"] == 0.0 and res.reference.errors["l2_qp"] == 0.0
    md = (tmp_path / "study.md").read_text()
    assert "±" in md and "run 2 times" in md
    with (tmp_path / "study.csv").open() as fh:
        row = next(r for r in csv.DictReader(fh) if r["label"] == "base")
    assert float(row["se_l2_qp"]) >= 0 and row["replicas"] == "2"


def test_a_specimen_that_cannot_be_made_fails_its_rows_only(tmp_path):
    # half the tiny mix cannot reach its void ratio: that specimen's runs are not started, its row says
    # why, and the other settings run (the sweep of the study runs what can be run)
    res = study.run_study(TINY, ["particles=0.5,1"], tmp_path, overrides=SHORT, quiet=True)
    by = {r.value: r for r in res.rows}
    assert by[0.5].status == "failed" and by[0.5].message.startswith("preparation:")
    assert by[1.0].status == "ok" and res.reference.status == "ok"
    assert sorted(names(tmp_path / "runs")) == ["floor", "reference"]  # particles=1 is the reference


def test_replicas_below_one_exit_2(tmp_path):
    p = _study_cli(TINY, "--replicas", "0", "-o", str(tmp_path))
    assert p.returncode == 2 and "--replicas" in p.stderr and "Traceback" not in p.stderr


# ---------------------------------------------------------------------------------------------
# Executors, interruption and bounds (issue 12; issue 10 case 10)


@pytest.mark.slow
def test_study_with_two_workers_gives_the_same_runs(tiny_study, tmp_path):
    from simshear.executors import Local

    out, res = tiny_study
    knobs = ["timestep_factor=0.4,0.8", "shear_rate=1,4", "mass_scaling=1,100"]
    par = study.run_study(TINY, knobs, tmp_path, overrides=SHORT, quiet=True, executor=Local(2))
    names = sorted(p.name for p in (out / "runs").glob("*.h5"))
    assert sorted(p.name for p in (tmp_path / "runs").glob("*.h5")) == names
    for n in names:  # the same specimen sheared the same way, wherever it ran
        a, b = read_run(out / "runs" / n).series, read_run(tmp_path / "runs" / n).series
        assert a.keys() == b.keys()
        assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a), n
    assert [r.errors for r in par.rows] == [r.errors for r in res.rows]
    assert [r.outputs for r in par.rows] == [r.outputs for r in res.rows]


def _study_process(tmp_path: Path) -> list[str]:
    args = [TINY, "-k", "timestep_factor=0.4,0.8", "-k", "shear_rate=1,4", "-o", str(tmp_path), "-j", "1"]
    args += [x for s in SHORT for x in ("--set", s)]
    return [sys.executable, "-m", "simshear", "study", *args]


def _states(runs: Path) -> dict[str, sw.RunState]:
    return {p.stem: sw.run_state(p) for p in runs.glob("*.h5")} if runs.exists() else {}


def _wait(p: subprocess.Popen, ready, timeout: float = 120.0) -> None:
    t_end = time.monotonic() + timeout
    while not ready():
        assert p.poll() is None and time.monotonic() < t_end, p.stderr.read() if p.poll() is not None else ""
        time.sleep(0.02)


@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)])
def test_study_stops_on_a_signal_with_130_and_a_rerun_reuses_the_finished_runs(tmp_path, sig):
    cmd = _study_process(tmp_path)
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = tmp_path / "runs"

    def one_done_one_going() -> bool:  # a run has finished and another is under way: work is left
        states = [s.status for s in _states(runs).values()]
        return "complete" in states and "running" in states

    _wait(p, one_done_one_going)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert not (tmp_path / "study.csv").exists()  # it stopped: no study table from a partial ladder
    finished = {
        h: (runs / f"{h}.h5").stat().st_mtime_ns for h, s in _states(runs).items() if s.status == "complete"
    }
    assert finished
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "study.csv").exists()
    # the runs finished before the signal were reused, not run again
    assert {h: (runs / f"{h}.h5").stat().st_mtime_ns for h in finished} == finished


@pytest.mark.slow
def test_a_killed_study_resumes_its_interrupted_run(tmp_path):
    """Issue 20: the study deleted an interrupted run and started it again; as a sweep it resumes it
    from its checkpoint, bit for bit the run it would have been."""
    cmd = _study_process(tmp_path)
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = tmp_path / "runs"
    # a run inside its shear: marked running, with the checkpoint of the shear's start
    _wait(p, lambda: any(s.status == "running" and s.resumable for s in _states(runs).values()))
    os.kill(p.pid, signal.SIGKILL)  # no handler, no mark: the file stays "running"
    p.communicate(timeout=60)
    killed = [h for h, s in _states(runs).items() if s.status == "running" and s.resumable]
    assert len(killed) == 1
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"study: {killed[0]}: complete (resumed from its checkpoint)" in r.stderr
    assert sw.run_state(runs / f"{killed[0]}.h5").status == "complete"
    # the resumed run is the one an uninterrupted study makes (same config, same file name)
    again = tmp_path / "again"
    r = subprocess.run(_study_process(again), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert results_digest(runs / f"{killed[0]}.h5") == results_digest(again / "runs" / f"{killed[0]}.h5")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--replicas", "1000000000"], "--replicas 1000000000: must be an integer from 1 to 100"),
        (["-k", "timestep_factor=" + ",".join(f"{0.04 * k:.2f}" for k in range(1, 23))], "at most 20"),
        (["-j", "0"], "-j 0"),
    ],
)
def test_study_sizes_are_bounded(tmp_path, args, needle):
    p = _study_cli(TINY, *args, "-o", str(tmp_path / "s"))
    assert p.returncode == 2, p.stderr
    assert needle in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "s").exists()


def test_a_study_refuses_what_run_would_refuse_before_running_anything(tmp_path):
    """Issue 24 case 7: `-k particles=1e9` passed validation and ran into a MemoryError traceback while
    placing 6e10 disks; the study checks every ladder config as `simshear run` does (memory, budgets)."""
    r = _study_cli(TINY, "-k", "particles=1e9", "-o", str(tmp_path / "st"))
    assert r.returncode == 2, r.stderr
    assert "--knob particles=1e+09" in r.stderr and "specimen.counts" in r.stderr and "GiB" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "st").exists()
