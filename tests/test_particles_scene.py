"""The `particles` scene end to end: config -> run file, on a case with a closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from simshear import config as cfgmod
from simshear.io.hdf5 import read_run
from simshear.runner import run_config


def _collision(tmp_path, zeta: float, walls=()):
    text = {
        "scene": "particles",
        "duration": 0.004,
        "material": {"normal_damping_ratio": zeta, "friction": 0.0},
        "disks": [
            {"position": [0.0, 0.0], "radius": 0.005, "velocity": [0.5, 0.0]},
            {"position": [0.0102, 0.0], "radius": 0.005, "velocity": [-0.5, 0.0]},
        ],
        "walls": list(walls),
        "output": {"interval": 20},
    }
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(text))
    cfg = cfgmod.load(path)
    out = tmp_path / "c.h5"
    run_config(cfg, out, quiet=True)
    return cfg, read_run(out)


def test_two_disk_impact_restitution_from_the_run_file(tmp_path):
    """Linear spring-dashpot: e = exp(-z pi / sqrt(1 - z^2)) = 0.5 at z = 0.2155. At the particles scene's
    default timestep factor (0.2) the leapfrog resolves the contact in ~30 steps; the core's tests show a
    restitution error of 0.34% there, so 0.5% is the bound asked for."""
    zeta = 0.2155
    cfg, run = _collision(tmp_path, zeta)
    assert cfg.numerics.timestep_factor == 0.2
    assert run.status["state"] == "complete"
    last = run.frame(run.n_frames - 1)
    v = last.particles["velocity"][:, 0]
    e = (v.max() - v.min()) / 1.0  # separation speed over approach speed (1 m/s)
    expected = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert e == pytest.approx(expected, rel=5e-3)
    # momentum is conserved to round-off through the collision
    mom = run.series["momentum"]
    assert np.max(np.abs(mom)) < 1e-12


def test_no_walls_and_walls_both_write_frames(tmp_path):
    _, run = _collision(tmp_path, 0.0, walls=[{"start": [-0.02, -0.006], "end": [0.03, -0.006]}])
    assert run.frame(0).walls.shape == (1, 2, 2)
    assert run.series["wall_force"].shape[1:] == (1, 2)


# ---------------------------------------------------------------------------------------------
# resume and SIGTERM, through the run driver


def _pile(tmp_path, n_side: int, duration: float, name: str = "pile", extra: dict | None = None):
    """n_side x n_side disks (1 mm) falling under gravity into a box of three walls."""
    r = 0.001
    disks = [
        {
            "position": [2.2 * r * (i + 0.5), 2.2 * r * (k + 0.5) + 0.002],
            "radius": r,
            "velocity": [0.01 * (k % 3 - 1), 0.0],
        }
        for i in range(n_side)
        for k in range(n_side)
    ]
    w = 2.2 * r * n_side
    text = {
        "scene": "particles",
        "name": name,
        "duration": duration,
        "gravity": [0.0, -9.81],
        "material": {"local_damping": 0.3},
        "disks": disks,
        "walls": [
            {"start": [-0.001, 0.0], "end": [w + 0.001, 0.0]},
            {"start": [0.0, 0.0], "end": [0.0, 0.05]},
            {"start": [w, 0.05], "end": [w, 0.0]},
        ],
        "output": {"interval": 500, **(extra or {})},
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(text))
    return path


def test_resumed_particles_run_equals_the_uninterrupted_one(tmp_path):
    from simshear.driver import Driver
    from simshear.errors import Interrupted
    from simshear.io.hdf5 import read_checkpoint, results_digest
    from simshear.runner import resume
    from simshear.scenes.registry import get

    cfg = cfgmod.load(_pile(tmp_path, 6, 0.01))
    ref = tmp_path / "ref.h5"
    run_config(cfg, ref, quiet=True)
    out = tmp_path / "cut.h5"
    events = []

    def stop_after_some(info):
        events.append(info["step"])
        if len(events) == 7:
            driver.request_stop("test interrupt")  # what the SIGTERM handler does

    scene = get("particles")
    driver = Driver(scene, scene.program(cfg), cfg, out, stop_after_some)
    with pytest.raises(Interrupted):
        driver.run()
    assert read_run(out).status["state"] == "interrupted"
    assert read_checkpoint(out)["engine"] and len(read_run(out).series["step"]) == 7
    summary = resume(out, quiet=True)
    assert summary.steps == read_run(ref).series["step"][-1]
    got, want = results_digest(out), results_digest(ref)
    assert got == want, sorted(k for k in want if got.get(k) != want[k])
    assert read_run(out).status["state"] == "complete"


@pytest.mark.slow
def test_sigterm_interrupts_a_particles_run_resumably(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    import h5py

    from simshear.io.hdf5 import results_digest

    # a flush every 0.5 s of wall time: at 0.05 s the run spent 85% of its time flushing (a flush
    # rebuilds the run file's index, ~0.1 s) and the test took 75 s to 5 min on a loaded machine
    cfg = _pile(tmp_path, 12, 0.3, extra={"checkpoint_interval": 0.5})
    out = tmp_path / "p.h5"
    cmd = [sys.executable, "-m", "simshear", "run", str(cfg), "-o", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:  # wait for a few flushed records
        try:
            with h5py.File(out, "r") as f:
                if "observables/momentum/value" in f and f["observables/momentum/value"].shape[0] > 3:
                    break
        except OSError:
            pass
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    run = read_run(out)
    assert run.status["state"] == "interrupted" and "SIGTERM" in run.status["message"]
    res = subprocess.run(
        [sys.executable, "-m", "simshear", "run", "--resume", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    ref = tmp_path / "ref.h5"
    run_config(cfgmod.load(cfg), ref, quiet=True)
    assert results_digest(out) == results_digest(ref)


def test_the_plan_has_the_engines_stability_limit_with_fixed_disks(tmp_path):
    """The planner's critical timestep is the engine's: fixed disks do not limit it (a small fixed disk
    would otherwise halve the timestep `simshear validate` prints, against the one that runs)."""
    from simshear.plan import plan
    from simshear.scenes.particles import build

    text = {
        "scene": "particles",
        "duration": 1e-3,
        "disks": [
            {"position": [0.0, 0.0], "radius": 0.005},
            {"position": [0.02, 0.0], "radius": 0.001, "fixed": True},
        ],
    }
    path = tmp_path / "f.yaml"
    path.write_text(yaml.safe_dump(text))
    cfg = cfgmod.load(path)
    p = plan(cfg)
    eng = build(cfg)
    assert p.critical_timestep == eng.dt_crit and p.timestep == eng.dt
