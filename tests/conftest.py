"""Fixtures shared by the test modules."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def validate_config(tmp_path: Path, data: dict, *sets: str) -> subprocess.CompletedProcess:
    """`simshear validate` of the config `data` (written as YAML in tmp_path) with `--set` overrides,
    in a subprocess: what a user at the shell gets (exit code, stderr)."""
    import yaml

    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(data))
    args = [x for s in sets for x in ("--set", s)]
    return subprocess.run(
        [sys.executable, "-m", "simshear", "validate", str(path), *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        check=False,
    )


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """One complete run of configs/tiny.yaml through the command line, made once per test process;
    the tests only read it (copies go to their own tmp_path)."""
    out = tmp_path_factory.mktemp("run") / "tiny.h5"
    subprocess.run(
        [sys.executable, "-m", "simshear", "run", str(ROOT / "configs/tiny.yaml"), "-o", str(out), "--quiet"],
        check=True,
        cwd=ROOT,
    )
    return out
