"""Issue 10, "nothing lost, nothing corrupted, no traceback": the run file and the command line under
abuse. One test (or a few) per numbered case of the issue (case 10, `simshear study`, is in
test_study.py; case 18, the parallel step, in test_core_kernel.py). Each asserts the exit code, a
clear message naming the key or the file, and no traceback."""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import ROOT, simshear

from simshear import config as cfgmod
from simshear.cli import main
from simshear.errors import ConfigError, RunFileError
from simshear.io.hdf5 import RunWriter, read_run, run_lock

TINY = str(ROOT / "configs/tiny.yaml")
DENSE = str(ROOT / "configs/oda_dense.yaml")
# the tiny test sheared to 0.02 only: about 5 s of preparation and 1 s of shear
SHORT = ["--set", "shear.target_shear_strain=0.02", "--set", "output.frame_strains=[0.0, 0.01]"]


def cli(*args, cwd=None, timeout=180, process=False) -> subprocess.CompletedProcess:
    """`simshear ARGS` in this process (conftest's `simshear`: the same exit codes and messages), or in
    a subprocess of its own (`process=True`) where the test is about another process: a lock held by
    this one, signals."""
    if not process:
        return simshear(*args, cwd=cwd)
    return subprocess.run(
        [sys.executable, "-m", "simshear", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or ROOT,
        check=False,
    )


def refused(res: subprocess.CompletedProcess, code: int, *fragments: str, max_lines: int = 6) -> None:
    """Exit `code`, every fragment in stderr, a few plain lines, no traceback."""
    assert res.returncode == code, (res.returncode, res.stderr)
    for f in fragments:
        assert f in res.stderr, (f, res.stderr)
    assert "Traceback" not in res.stderr + res.stdout, res.stderr
    assert 0 < len(res.stderr.strip().splitlines()) <= max_lines, res.stderr


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def done_run(tmp_path_factory) -> Path:
    """A complete tiny run (gamma 0.02), to copy and damage."""
    out = tmp_path_factory.mktemp("done") / "done.h5"
    res = cli("run", TINY, "-o", out, "--quiet", *SHORT)
    assert res.returncode == 0, res.stderr
    return out


@pytest.fixture
def copy_of(done_run, tmp_path):
    def make(name="x.h5") -> Path:
        dst = tmp_path / name
        shutil.copyfile(done_run, dst)
        return dst

    return make


# ---------------------------------------------------------------------------------------------
# 1, 20: names are plain file-name text, validated before the file system is touched


@pytest.mark.parametrize(
    "name", ['"victim.txt\\0"', '"a\\0b"', "../x", "/tmp/abs", "sub/dir", ".hidden", '""']
)
def test_names_that_are_not_plain_file_names_are_refused(tmp_path, name):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious")
    res = cli("run", TINY, "--set", f"name={name}", "--quiet", cwd=tmp_path)
    refused(res, 2, "name", "no path")
    assert victim.read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["victim.txt"]  # no stray file 'a', no .h5
    assert not (tmp_path.parent / "x.h5").exists()


def test_out_with_control_characters_is_refused(tmp_path):
    # argv cannot carry a NUL byte; the library entry point is guarded the same way
    assert main(["run", TINY, "-o", str(tmp_path / "a\x01b.h5"), "--quiet"]) == 2
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args",
    [
        ["render", "{run}", "-o", "{bad}.png"],
        ["render", "{run}", "--movie", "{bad}.gif"],
        ["export", "{run}", "--to", "gsd", "-o", "{bad}"],
        ["analyze", "{run}", "-o", "{bad}"],
        ["sweep", TINY, "-g", "shear.friction=0.3", "-o", "{bad}"],
        ["study", TINY, "-k", "timestep_factor=0.5", "-o", "{bad}"],
    ],
    ids=["render", "movie", "export", "analyze", "sweep", "study"],
)
def test_every_output_path_with_control_characters_is_refused(copy_of, tmp_path, capsys, args):
    """Issue 24, doubtful list: run refused them, the other commands created such files."""
    run = copy_of()
    bad = str(tmp_path / "a\x1bb")
    assert main([a.format(run=run, bad=bad) for a in args]) == 2
    err = capsys.readouterr().err
    assert "control characters" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.h5"]


