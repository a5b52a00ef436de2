"""The simple-shear scene on the tiny config: servo, void ratio, frames, resume, crash safety."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest
from conftest import ROOT

from simshear import config as cfgmod
from simshear.errors import ConfigError, Interrupted
from simshear.io.hdf5 import read_checkpoint, read_run
from simshear.scenes.simple_shear import SimpleShear

TINY = str(ROOT / "configs/tiny.yaml")
SHORT = [
    "shear.target_shear_strain=0.02",
    "output.frame_strains=[0.0, 0.01, 0.015]",
    "output.frame_interval=0.005",
]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A shortened tiny run through the library (not the session's `short_run` of the command line)."""
    out = tmp_path_factory.mktemp("tiny") / "tiny.h5"
    cfg = cfgmod.load(TINY, SHORT)
    sim = SimpleShear(cfg, out)
    sim.run()
    return cfg, sim, read_run(out)


def test_run_completes_with_the_series(short_run):
    cfg, sim, run = short_run
    assert run.status["state"] == "complete"
    gamma = run.series["shear_strain"]
    assert gamma[0] == pytest.approx(0.0, abs=1e-12)
    assert gamma[-1] == pytest.approx(cfg.shear.target_shear_strain, abs=1e-5)
    # one record per series_interval of strain, each within one step's strain increment of its target
    targets = np.arange(len(gamma)) * cfg.output.series_interval
    step_increment = cfg.shear.side_wall_rate * sim.eng.dt
    assert np.max(np.abs(gamma - targets)) < 2 * step_increment
    for name in ("stress", "strain_rate", "fabric_circle", "energy_error", "void_ratio"):
        assert np.all(np.isfinite(run.series[name])), name


def test_servo_holds_the_normal_stress_within_one_percent(short_run):
    cfg, _, run = short_run
    sigma = run.series["top_normal_stress"]
    assert np.max(np.abs(sigma / cfg.shear.normal_stress - 1.0)) < 0.01


def test_void_ratio_target_is_met(short_run):
    cfg, sim, run = short_run
    e = run.status["consolidation_void_ratio"]
    assert abs(e - cfg.specimen.void_ratio) <= cfg.specimen.void_ratio_tolerance
    assert run.series["void_ratio"][0] == pytest.approx(e, abs=1e-3)  # the shear starts from it


def test_frames_are_at_the_requested_strains(short_run):
    cfg, sim, run = short_run
    strains = run.frame_strains()
    step_increment = cfg.shear.side_wall_rate * sim.eng.dt
    for s in cfg.output.frame_strains:
        k = int(np.argmin(np.abs(strains - s)))
        assert abs(strains[k] - s) <= 2 * step_increment, (s, strains)
        assert f"gamma={s:g}" in run.frame(k).label
    frame = run.frame(len(strains) - 1)
    assert frame.particles["position"].shape == (60, 2)
    assert len(frame.contacts["i"]) > 30 and np.all(frame.contacts["fn"] >= 0)


def test_energy_budget_balances(short_run):
    _, _, run = short_run
    err = abs(run.series["energy_error"][-1])
    work = run.series["energy_boundary_work"][-1]
    # The leapfrog budget is exact up to the O(dt^2) mismatch of half-step kinetic energies and the
    # wall-rotation terms; 1% of the boundary work bounds both here (measured: ~1e-4).
    assert work > 0 and err < 0.01 * work


def test_interrupted_and_resumed_equals_uninterrupted(short_run, tmp_path):
    cfg, _, ref = short_run
    out = tmp_path / "stopped.h5"
    records = []

    def stop_after_some(info):
        if info.get("stage") == "shear":
            records.append(info["gamma"])
            if len(records) == 7:
                sim.request_stop("test interrupt")  # what the SIGINT handler does

    sim = SimpleShear(cfg, out, progress=stop_after_some)
    with pytest.raises(Interrupted):
        sim.run()
    assert read_run(out).status["state"] == "interrupted"
    assert "engine" in read_checkpoint(out)
    again = SimpleShear.resume(out)
    again.continue_run()
    got = read_run(out)
    assert got.status["state"] == "complete"
    for name in ("step", "time", "shear_strain", "stress", "top_normal_stress", "fabric_all", "energy_error"):
        assert np.array_equal(got.series[name], ref.series[name]), name
    assert np.array_equal(got.frame_strains(), ref.frame_strains())


