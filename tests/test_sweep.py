"""`simshear sweep`: plan and hashing, bad grids, reruns, interruption (SIGINT, SIGKILL of a worker) and
the executors (-j 2, --print-commands | sh, --index, --dask local) giving identical runs.csv.

The sweep is a 2 x 2 grid (shear.friction, shear.normal_stress) x 2 seeds of the tiny config, sheared
to gamma = 0.02 to keep the suite fast. Run files are compared dataset by dataset (not byte by byte:
the status attributes hold wall-clock timings, and checkpoints are written at wall-clock intervals, so
/simshear/checkpoint is left out; every other dataset, the config, series, frames and contacts, must
be bit-identical).
"""

from __future__ import annotations

import csv
import os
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
from simshear import sweep as sw
from simshear.errors import ConfigError

TINY = str(ROOT / "configs" / "tiny.yaml")
SHORT = ["--set", "shear.target_shear_strain=0.02", "--set", "output.frame_strains=[0.0,0.02]"]
GRID = ["-g", "shear.friction=0.3,0.5", "-g", "shear.normal_stress=100e3,130e3", "--seeds", "2"]
N_RUNS = 8
PEAK = "peaks.stress_ratio.max_y"  # the largest q/p, a summary scalar of simshear.analysis.report


def sweep_cli(out: Path, *args: str) -> subprocess.CompletedProcess:
    """`simshear sweep` of the test sweep into `out`, in this process (conftest's `simshear`)."""
    return simshear("sweep", TINY, *GRID, *SHORT, "-o", out, *args)


def _env() -> dict[str, str]:
    """The environment with this interpreter's scripts (simshear) first on PATH."""
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return env


def datasets(path: Path) -> dict[str, np.ndarray]:
    """Every dataset of a run file but the checkpoint (see the module docstring)."""
    out = {}
    with h5py.File(path, "r") as f:

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not name.startswith("simshear/checkpoint"):
                out[name] = np.asarray(obj[()])

        f.visititems(visit)
    return out


def assert_same_runs(a: Path, b: Path) -> None:
    fa, fb = sorted(a.glob("*.h5")), sorted(b.glob("*.h5"))
    assert [p.name for p in fa] == [p.name for p in fb]
    for pa, pb in zip(fa, fb, strict=True):
        da, db = datasets(pa), datasets(pb)
        assert da.keys() == db.keys(), pa.name
        for k in da:
            eq = np.array_equal(da[k], db[k], equal_nan=da[k].dtype.kind == "f")
            assert eq, f"{pa.name}: dataset {k} differs"


def states(out: Path) -> dict[str, str]:
    res = {}
    for p in out.glob("*.h5"):
        with h5py.File(p, "r") as f:
            res[p.stem] = str(f["simshear/status"].attrs["state"])
    return res


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The uninterrupted sweep, in this process's executor (-j 1)."""
    out = tmp_path_factory.mktemp("sweep") / "ref"
    r = sweep_cli(out, "-j", "1")
    assert r.returncode == 0, r.stderr
    return out


# ---------------------------------------------------------------------------------------------
# Plan and hashing


def test_split_values_keeps_lists_whole():
    assert sw.split_values("0.3, 0.5") == ["0.3", "0.5"]
    assert sw.split_values("[10,20],[20,30]") == ["[10,20]", "[20,30]"]


def test_config_hash_ignores_the_label_and_follows_every_value():
    a = cfgmod.load(TINY)
    assert sw.config_hash(a) == sw.config_hash(a.model_copy(update={"name": "other"}))
    b = cfgmod.load(TINY, ["shear.friction=0.41"])
    assert sw.config_hash(a) != sw.config_hash(b)
    assert len(sw.config_hash(a)) == sw.HASH_DIGITS


