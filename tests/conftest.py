"""Fixtures shared by the test modules."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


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
