"""Fixtures shared by the test modules."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def simshear(*args, cwd: Path | str | None = None) -> subprocess.CompletedProcess:
    """`simshear ARGS` through the console script's own entry point (`simshear.cli.main`) in this
    process, stdout and stderr captured as text: the exit code and the messages a user at the shell
    gets, without a new interpreter's start (about 0.4 s for `validate`, 1.5 s for a run or an
    analysis: its imports and the kernels loaded from numba's cache). An exception that escapes `main`
    (a traceback at the shell) fails the test as it is raised. What needs a process of its own stays
    in a subprocess: signals, a lock held by another process, the interpreter's exit status, imports."""
    from simshear.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    try:
        os.chdir(cwd or ROOT)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in args])
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(["simshear", *map(str, args)], code, out.getvalue(), err.getvalue())


def validate_config(tmp_path: Path, data: dict, *sets: str) -> subprocess.CompletedProcess:
    """`simshear validate` of the config `data` (written as YAML in tmp_path) with `--set` overrides
    (`simshear`: in this process, the exit code and stderr a user at the shell gets)."""
    import yaml

    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(data))
    args = [x for s in sets for x in ("--set", s)]
    return simshear("validate", path, *args)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """One complete run of configs/tiny.yaml through the command line, made once per test process;
    the tests only read it (copies go to their own tmp_path)."""
    out = tmp_path_factory.mktemp("run") / "tiny.h5"
    res = simshear("run", ROOT / "configs/tiny.yaml", "-o", out, "--quiet")
    assert res.returncode == 0, res.stderr
    return out


# ---------------------------------------------------------------------------------------------
# Each compiled variant once per test session, not once per worker

#: the kernel variants the fast suite compiles (`simshear.engine.warmup` arguments), in two groups of
#: about equal compile time, one process each; measured by logging every variant the suite's engines
#: compiled (2026-12-18: these 8, the linear law's serial walls variant 92% of the engines made).
#: A variant missing here is compiled by the workers that need it, as before. The kernels that evaluate
#: no contact compile once per loop and boundary, whatever the law: so the walls variants go together
#: (after the serial one, which `make install` leaves in the cache, each costs its sweeps and loop,
#: about 5 s) and the periodic cell's apart (about 10 s for its first variant, 5 s for the others).
PREWARM = (
    ({}, {"threads": 2}, {"rolling": True}, {"rolling": True, "threads": 2}, {"law": "hertz_mindlin"}),
    ({"periodic": True}, {"periodic": True, "threads": 2}, {"law": "hertz_mindlin", "periodic": True}),
)
_prewarm: dict[str, float] = {}


def pytest_configure(config):
    """With several xdist workers, compile every variant of PREWARM into numba's cache before they start
    (in two processes, one per group; numba's index is locked for saves, `simshear.core.cache`), so that
    the workers load it instead of each compiling what its tests need. A single process compiles on
    demand. SIMSHEAR_TEST_PREWARM=0 turns it off."""
    if hasattr(config, "workerinput") or os.environ.get("SIMSHEAR_TEST_PREWARM", "1") == "0":
        return
    workers = getattr(config.option, "numprocesses", None) or 0
    if not isinstance(workers, int) or workers < 2:
        return
    t0 = time.perf_counter()
    code = "import json, sys; from simshear.engine import warmup; [warmup(**kw) for kw in json.loads(sys.argv[1])]"
    procs = [
        subprocess.Popen([sys.executable, "-c", code, json.dumps(list(group))], cwd=ROOT) for group in PREWARM
    ]
    codes = [p.wait() for p in procs]
    if any(codes):
        raise pytest.UsageError(f"compiling the kernels before the tests failed (exit codes {codes})")
    _prewarm["s"] = time.perf_counter() - t0


def pytest_report_header(config):
    if "s" in _prewarm:
        n = sum(len(g) for g in PREWARM)
        return f"simshear: {n} kernel variants compiled or loaded from numba's cache in {_prewarm['s']:.1f} s"
    return None