def test_plan_is_the_product_times_the_seeds(tmp_path):
    grids = ["shear.friction=0.3,0.5", "specimen.counts=[30,20,10],[32,20,8]"]
    plan = sw.plan_sweep(TINY, grids, tmp_path, seeds=3)
    assert len(plan.runs) == 2 * 2 * 3
    assert plan.keys == ["shear.friction", "specimen.counts", "seed"]
    assert [r.values["seed"] for r in plan.runs[:3]] == [1, 2, 3]
    assert plan.runs[3].values == {"shear.friction": 0.3, "specimen.counts": [32, 20, 8], "seed": 1}
    assert len({r.hash for r in plan.runs}) == len(plan.runs)
    for r in plan.runs:  # the stored config hashes to the file name, and runs one numba thread
        assert r.path == tmp_path / f"{r.hash}.h5"
        assert sw.config_hash(r.config) == r.hash
        assert r.config.numerics.threads == 1
        assert r.config.name == f"tiny_{r.hash}"
    assert not any(tmp_path.iterdir())  # planning writes nothing
    reps = sw.plan_sweep(TINY, [], tmp_path, replicas=2)
    assert [r.values["seed"] for r in reps.runs] == [3, 4]  # the config's seed (3) and the next


@pytest.mark.parametrize(
    "grid, needle",
    [
        ("shear.frction=0.3,0.4", "shear.frction: unknown key"),
        ("shear.friction=", "--grid shear.friction: empty value"),
        ("shear.friction=0.3,,0.4", "--grid shear.friction: empty value"),
        ("shear.friction=0.3,-1", "--grid shear.friction=-1"),
        ("duration=1,2", "duration: unknown key"),  # a key of the particles scene
        ("shear.friction=0.3,0.3", "value 0.3 is given twice"),
        ("name=a,b", "--grid name"),
        ("shear.friction", "expected KEY=V1,V2"),
    ],
)
def test_bad_grids_exit_2_before_any_run_naming_the_key(tmp_path, grid, needle):
    out = tmp_path / "sweep"
    r = simshear("sweep", TINY, "-g", "shear.normal_stress=1e5", "-g", grid, "-o", out)
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists()  # nothing ran, nothing was written


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"seeds": 0}, "--seeds 0"),
        ({"replicas": 10**9}, "--replicas 1000000000"),
        ({"seeds": 2, "replicas": 2}, "one of"),
    ],
)
def test_realisations_are_bounded(tmp_path, kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        sw.plan_sweep(TINY, [], tmp_path, **kwargs)


def test_oversized_plan_is_refused(tmp_path):
    grids = [f"shear.friction={','.join(str(0.01 * k) for k in range(1, 101))}"]
    with pytest.raises(ConfigError, match="at most 10,000"):
        sw.plan_sweep(TINY, grids, tmp_path, seeds=101)


# ---------------------------------------------------------------------------------------------
# Runs, reruns, runs.csv


def test_sweep_writes_one_file_per_config_and_runs_csv(reference):
    assert len(list(reference.glob("*.h5"))) == N_RUNS
    assert set(states(reference).values()) == {"complete"}
    with (reference / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == N_RUNS
    assert {"shear.friction", "shear.normal_stress", "seed", "status", PEAK} <= set(rows[0])
    assert {(r["shear.friction"], r["shear.normal_stress"], r["seed"]) for r in rows} == {
        (f, s, k) for f in ("0.3", "0.5") for s in ("100000.0", "130000.0") for k in ("1", "2")
    }
    for r in rows:
        assert r["status"] == "complete" and r["exit_code"] == "0"
        assert 0.0 < float(r[PEAK]) < 1.0
        assert (reference / f"{r['hash']}.h5").exists()
        stored = cfgmod.loads(h5py.File(reference / f"{r['hash']}.h5")["parameters/config_yaml"][()].decode())
        assert sw.config_hash(stored) == r["hash"]
        assert stored.shear.friction == float(r["shear.friction"])
    # the summary scalars are those of the analysis (report.analyze_run), not a copy of it
    from simshear.analysis.report import analyze_run

    first = reference / f"{rows[0]['hash']}.h5"
    assert float(rows[0][PEAK]) == analyze_run(first).summary["peaks"]["stress_ratio"]["max_y"]


def test_second_sweep_does_no_work(reference):
    before = {p.name: p.stat().st_mtime_ns for p in reference.glob("*.h5")}
    csv_before = (reference / "runs.csv").read_text()
    t0 = time.perf_counter()
    r = sweep_cli(reference, "-j", "2")
    assert r.returncode == 0, r.stderr
    assert "ran 0 now" in r.stdout
    assert {p.name: p.stat().st_mtime_ns for p in reference.glob("*.h5")} == before
    assert (reference / "runs.csv").read_text() == csv_before
    assert time.perf_counter() - t0 < 30  # a scan, no run (a run of the 8 takes several seconds)


def test_failed_run_is_reported_and_not_rerun_unless_asked(tmp_path):
    out = tmp_path / "fail"
    args = ["-g", "numerics.max_overlap_ratio=0.25,0.002", *SHORT, "-o", str(out), "-j", "1"]
    r = simshear("sweep", TINY, *args)
    assert r.returncode == 3
    assert "failed:" in r.stdout and "exit 3: excessive overlap" in r.stdout and "--retry-failed" in r.stdout
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert [(x["status"], x["exit_code"]) for x in rows] == [("complete", "0"), ("failed", "3")]
    assert "excessive overlap" in rows[1]["message"]
    failed = out / f"{rows[1]['hash']}.h5"
    mtime = failed.stat().st_mtime_ns
    r = simshear("sweep", TINY, *args)
    assert r.returncode == 3 and "ran 0 now" in r.stdout
    assert failed.stat().st_mtime_ns == mtime  # not rerun
    r = simshear("sweep", TINY, *args, "--retry-failed")
    assert r.returncode == 3 and "ran 1 now" in r.stdout  # rerun (and fails again: it is deterministic)
    assert failed.stat().st_mtime_ns != mtime


# ---------------------------------------------------------------------------------------------
# Interrupted and killed sweeps


def _wait_for(pred, timeout: float = 120.0) -> None:
    t_end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > t_end:
            raise AssertionError("timed out waiting for the sweep")
        time.sleep(0.05)


def _finish_and_compare(out: Path, reference: Path) -> None:
    """Rerun: only what was not complete runs, complete files are left alone, and the result is the
    uninterrupted sweep's, dataset for dataset, and its runs.csv byte for byte."""
    st = states(out)
    done = {h: (out / f"{h}.h5").stat().st_mtime_ns for h, s in st.items() if s == "complete"}
    assert len(done) < N_RUNS
    r = sweep_cli(out, "-j", "2")
    assert r.returncode == 0, r.stderr
    assert f"ran {N_RUNS - len(done)} now" in r.stdout
    assert {h: (out / f"{h}.h5").stat().st_mtime_ns for h in done} == done
    assert set(states(out).values()) == {"complete"}
    assert_same_runs(out, reference)
    assert (out / "runs.csv").read_text() == (reference / "runs.csv").read_text()


@pytest.mark.slow
def test_sigint_stops_the_sweep_with_130_and_a_rerun_finishes_it(tmp_path, reference):
    out = tmp_path / "int"
    cmd = [sys.executable, "-m", "simshear", "sweep", TINY, *GRID, *SHORT, "-o", str(out), "-j", "2"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: "complete" in states(out).values() if out.exists() else False)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted by SIGINT" in err and "Traceback" not in err
    st = states(out)
    assert "complete" in st.values() and set(st.values()) <= {"complete", "interrupted"}
    # what is left to do, as shell lines: the interrupted runs resume from their checkpoints
    lines = sweep_cli(out, "--print-commands").stdout.splitlines()
    assert len(lines) == N_RUNS - list(st.values()).count("complete")
    resumable = [h for h, v in st.items() if v == "interrupted" and sw.run_state(out / f"{h}.h5").resumable]
    assert sorted(x.split()[3] for x in lines if "--resume" in x) == sorted(
        str(out / f"{h}.h5") for h in resumable
    )
    _finish_and_compare(out, reference)


def _workers(pid: int) -> list[int]:
    """The sweep's worker processes (spawned children running multiprocessing's spawn_main)."""
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids += [int(k) for k in (task / "children").read_text().split()]
    out = []
    for k in kids:
        try:
            if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes():
                out.append(k)
        except OSError:
            pass
    return out


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="finds the workers through /proc (Linux)")
def test_sigkill_of_a_worker_loses_only_its_run(tmp_path, reference):
    out = tmp_path / "kill"
    cmd = [sys.executable, "-m", "simshear", "sweep", TINY, *GRID, *SHORT, "-o", str(out), "-j", "2"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # halfway: some runs complete, and a worker busy with a run that is still running
    _wait_for(
        lambda: out.exists() and "complete" in states(out).values() and "running" in states(out).values()
    )
    victims = _workers(p.pid)
    assert victims
    # a file marked running means a worker is inside that run; kill every worker, so that the busy one
    # is surely hit (an idle or summarising one loses nothing), and the sweep must replace them
    for v in victims:
        os.kill(v, signal.SIGKILL)
    stdout, err = p.communicate(timeout=180)
    # the other runs went on, in replacement workers; the sweep reports the lost run and exits 3
    assert p.returncode == 3, err
    assert "worker lost" in stdout and "killed by SIGKILL" in stdout
    assert "Traceback" not in err
    _finish_and_compare(out, reference)


# ---------------------------------------------------------------------------------------------
# Executors give identical runs.csv


def test_two_worker_processes_give_the_same_sweep(tmp_path, reference):
    out = tmp_path / "j2"
    r = sweep_cli(out, "-j", "2")
    assert r.returncode == 0, r.stderr
    assert (out / "runs.csv").read_text() == (reference / "runs.csv").read_text()
    assert_same_runs(out, reference)


@pytest.mark.slow
def test_print_commands_piped_to_sh_gives_the_same_sweep(tmp_path, reference):
    out = tmp_path / "sh"
    r = sweep_cli(out, "--print-commands")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) == N_RUNS and all(x.startswith("simshear run ") for x in lines)
    assert not list(out.glob("*.h5"))  # printing runs nothing
    sh = subprocess.run(["sh"], input=r.stdout, capture_output=True, text=True, timeout=300, env=_env())
    assert sh.returncode == 0, sh.stderr
    assert sweep_cli(out, "--print-commands").stdout == ""  # nothing left to do
    r = sweep_cli(out, "--collect")
    assert r.returncode == 0, r.stderr
    assert (out / "runs.csv").read_text() == (reference / "runs.csv").read_text()
    assert_same_runs(out, reference)


@pytest.mark.slow
def test_index_over_every_run_gives_the_same_sweep(tmp_path, reference):
    out = tmp_path / "idx"
    r = sweep_cli(out, "--count")
    assert r.returncode == 0 and r.stdout.strip() == str(N_RUNS)
    for i in range(N_RUNS):
        r = sweep_cli(out, "--index", str(i), "-q")
        assert r.returncode == 0, r.stderr
    assert not (out / "runs.csv").exists()  # array tasks do not race for runs.csv
    r = sweep_cli(out, "--index", str(N_RUNS))
    assert r.returncode == 2 and "from 0 to 7" in r.stderr
    r = sweep_cli(out, "--collect")
    assert r.returncode == 0, r.stderr
    assert (out / "runs.csv").read_text() == (reference / "runs.csv").read_text()


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_sweep(tmp_path, reference):
    pytest.importorskip(
        "dask.distributed", reason="the dask extra is not installed (pip install 'simshear[dask]')"
    )
    out = tmp_path / "dask"
    r = sweep_cli(out, "--dask", "local", "-j", "2")
    assert r.returncode == 0, r.stderr
    assert (out / "runs.csv").read_text() == (reference / "runs.csv").read_text()
    assert_same_runs(out, reference)


# ---------------------------------------------------------------------------------------------
# simshear analyze DIR


def test_ensemble_stats_are_mean_and_standard_error_over_the_realisations():
    from simshear.analysis.sweep import ensemble_stats

    rows = [
        {"k": "1", "seed": "1", "status": "complete", "q": "1.0"},
        {"k": "1", "seed": "2", "status": "complete", "q": "2.0"},
        {"k": "1", "seed": "3", "status": "complete", "q": "6.0"},
        {"k": "1", "seed": "4", "status": "failed", "q": "100.0"},  # left out
        {"k": "2", "seed": "1", "status": "complete", "q": "5.0"},
    ]
    a, b = ensemble_stats(rows, ["k"], ["q"])
    assert (a["k"], a["n"], a["q"]) == ("1", 3, 3.0)
    assert a["se_q"] == pytest.approx(np.std([1.0, 2.0, 6.0], ddof=1) / np.sqrt(3), rel=1e-12)
    assert (b["n"], b["q"]) == (1, 5.0) and np.isnan(b["se_q"])


@pytest.mark.slow
def test_analyze_sweep_directory(reference, tmp_path):
    out = tmp_path / "analysis"
    r = subprocess.run(
        [sys.executable, "-m", "simshear", "analyze", str(reference), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "n = 2, largest q/p = " in r.stdout
    runs = list(csv.DictReader((reference / "runs.csv").open()))
    ens = list(csv.DictReader((out / "ensemble.csv").open()))
    assert len(ens) == 4 and {e["n"] for e in ens} == {"2"}
    for e in ens:
        x = [
            float(x[PEAK])
            for x in runs
            if (x["shear.friction"], x["shear.normal_stress"])
            == (e["shear.friction"], e["shear.normal_stress"])
        ]
        assert float(e[PEAK]) == pytest.approx(np.mean(x), rel=1e-12)
        assert float(e[f"se_{PEAK}"]) == pytest.approx(np.std(x, ddof=1) / np.sqrt(2), rel=1e-12)
    for key in ("shear_friction", "shear_normal_stress"):
        assert (out / f"sweep_{key}.png").stat().st_size > 10_000
    # the runs analysed together, one folder per run with its series and summary; by default (--figures
    # auto) neither per-run figures nor overlays, but each setting's ensemble with its band figures
    runs_dirs = [p for p in (out / "runs").iterdir() if p.is_dir() and p.name.startswith("tiny_")]
    assert len(runs_dirs) == N_RUNS
    assert all((d / "series.csv").exists() and (d / "summary.json").exists() for d in runs_dirs)
    assert (
        not list((out / "runs").glob("tiny_*/*.png"))
        and not (out / "runs" / "fig04_stress_strain.png").exists()
    )
    assert len(list((out / "runs").glob("ensemble_*/fig04_stress_strain.png"))) == 4


def test_analyze_of_a_directory_without_runs_csv_exits_4(tmp_path):
    r = simshear("analyze", tmp_path)
    assert r.returncode == 4 and "runs.csv" in r.stderr and "Traceback" not in r.stderr


def test_a_file_that_holds_another_config_is_never_overwritten(tmp_path, reference):
    out = tmp_path / "foreign"
    out.mkdir()
    plan = sw.plan_sweep(TINY, ["shear.friction=0.3,0.5"], out, overrides=[a for a in SHORT if a != "--set"])
    a, b = plan.runs
    src = next(reference.glob("*.h5"))
    (out / a.path.name).write_bytes(src.read_bytes())  # a run of another config under a's name
    before = (out / a.path.name).read_bytes()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "simshear",
            "sweep",
            TINY,
            "-g",
            "shear.friction=0.3,0.5",
            *SHORT,
            "-o",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 4 and "holds another config" in r.stderr and "Traceback" not in r.stderr
    assert (out / a.path.name).read_bytes() == before and not b.path.exists()


# ---------------------------------------------------------------------------------------------
# Issue 24: two sweeps on one directory (case 5), a full disk (case 3), a particles base (case 7)


def _planned(tmp_path):
    plan = sw.plan_sweep(TINY, ["shear.friction=0.3"], tmp_path / "s", overrides=SHORT[1::2])
    return plan.runs[0]


def test_a_run_another_process_holds_is_left_to_it(tmp_path):
    """The task takes the run's lock before it reads or clears the file: a run another sweep is
    writing (a file still 'running', no checkpoint yet) is reported as running elsewhere, never
    cleared nor marked failed."""
    import hashlib
    import threading

    from simshear.io.hdf5 import RunWriter, run_lock

    run = _planned(tmp_path)
    run.path.parent.mkdir(parents=True)
    RunWriter.create(run.path, cfgmod.dump(run.config), "simple_shear")  # the other sweep's fresh file
    before = hashlib.sha256(run.path.read_bytes()).hexdigest()
    held, release = threading.Event(), threading.Event()

    def other():  # another writer (a thread is refused like a process)
        with run_lock(run.path):
            held.set()
            release.wait(30)

    t = threading.Thread(target=other)
    t.start()
    try:
        assert held.wait(10)
        out = sw.run_one(cfgmod.dump(run.config), run.path)
    finally:
        release.set()
        t.join()
    assert out["status"] == "running" and out["exit_code"] is None
    assert "running elsewhere" in out["message"] and "another simshear process" in out["message"]
    assert hashlib.sha256(run.path.read_bytes()).hexdigest() == before  # untouched
    assert sw.run_state(run.path).status == "running"


def test_a_run_whose_file_cannot_be_written_is_not_a_failure(tmp_path, monkeypatch):
    """A full disk is not the run's failure (exit 3, never rerun): the task reports exit 4 and leaves
    the file as its last flush, which the next sweep resumes."""
    from simshear import runner
    from simshear.errors import RunFileError
    from simshear.io.hdf5 import RunWriter

    run = _planned(tmp_path)
    run.path.parent.mkdir(parents=True)

    def full(cfg, path, **kw):
        RunWriter.create(path, cfgmod.dump(cfg), "simple_shear")
        raise RunFileError(f"{path}: cannot be written while flushing (no space left on device)")

    monkeypatch.setattr(runner, "run_config", full)
    out = sw.run_one(cfgmod.dump(run.config), run.path)
    assert out["status"] == "error" and out["exit_code"] == 4
    assert "no space left on device" in out["message"] and "a rerun resumes it" in out["message"]
    state = sw.run_state(run.path)
    assert state.status == "running"  # not 'failed': the next sweep runs it again
    plan = sw.plan_sweep(TINY, ["shear.friction=0.3"], tmp_path / "s", overrides=SHORT[1::2])
    assert [t.run.hash for t in sw.todo(plan, sw.scan(plan))] == [run.hash]
    result = sw.SweepResult(plan, sw.scan(plan), {run.hash: out}, None)
    assert result.exit_code == 4
    assert any("exit 4: " in line and "no space left" in line for line in result.lines())


def test_a_particles_config_is_swept_by_its_keys(tmp_path):
    """Issue 24 case 7: a particles base has no seed; its keys sweep, --seeds is refused with exit 2."""
    import yaml

    base = tmp_path / "p.yaml"
    base.write_text(
        yaml.safe_dump(
            {
                "scene": "particles",
                "name": "pair",
                "duration": 1e-4,
                "disks": [
                    {"position": [0.0, 0.0], "radius": 0.001, "velocity": [0.1, 0.0]},
                    {"position": [0.003, 0.0], "radius": 0.001},
                ],
            }
        )
    )
    plan = sw.plan_sweep(base, ["duration=1e-4,2e-4"], tmp_path / "s")
    assert len(plan.runs) == 2
    with pytest.raises(ConfigError, match="has no seed"):
        sw.plan_sweep(base, ["duration=1e-4,2e-4"], tmp_path / "s", seeds=2)


@pytest.mark.slow
def test_two_sweeps_on_one_directory_share_it(tmp_path):
    """Issue 24 case 5 end to end: a second sweep started on the directory of a running one leaves
    the first one's runs alone (running elsewhere, exit 4 or 0), and between them every run completes
    and nothing is recorded as failed."""
    out = tmp_path / "X"
    # runs of a few seconds each (gamma 0.5), and the second sweep starts while the first holds a run's
    # lock: with runs shorter than a process's start-up the first sweep could finish before the second
    # looked (seen once the kernels got faster), and the case would not be tested
    long = ["--set", "shear.target_shear_strain=0.5", "--set", "output.frame_strains=[0.0,0.5]"]
    cmd = [sys.executable, "-m", "simshear", "sweep", TINY, "--seeds", "2", *long, "-o", str(out), "-j", "1"]
    a = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: out.exists() and any(out.glob("*.h5.lock")))
    b = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    sa, ea = a.communicate(timeout=300)
    assert a.returncode in (0, 4) and b.returncode in (0, 4), (sa, ea, b.stdout, b.stderr)
    assert "running elsewhere" in sa + b.stdout
    assert "Traceback" not in ea + b.stderr and "failed" not in sa + b.stdout
    r = subprocess.run([*cmd[:-2], "--collect"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert set(states(out).values()) == {"complete"}


# ---------------------------------------------------------------------------------------------
# Issue 24: analyze DIR does not take runs.csv on trust (case 7 and the doubtful list)


def _analyze_dir(d: Path) -> subprocess.CompletedProcess:
    return simshear("analyze", d, "-o", d / "an")


def _copy_sweep(reference: Path, to: Path) -> Path:
    import shutil

    to.mkdir()
    for p in reference.iterdir():
        if p.suffix in (".h5", ".csv"):
            shutil.copyfile(p, to / p.name)
    return to


def test_an_undecodable_runs_csv_exits_4(tmp_path):
    (tmp_path / "runs.csv").write_bytes(b"x\xff\n")
    r = _analyze_dir(tmp_path)
    assert r.returncode == 4 and "runs.csv: not a runs.csv simshear wrote" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (lambda lines: lines[:-1] + [lines[-1].split(",complete,")[0] + ",complete"], "truncated or edited"),
        (
            lambda lines: [lines[0], lines[1].replace(lines[1].split(",")[1], "../../x", 1), *lines[2:]],
            "is not a run's hash",
        ),
    ],
    ids=["truncated-row", "hash-outside-the-sweep"],
)
def test_a_damaged_runs_csv_is_refused(reference, tmp_path, edit, fragment):
    d = _copy_sweep(reference, tmp_path / "d")
    lines = (d / "runs.csv").read_text().splitlines()
    (d / "runs.csv").write_text("\n".join(edit(lines)) + "\n")
    r = _analyze_dir(d)
    assert r.returncode == 4 and fragment in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_a_swapped_run_file_is_not_overlaid(reference, tmp_path):
    """A run file replaced by another run (of another config) under its name is refused (hash check)."""
    import shutil

    d = _copy_sweep(reference, tmp_path / "d")
    files = sorted(d.glob("*.h5"))
    shutil.copyfile(files[1], files[0])
    r = _analyze_dir(d)
    assert r.returncode == 4 and files[0].name in r.stderr and "another config" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="finds the workers through /proc (Linux)")
def test_sigkill_of_the_sweep_stops_its_workers(tmp_path):
    """Doubtful case: SIGKILL of the sweep's own process left its workers running unseen (a rerun
    then met their runs). A worker notices that its parent is gone, its run checkpoints and marks the
    file interrupted within seconds, and a rerun finishes the sweep."""
    out = tmp_path / "orphans"
    slow = [
        "--set",
        "shear.target_shear_strain=0.02",
        "--set",
        "output.frame_strains=[0.0]",
        "--set",
        "material.rolling.friction=0.1",
        "--set",
        "material.rolling.stiffness_factor=1e3",  # a shear of some 20 s
    ]
    cmd = [sys.executable, "-m", "simshear", "sweep", TINY, "--seeds", "2", *slow, "-o", str(out), "-j", "2"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: out.exists() and list(states(out).values()).count("running") == 2)
    workers = _workers(p.pid)
    assert len(workers) == 2
    os.kill(p.pid, signal.SIGKILL)
    p.communicate(timeout=30)

    def alive(pid: int) -> bool:  # a zombie no one reaps (the sweep is gone) counts as gone
        try:
            return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
        except OSError:
            return False

    t_end = time.monotonic() + 10
    while time.monotonic() < t_end and any(alive(w) for w in workers):
        time.sleep(0.1)
    assert not any(alive(w) for w in workers), "the workers outlived their sweep"
    assert set(states(out).values()) <= {"interrupted", "complete"}, states(out)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert set(states(out).values()) == {"complete"}


def test_runs_of_another_plan_in_the_directory_are_named(tmp_path):
    """Doubtful case: a sweep rerun after its base config was edited wrote a runs.csv without the
    old plan's runs, silently; it says so."""
    plan = sw.plan_sweep(TINY, ["shear.friction=0.3"], tmp_path / "s", overrides=SHORT[1::2])
    plan.out_dir.mkdir(parents=True)
    (plan.out_dir / "0123456789ab.h5").write_bytes(b"a run of the plan before the edit")
    res = sw.SweepResult(plan, sw.scan(plan), {}, None)
    note = [line for line in res.lines() if line.startswith("note:")]
    assert (
        len(note) == 1
        and "1 run file(s)" in note[0]
        and "0123456789ab.h5" in note[0]
        and "its own -o" in note[0]
    )
    assert sw.other_runs(plan) == [plan.out_dir / "0123456789ab.h5"]