# ---------------------------------------------------------------------------------------------
# 2: an existing run is replaced only with --overwrite, and then only once the new run has data


def test_existing_run_is_kept_without_overwrite(copy_of):
    out = copy_of()
    before = digest(out)
    res = cli("run", TINY, "-o", out, "--quiet", *SHORT)
    refused(res, 2, str(out), "--overwrite")
    assert digest(out) == before


def test_overwrite_keeps_the_old_run_when_the_new_one_fails_before_its_first_flush(copy_of):
    out = copy_of()
    before = digest(out)
    # 0.5% of a radius is exceeded by the first growth step of the preparation: exit 3 at once
    res = cli("run", TINY, "-o", out, "--quiet", "--overwrite", "--set", "numerics.max_overlap_ratio=0.005")
    refused(res, 3, "excessive overlap", "kept as it was")
    assert digest(out) == before and read_run(out).status["state"] == "complete"
    assert sorted(p.name for p in out.parent.iterdir()) == ["x.h5"]  # no .new, .tmp or .lock left


def test_overwrite_replaces_the_old_run(copy_of):
    out = copy_of()
    res = cli("run", TINY, "-o", out, "--quiet", "--overwrite", "--set", "name=again", *SHORT)
    assert res.returncode == 0, res.stderr
    run = read_run(out)
    assert run.status["state"] == "complete" and run.config.name == "again"


# ---------------------------------------------------------------------------------------------
# 3: one writer at a time; analyze refuses interleaved records


def test_a_second_writer_is_refused_while_the_file_is_locked(tmp_path):
    out = tmp_path / "busy.h5"
    with run_lock(out):
        res = cli("run", TINY, "-o", out, "--quiet", process=True)
        refused(res, 4, str(out), "another simshear process", str(os.getpid()))
        res = cli("run", "--resume", out, "--quiet", process=True)
        refused(res, 4, "another simshear process")
    assert not out.exists() and not (tmp_path / "busy.h5.lock").exists()
    with run_lock(out):  # released and removed: it can be taken again
        pass