def _cli(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "simshear", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _wait_for_shear(path, proc, timeout=120.0):
    """Wait until the run file has at least one flushed shear record."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            raise AssertionError(f"run ended early: {proc.communicate()}")
        try:
            with h5py.File(path, "r") as f:
                if "observables/shear_strain/value" in f and f["observables/shear_strain/value"].shape[0] > 2:
                    return
        except OSError:
            pass
        time.sleep(0.1)
    raise AssertionError("no shear record appeared")


SLOW_FLUSH = [
    *SHORT,
    "output.checkpoint_interval=0.05",
    "shear.target_shear_strain=0.05",
    "output.frame_strains=[0.0]",
]


def _set_args():
    return [x for s in SLOW_FLUSH for x in ("--set", s)]


def test_sigterm_checkpoints_exits_130_and_resumes(tmp_path):
    out = tmp_path / "run.h5"
    proc = _cli("run", TINY, "-o", str(out), "--quiet", *_set_args())
    _wait_for_shear(out, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert read_run(out).status["state"] == "interrupted"
    res = subprocess.run(
        [sys.executable, "-m", "simshear", "run", "--resume", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0, res.stderr
    run = read_run(out)
    assert run.status["state"] == "complete" and run.series["shear_strain"][-1] == pytest.approx(
        0.05, abs=1e-5
    )


def test_sigkill_leaves_a_readable_file(tmp_path):
    out = tmp_path / "run.h5"
    proc = _cli("run", TINY, "-o", str(out), "--quiet", *_set_args())
    _wait_for_shear(out, proc)
    time.sleep(0.3)
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    run = read_run(out)
    assert run.status["state"] == "running"
    n = len(run.series["shear_strain"])
    assert n > 2 and all(len(v) == n for v in run.series.values())
    assert run.n_frames >= 1 and run.frame(run.n_frames - 1).particles["position"].shape == (60, 2)


def test_numerical_failure_exits_3_and_marks_the_file(tmp_path):
    out = tmp_path / "run.h5"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "simshear",
            "run",
            TINY,
            "-o",
            str(out),
            "--quiet",
            "--set",
            "numerics.max_overlap_ratio=0.005",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 3, res.stderr
    assert "excessive overlap" in res.stderr and "Traceback" not in res.stderr
    run = read_run(out)
    assert run.status["state"] == "failed" and "overlap" in run.status["message"]


def test_resume_may_change_numerics_only(tmp_path, short_run):
    cfg, _, _ = short_run
    out = tmp_path / "stopped.h5"
    calls = []

    def stop(info):
        calls.append(info)
        if info.get("stage") == "shear" and len(calls) > 3:
            sim.request_stop("test interrupt")

    sim = SimpleShear(cfg, out, progress=stop)
    with pytest.raises(Interrupted):
        sim.run()
    with pytest.raises(ConfigError, match="only numerics"):
        SimpleShear.resume(out, overrides=["shear.friction=0.3"])
    again = SimpleShear.resume(out, overrides=["numerics.timestep_factor=0.5"])
    assert again.eng.dt == pytest.approx(0.5 * again.eng.dt_crit)
    again.continue_run()
    run = read_run(out)
    assert run.status["state"] == "complete"
    assert run.series["shear_strain"][-1] == pytest.approx(cfg.shear.target_shear_strain, abs=1e-5)
    with pytest.raises(ConfigError, match="complete"):
        SimpleShear.resume(out)


def test_a_checkpoint_of_the_earlier_layout_resumes(short_run, tmp_path):
    """Checkpoints written before the run driver kept the event schedule in the scene's state
    (next_record, next_frame, frames_done) rather than with the triggers: they resume alike."""
    cfg, _, ref = short_run
    out = tmp_path / "old.h5"
    calls = []

    def stop(info):
        calls.append(info)
        if info.get("stage") == "shear" and len(calls) == 9:
            sim.request_stop("test interrupt")

    sim = SimpleShear(cfg, out, progress=stop)
    with pytest.raises(Interrupted):
        sim.run()
    with h5py.File(out, "r+") as f:
        cp = f["simshear/checkpoint"]
        trig = cp["triggers"]
        cp["scene"].attrs["next_record"] = trig["record"].attrs["next"]
        cp["scene"].attrs["next_frame"] = trig["frame/1"].attrs["next"]
        cp["scene"].create_dataset("frames_done", data=trig["frame/0/done"][()])
        del cp["triggers"]
    again = SimpleShear.resume(out)
    again.continue_run()
    got = read_run(out)
    for name in ("step", "shear_strain", "stress", "fabric_all"):
        assert np.array_equal(got.series[name], ref.series[name]), name
    assert np.array_equal(got.frame_strains(), ref.frame_strains())