@pytest.mark.slow
def test_a_removed_lock_never_lets_two_runs_interleave(tmp_path):
    """Issue 24 case 6: while run A writes x.h5, its lock file is removed (just after one of A's
    flushes) and run B replaces x.h5 (--overwrite, another seed). Whoever locks first writes: B takes a
    new lock and A's next flush finds that the lock of x.h5 is no longer its own and stops (exit 4)
    without writing, x.h5 is B's run alone; or A's flush took its lock again first, and B is refused
    (exit 4). Never both in one file (was: both exit 0, x.h5 'complete' with A's rows inside)."""
    out = tmp_path / "x.h5"
    slow = ["--set", "material.rolling.friction=0.1", "--set", "material.rolling.stiffness_factor=1e12"]
    a = subprocess.Popen(
        [sys.executable, "-m", "simshear", "run", TINY, "-o", str(out), "--quiet", *slow]
        + ["--set", "output.checkpoint_interval=6"],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.time() + 120
        while time.time() < deadline and "engine" not in _checkpoint_keys(out):
            time.sleep(0.05)
        first = out.stat().st_ino
        while time.time() < deadline and out.stat().st_ino == first:  # the next flush: 6 s to the one after
            time.sleep(0.02)
        (tmp_path / "x.h5.lock").unlink()
        b = cli(
            "run",
            TINY,
            "-o",
            out,
            "--quiet",
            "--overwrite",
            "--set",
            "seed=2",
            *SHORT,
            timeout=300,
            process=True,
        )
        if b.returncode == 0:  # B locked first: A stops at its next flush, without writing
            _, err_a = a.communicate(timeout=60)
            # A's flush finds its lock gone, or (when B's run ended first and its lock went with it) the
            # file written by another writer: either check stops A without writing
            assert a.returncode == 4, err_a
            assert (
                "x.h5.lock of this run was removed or replaced" in err_a
                or "was written by another process since this run's last flush" in err_a
            ), err_a
            run = read_run(out)
            assert run.status["state"] == "complete" and run.config.seed == 2
        else:  # A's flush took its lock again first: B is refused, A goes on alone
            refused(b, 4, "another simshear process")
            a.send_signal(signal.SIGINT)
            _, err_a = a.communicate(timeout=60)
            assert a.returncode == 130, err_a
            run = read_run(out)
            assert run.status["state"] == "interrupted" and run.config.seed == 3
    finally:
        a.kill()
    from simshear.io.hdf5 import check_series

    check_series(run)  # steps increasing, strains not decreasing: the rows of one run


def _checkpoint_keys(path: Path) -> list[str]:
    try:
        with h5py.File(path, "r") as f:
            return list(f["simshear/checkpoint"])
    except (OSError, KeyError):
        return []


def test_run_lock_refuses_another_thread_and_is_reentrant_in_its_own():
    """Another thread of the same process is refused (a dask worker running tasks in threads); the
    thread that holds the lock may take it again (a sweep's task holds it around the run, issue 24
    case 5), and the lock is released only by the outer block."""
    import tempfile
    import threading

    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "r.h5"
        seen = []

        def other():
            try:
                with run_lock(out):
                    seen.append("taken")
            except RunFileError as exc:
                seen.append(str(exc))

        with run_lock(out):
            t = threading.Thread(target=other)
            t.start()
            t.join()
            with run_lock(out):
                pass
            assert (Path(d) / "r.h5.lock").exists()  # still held after the inner block
        assert len(seen) == 1 and "another simshear process" in seen[0]
        assert not (Path(d) / "r.h5.lock").exists()


def test_analyze_refuses_steps_out_of_order(copy_of):
    out = copy_of()
    with h5py.File(out, "r+") as f:
        for g in f["observables"].values():
            g["step"][...] = g["step"][()][::-1]  # what two interleaved writers produce
    res = cli("analyze", out, "-o", out.parent / "a")
    refused(res, 4, str(out), "steps are not increasing", "interleaved")


def test_analyze_refuses_strains_out_of_order(copy_of):
    out = copy_of()
    with h5py.File(out, "r+") as f:
        v = f["observables/shear_strain/value"]
        v[...] = v[()][::-1]
    res = cli("analyze", out, "-o", out.parent / "a")
    refused(res, 4, "shear_strain decreases")


# ---------------------------------------------------------------------------------------------
# 4: the checkpoint carries a digest of the config it was made with


@pytest.mark.parametrize("change", ["oda_dense", "seed", "friction"])
def test_resume_refuses_a_replaced_config(copy_of, change):
    out = copy_of()
    with h5py.File(out, "r+") as f:
        f["simshear/status"].attrs["state"] = "interrupted"
        text = f["parameters/config_yaml"][()].decode()
        if change == "oda_dense":
            text = cfgmod.dump(cfgmod.load(DENSE))
        elif change == "seed":
            text = text.replace("seed: 3", "seed: 4")
        else:
            text = text.replace("friction: 0.4", "friction: 0.3")
        del f["parameters/config_yaml"]
        f["parameters"].create_dataset("config_yaml", data=text)
    res = cli("run", "--resume", out, "--quiet")
    refused(res, 4, str(out), "config_yaml", "SHA-256")


# ---------------------------------------------------------------------------------------------
# 5: a full disk mid-run, and copies left by a kill during a flush

PARTICLES = """\
scene: particles
disks:
  - {position: [0.0, 0.0], radius: 0.001, velocity: [0.1, 0.0]}
  - {position: [0.003, 0.0], radius: 0.001}
duration: 2.0e-4
"""


def test_full_disk_exits_4_and_keeps_the_last_flush(tmp_path, monkeypatch, capsys):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(PARTICLES)
    out = tmp_path / "p.h5"

    def full(self, f):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(RunWriter, "_write_series", full)
    assert main(["run", str(cfg), "-o", str(out), "--quiet"]) == 4
    err = capsys.readouterr().err
    assert str(out) in err and "no space left on device" in err and "last flush is kept" in err
    assert "Traceback" not in err
    assert read_run(out).status["state"] == "running"  # the file of the last good flush (its creation)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.h5", "p.yaml"]  # no .tmp, no .lock


def test_leftover_copies_are_removed(tmp_path):
    cfg = tmp_path / "p.yaml"
    cfg.write_text(PARTICLES)
    out = tmp_path / "p.h5"
    (tmp_path / "p.h5.tmp").write_bytes(b"half a flush")
    (tmp_path / "p.h5.new").write_bytes(b"half a replacement")
    res = cli("run", cfg, "-o", out, "--quiet")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.h5", "p.yaml"]


# ---------------------------------------------------------------------------------------------
# 6: every exit marks the file failed with the message


def test_consolidation_that_does_not_settle_marks_the_file_failed(tmp_path):
    out = tmp_path / "c.h5"
    res = cli("run", TINY, "-o", out, "--quiet", "--set", "consolidation.max_time=0.002")
    refused(res, 2, "consolidation.max_time")
    st = read_run(out).status
    assert st["state"] == "failed" and "did not settle" in st["message"]


def test_a_refused_void_ratio_in_the_preparation_marks_the_file_failed(tmp_path, monkeypatch):
    """Case 15 as well: an excessive overlap in the densest (frictionless) preparation trial is the
    refusal of the target (exit 2), not a numerical failure; the file says so."""
    from simshear.core import OVERLAP, NumericalError
    from simshear.scenes import simple_shear

    def overlap(self, mu):
        raise NumericalError(OVERLAP, 123)

    monkeypatch.setattr(simple_shear.ShearTest, "consolidate_once", overlap)
    out = tmp_path / "v.h5"
    cfg = cfgmod.load(TINY, ["specimen.void_ratio=0.12"])
    sim = simple_shear.SimpleShear(cfg, out)
    with pytest.raises(ConfigError, match=r"specimen.void_ratio=0.12: the disks overlap") as exc:
        sim.run()
    assert "0.0967" in str(exc.value)  # names the geometric bound of this mix
    st = read_run(out).status
    assert st["state"] == "failed" and "specimen.void_ratio=0.12" in st["message"]


def test_a_failing_particles_run_marks_the_file_failed(tmp_path):
    cfg = tmp_path / "p.yaml"
    # apart at the start (overlapping disks are refused at validation, exit 2), then an impact at 1 km/s:
    # the overlap passes the limit within a step
    cfg.write_text(PARTICLES.replace("velocity: [0.1, 0.0]", "velocity: [1000.0, 0.0]"))
    out = tmp_path / "p.h5"
    res = cli("run", cfg, "-o", out, "--quiet")
    refused(res, 3, "excessive overlap")
    st = read_run(out).status
    assert st["state"] == "failed" and "excessive overlap" in st["message"]


# ---------------------------------------------------------------------------------------------
# 7: damaged and partial run files


def _drop(path: str):
    def damage(out: Path) -> None:
        with h5py.File(out, "r+") as f:
            del f[path]

    return damage


def _schema_text(out: Path) -> None:
    with h5py.File(out, "r+") as f:
        f["parameters"].attrs["schema_version"] = "one"


def _noise(out: Path) -> None:
    size = out.stat().st_size
    with open(out, "r+b") as fh:
        fh.seek(size // 2)
        fh.write(np.random.default_rng(0).bytes(65536))


def _nan_strain(out: Path) -> None:
    with h5py.File(out, "r+") as f:
        v = f["observables/shear_strain/value"]
        a = v[()]
        a[3] = np.nan
        v[...] = a


DAMAGE = [
    ("no status", _drop("simshear/status"), "/simshear/status"),
    ("no observables", _drop("observables"), "/observables"),
    ("no config", _drop("parameters/config_yaml"), "/parameters/config_yaml"),
    ("schema_version text", _schema_text, "schema_version"),
    ("64 KiB of noise", _noise, "damaged"),
    ("NaN strain", _nan_strain, "shear_strain"),
]


@pytest.mark.parametrize(("case", "damage", "fragment"), DAMAGE, ids=[d[0] for d in DAMAGE])
def test_analyze_damaged_files_exits_4(copy_of, case, damage, fragment):
    out = copy_of()
    damage(out)
    res = cli("analyze", out, "-o", out.parent / "a")
    refused(res, 4, str(out), fragment)


# ---------------------------------------------------------------------------------------------
# 8, 11: pathological YAML is refused fast


def test_deep_nesting_is_refused(tmp_path):
    p = tmp_path / "deep.yaml"
    p.write_text("scene: simple_shear\nname: " + "[" * 600 + "]" * 600 + "\n")
    refused(cli("validate", p), 2, str(p), "nested")
    refused(cli("validate", TINY, "--set", "name=" + "[" * 600 + "]" * 600), 2, "--set name", "nested")


def test_huge_integers_are_refused(tmp_path):
    big = "1" * 5000
    p = tmp_path / "big.yaml"
    p.write_text(f"scene: simple_shear\nseed: {big}\n")
    refused(cli("validate", p), 2, str(p), "digits")
    refused(cli("validate", TINY, "--set", f"seed={big}"), 2, "--set seed", "digits")


def test_alias_bomb_is_refused_fast(tmp_path):
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for k in range(1, 9):
        prev, cur = chr(ord("a") + k - 1), chr(ord("a") + k)
        lines.append(f"{cur}: &{cur} [" + ",".join([f"*{prev}"] * 9) + "]")
    p = tmp_path / "bomb.yaml"
    p.write_text("scene: simple_shear\n" + "\n".join(lines) + "\n")
    assert p.stat().st_size < 600
    t0 = time.perf_counter()
    res = cli("validate", p)
    refused(res, 2, str(p), "alias")
    assert time.perf_counter() - t0 < 20  # the start-up of the interpreter is most of it (~1 s)


def test_oversized_file_is_refused_unread(tmp_path):
    p = tmp_path / "huge.yaml"
    with open(p, "w") as fh:
        fh.write("scene: simple_shear\n")
        fh.write("# " + "x" * 100 + "\n" * 1)
        fh.write(("#" + "y" * 1023 + "\n") * (5 * 1024))  # 5 MiB of comments
    refused(cli("validate", p), 2, str(p), "MiB")


# ---------------------------------------------------------------------------------------------
# 9: what cannot fit the machine is refused by plan; preparation of a large specimen is interruptible


def test_plan_refuses_a_specimen_that_does_not_fit_memory(monkeypatch, capsys):
    from simshear import plan as planmod

    monkeypatch.setattr(planmod, "available_memory", lambda: 2.0**30)  # a 1 GiB machine
    args = ["validate", DENSE, "--set", "specimen.counts=[1000000, 1, 1]", "--set", "specimen.width=4.0"]
    args += ["--set", "walls.length=10.0", "--set", "specimen.preparation=radius_expansion"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "specimen.counts" in err and "GiB" in err and "this machine fits about 671,088" in err


def test_sigint_stops_a_large_preparation_quickly(tmp_path):
    """300,000 disks take ~8 s to place and ~20 s per preparation trial: SIGINT must stop it within
    about a second (placement and kernel calls are of bounded length)."""
    out = tmp_path / "big.h5"
    proc = subprocess.Popen(
        [sys.executable, "-m", "simshear", "run", DENSE, "-o", str(out), "--quiet"]
        + [
            "--set",
            "specimen.counts=[300000, 1, 1]",
            "--set",
            "specimen.width=3.0",
            "--set",
            "walls.length=6.0",
        ]
        + ["--set", "measurement.circle_radius=0.5"],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.time() + 60
        while not out.exists() and time.time() < deadline:  # the file is created just before placement
            time.sleep(0.05)
        time.sleep(1.0)
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        stopped_in = time.perf_counter() - t0
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert stopped_in < 5.0  # placement checks every 1000 disks (25 ms); allow for a busy machine
    assert read_run(out).status["state"] == "interrupted"


# ---------------------------------------------------------------------------------------------
# 12, 13: options and output intervals are bounded


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--bins", "1e-9"], "--bins"),
        (["--bins", "0.5"], "at least 1"),
        (["--strains", ",".join(["0.01"] * 1000)], "at most 20"),
        (["--strains", "5"], "[0, 1]"),
    ],
)
def test_analyze_options_are_bounded(tmp_path, args, fragment):
    res = cli("analyze", tmp_path / "whatever.h5", *args)
    refused(res, 2, fragment)


@pytest.mark.parametrize(
    ("setting", "key"),
    [
        ("output.series_interval=1e-9", "output.series_interval"),
        ("output.frame_interval=1e-7", "output.frame_interval"),
    ],
)
def test_plan_refuses_intervals_beyond_the_record_budget(tmp_path, setting, key):
    res = cli("validate", TINY, "--set", setting)
    refused(res, 2, key, "budget")
    assert res.stdout == ""  # refused before the config is printed
    res = cli("run", TINY, "--set", setting, "-o", tmp_path / "o.h5")
    refused(res, 2, key, "budget")
    assert not (tmp_path / "o.h5").exists()


def test_plan_refuses_a_run_file_beyond_the_byte_budget():
    # 2,000 frames (within the frame budget) of 100,000 disks: about 40 GiB
    with pytest.raises(ConfigError, match=r"output.frame_interval: 2,0\d\d frames of 100,002 particles"):
        from simshear.plan import plan

        plan(
            cfgmod.load(
                DENSE,
                ["specimen.counts=[100000, 1, 1]", "specimen.width=1.0", "walls.length=4.0"]
                + ["specimen.preparation=radius_expansion"]  # the gas frame would not fit these walls
                + ["output.frame_interval=7.5e-5"],
            )
        )


def test_particles_record_budget(tmp_path):
    p = tmp_path / "p.yaml"
    p.write_text(PARTICLES.replace("duration: 2.0e-4", "duration: 100.0") + "output: {interval: 1}\n")
    refused(cli("validate", p), 2, "output.interval", "budget")


# ---------------------------------------------------------------------------------------------
# 14: resume a failed run with other numerics


def test_resume_a_failed_run_with_a_smaller_timestep(tmp_path):
    out = tmp_path / "failed.h5"
    # 5 MPa of shear stress on 1e8 N/m contacts: overlaps pass 10% of a radius early in the shear
    res = cli(
        "run", TINY, "-o", out, "--quiet", *SHORT, "--set", "output.frame_strains=[0.0]",
        "--set", "shear.normal_stress=5e6", "--set", "numerics.max_overlap_ratio=0.1",
    )  # fmt: skip
    refused(res, 3, "excessive overlap", f"simshear run --resume {out} --set numerics.timestep_factor")
    run = read_run(out)
    assert run.status["state"] == "failed" and run.status["stage"] == "shear"
    records = len(run.series.get("step", ()))  # rows after the last checkpoint were dropped
    # a physics key is still refused
    refused(cli("run", "--resume", out, "--set", "shear.friction=0.3"), 2, "only numerics")
    res = cli(
        "run", "--resume", out, "--quiet",
        "--set", "numerics.timestep_factor=0.4", "--set", "numerics.max_overlap_ratio=0.5",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    run = read_run(out)
    assert run.status["state"] == "complete" and len(run.series["step"]) > records
    assert run.series["shear_strain"][-1] == pytest.approx(0.02, abs=1e-4)
    # the file records the config it finished with, and that it was resumed with it
    assert run.config.numerics.timestep_factor == 0.4 and run.config.numerics.max_overlap_ratio == 0.5
    assert run.status["timestep"] == pytest.approx(0.4 * 1.348e-05, rel=1e-3)
    assert "resumed at step" in run.status["warnings"]
    refused(cli("run", "--resume", out, "-o", tmp_path / "other.h5"), 2, "--out")


def test_a_resumed_config_is_stored_only_with_its_checkpoint(copy_of):
    """A resume that fails before its first checkpoint must not leave the file's config and its
    checkpoint's digest disagreeing (a further resume would be refused)."""
    from simshear.io.hdf5 import config_digest, read_checkpoint

    out = copy_of()
    old = read_run(out).config_yaml
    w = RunWriter.reopen(out)
    w.set_config(old.replace("timestep_factor: 0.8", "timestep_factor: 0.4"))
    w.flush(state="failed", message="stopped before its checkpoint")
    assert read_run(out).config_yaml == old
    w.flush(checkpoint={"config_sha256": "x"}, state="interrupted")
    run = read_run(out)
    assert "timestep_factor: 0.4" in run.config_yaml
    with h5py.File(out) as f:
        assert f["parameters"].attrs["config_sha256"] == config_digest(run.config_yaml)
    assert read_checkpoint(out)["config_sha256"] == "x"


# ---------------------------------------------------------------------------------------------
# 15: geometrically impossible void ratios


def test_impossible_void_ratio_is_refused_by_validate():
    res = cli("validate", DENSE, "--set", "specimen.void_ratio=0.05")
    refused(res, 2, "specimen.void_ratio", "0.0967", "Florian")
    for e in (0.18, 0.22, 0.26):  # reachable targets are not refused
        assert cfgmod.load(DENSE, [f"specimen.void_ratio={e}"]).specimen.void_ratio == e


def test_densest_void_ratio_bound():
    from simshear.config import densest_void_ratio

    # one size: the hexagonal packing, pi / (2 sqrt 3)
    assert densest_void_ratio([0.004]) == pytest.approx(
        (1 - np.pi / (2 * np.sqrt(3))) / (np.pi / (2 * np.sqrt(3)))
    )
    # the paper's mix is allowed a little denser (radii 3-5 mm: q = 0.6), never below 0.09
    e = densest_void_ratio([0.003, 0.004, 0.005])
    assert 0.09 < e < 0.1027 and e == pytest.approx(0.0967, abs=1e-4)


# ---------------------------------------------------------------------------------------------
# 16: SIGTERM during start-up


@pytest.mark.parametrize("delay", [0.15, 0.3, 0.6])
def test_sigterm_during_start_up_exits_130(delay):
    proc = subprocess.Popen(
        [sys.executable, "-m", "simshear", "validate", DENSE],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    time.sleep(delay)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=30)
    if proc.returncode == 0:  # it had finished already (a fast machine): nothing to test at this delay
        pytest.skip(f"validate finished within {delay} s")
    if proc.returncode == -signal.SIGTERM and b"estimated memory" in out:
        # the command had printed its last line: the signal came during the interpreter's shutdown,
        # when CPython has restored the default handlers (seen once in a full suite at 0.6 s); not
        # start-up, and documented in the README as a limit
        pytest.skip(
            f"validate had finished its work within {delay} s; SIGTERM hit the interpreter's shutdown"
        )
    assert proc.returncode == 130, err
    assert b"Traceback" not in err and b"interrupted" in err


def test_an_error_caused_by_our_interrupt_exits_130_without_a_traceback(monkeypatch, capsys):
    """SIGTERM 0.3 s into `validate` on a fresh clone hit pydantic-core building a validator while the
    command's modules imported: our KeyboardInterrupt came back wrapped in a SchemaError, a traceback
    and exit 1. An error raised after the interrupt flag is set is the interrupt's: exit 130, one line;
    without the flag it is a bug and propagates."""
    from simshear import cli as climod

    def app_interrupted(**kwargs):
        climod._state["interrupted"] = True
        raise RuntimeError("Error building 'literal' validator: KeyboardInterrupt")

    monkeypatch.setattr(climod, "app", app_interrupted)
    monkeypatch.setattr(climod, "_state", {})
    assert climod._main(["validate", "x.yaml"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "interrupted"

    def app_bug(**kwargs):
        raise RuntimeError("a bug")

    monkeypatch.setattr(climod, "app", app_bug)
    monkeypatch.setattr(climod, "_state", {})
    with pytest.raises(RuntimeError, match="a bug"):
        climod._main(["validate", "x.yaml"])


# ---------------------------------------------------------------------------------------------
# 17: duplicate keys and strict types


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (
            "scene: simple_shear\nshear:\n  friction: 0.3\nshear:\n  friction: 0.5\n",
            "shear: duplicate key (lines 2 and 4)",
        ),
        ("scene: simple_shear\nshear:\n  friction: 0.3\n  friction: 0.5\n", "shear.friction: duplicate key"),
        ('scene: simple_shear\nspecimen:\n  width: "0.06"\n', "specimen.width = '0.06'"),
        ("scene: simple_shear\nshear:\n  friction: true\n", "shear.friction = True"),
        ("scene: simple_shear\nseed: 1.5\n", "seed = 1.5"),
        ("scene: simple_shear\nspecimen:\n  counts: [243, 146.0, 78]\n", "specimen.counts[1]"),
        (
            "scene: particles\nduration: 1\ndisks:\n  - {position: [0, '1'], radius: 0.001}\n",
            "disks[0].position[1]",
        ),
    ],
)
def test_duplicate_keys_and_loose_types_are_refused(tmp_path, text, fragment):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    refused(cli("validate", p), 2, fragment)


def test_integers_where_floats_belong_and_every_config_validate():
    cfg = cfgmod.validate({"scene": "simple_shear", "seed": 1, "shear": {"normal_stress": 130000}})
    assert cfg.shear.normal_stress == 130000.0 and isinstance(cfg.shear.normal_stress, float)
    for p in sorted((ROOT / "configs").glob("*.yaml")):
        again = cfgmod.loads(cfgmod.dump(cfgmod.load(p)))  # and the stored form round-trips
        assert again == cfgmod.load(p)
    # YAML 1.2 floats are numbers, not strings (PyYAML reads 1.0e8 as a string by itself)
    assert cfgmod.load(TINY, ["material.kn=1.0e8", "material.ks=6e7"]).material.ks == 6e7


# ---------------------------------------------------------------------------------------------
# 19: warnings for a particle through a wall and for meaningless fabric fits


def test_a_particle_through_a_wall_is_warned(tmp_path):
    p = tmp_path / "tunnel.yaml"
    p.write_text(
        "scene: particles\ndisks:\n  - {position: [0.0, 0.01], radius: 0.002}\n"
        "walls:\n  - {start: [-0.05, 0.0], end: [0.05, 0.0]}\ngravity: [0.0, -1.0e30]\nduration: 1.0e-4\n"
    )
    res = cli("run", p, "-o", tmp_path / "t.h5", "--quiet")
    assert res.returncode == 0 and "Traceback" not in res.stderr
    assert "warning: disks[0] passed through a wall" in res.stderr
    assert "passed through a wall" in read_run(tmp_path / "t.h5").status["warnings"]
    # and a disk that stays on its side is not warned about
    p.write_text(p.read_text().replace("-1.0e30", "-9.81"))
    res = cli("run", p, "-o", tmp_path / "t.h5", "--quiet", "--overwrite")
    assert res.returncode == 0 and "warning" not in res.stderr


def test_fabric_of_a_barely_loaded_shear_is_flagged(tmp_path):
    out = tmp_path / "low.h5"
    res = cli("run", TINY, "-o", out, "--quiet", *SHORT, "--set", "shear.normal_stress=1e-3")
    assert res.returncode == 0, res.stderr
    assert "anisotropy a reaches" in res.stderr and "> 1" in res.stderr
    res = cli("analyze", out, "-o", tmp_path / "a")
    assert res.returncode == 0, res.stderr
    import json

    notes = " ".join(json.loads((tmp_path / "a" / "summary.json").read_text())["notes"])
    assert "unreliable fit" in notes and "exceeds 1" in notes
