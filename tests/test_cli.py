"""The command line: exit codes, plain error lines, no tracebacks."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import ROOT, simshear

from simshear.cli import main

DENSE = str(ROOT / "configs/oda_dense.yaml")


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "simshear", *args], capture_output=True, text=True, timeout=120, check=False
    )


def test_validate_prints_resolved_config_and_derived_figures(capsys):
    assert main(["validate", DENSE, "--set", "shear.friction=0.3"]) == 0
    out = capsys.readouterr().out
    assert "friction: 0.3" in out
    assert "critical timestep" in out and "timestep used" in out
    assert "particle masses" in out and "0.076341" in out  # 2700 * pi * 0.003^2
    assert "kn_pp=5e+07" in out  # PFC series combination of two 1e8 balls
    assert "stage shear" in out


def test_version():
    res = run_cli("--version")
    assert res.returncode == 0 and "simshear" in res.stdout


# (description, file content or None for the paper config, extra args, key that must be named)
CASES = [
    ("negative stiffness via --set", None, ["--set", "material.kn=-1"], "material.kn"),
    ("unknown key via --set", None, ["--set", "shear.speed=2"], "shear.speed"),
    ("nan via --set", None, ["--set", "material.ks=.nan"], "material.ks"),
    ("string for a number", None, ["--set", "seed=seven"], "seed"),
    ("circle too large", None, ["--set", "measurement.circle_radius=0.1"], "measurement.circle_radius"),
    ("malformed --set", None, ["--set", "shearfriction"], "KEY=VALUE"),
    ("empty file", "", [], "empty"),
    ("not yaml", "scene: simple_shear\n  bad: [", [], "not valid YAML"),
    ("list at top", "- 1\n- 2\n", [], "mapping"),
    ("missing scene", "name: x\n", [], "scene"),
    ("counts/radii mismatch", "scene: simple_shear\nspecimen:\n  counts: [1, 2]\n", [], "radii"),
    ("missing file", "MISSING", [], "no such file"),
    ("list where mapping belongs", "scene: simple_shear\nshear: [0.4]\n", [], "shear"),
    ("inf", "scene: simple_shear\nshear:\n  top_velocity: .inf\n", [], "shear.top_velocity"),
    ("particles missing disks", "scene: particles\nduration: 1\n", [], "disks"),
]


@pytest.mark.parametrize(("case", "text", "args", "key"), CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("command", ["validate", "run"])
def test_bad_input_exits_2_without_traceback(tmp_path, case, text, args, key, command):
    if text is None:
        path = DENSE
    elif text == "MISSING":
        path = str(tmp_path / "nope.yaml")
    else:
        (tmp_path / "c.yaml").write_text(text)
        path = str(tmp_path / "c.yaml")
    # in this process (conftest's `simshear`); the exit codes of the interpreter are run_cli's tests
    res = (
        simshear(command, path, *args, "-o", tmp_path / "o.h5")
        if command == "run"
        else simshear(command, path, *args)
    )
    assert res.returncode == 2, res.stderr
    assert key in res.stderr, res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    assert len(res.stderr.strip().splitlines()) <= 6, res.stderr
    assert not (tmp_path / "o.h5").exists()


def test_usage_errors_exit_2():
    for args in (["validate"], ["nonsense"], ["validate", DENSE, "--frobnicate"]):
        res = run_cli(*args)
        assert res.returncode == 2, (args, res.stderr)
        assert "Traceback" not in res.stderr


def test_debug_shows_traceback():
    res = run_cli("--debug", "validate", DENSE, "--set", "material.kn=-1")
    assert res.returncode != 0 and "Traceback" in res.stderr


# ---------------------------------------------------------------------------------------------
# The analysis options are typer choices: a bad value is typer's "Invalid value", exit 2


@pytest.mark.parametrize(
    ("option", "value", "choices"),
    [
        ("--region", "box", "'circle', 'all'"),
        ("--format", "jpg", "'png', 'pdf', 'svg'"),
        ("--bins", "7", "1, 2, 3, 4, 5, 6, 9, 10, 12, 15, 18, 20, 30, 36, 45, 60"),
    ],
)
@pytest.mark.parametrize("command", ["analyze", "fabric", "qp", "dilatancy"])
def test_analyze_option_choices_are_refused_by_typer(tmp_path, capsys, command, option, value, choices):
    rc = main([command, str(tmp_path / "whatever.h5"), option, value])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"Invalid value for '{option}'" in err and f"'{value}' is not one of {choices}" in err
    assert "Traceback" not in err


def test_analyze_option_choices_accept_what_they_accepted(tmp_path, monkeypatch):
    """Case and a leading dot in --format, any width 180/n in --bins (7.5, 10.0), and the defaults."""
    import simshear.cli as cli

    seen = []
    monkeypatch.setattr(cli, "_analyze", lambda *args: seen.append(args))
    run = str(tmp_path / "r.h5")
    args = ["--format", "PNG", "--format", ".pdf", "--format", "svg", "--bins", "7.5", "--region", "all"]
    assert main(["analyze", run, *args]) == 0
    assert main(["analyze", run, "--bins", "10.0"]) == 0
    assert main(["fabric", run]) == 0
    assert main(["qp", run, "--figures", "none", "-j", "2", "--no-cache"]) == 0
    (_, _, _, _, bins, region, fmt), (*_, bins2, _, _), (*_, bins3, region3, fmt3) = (a[:7] for a in seen[:3])
    assert (bins, region, fmt) == (7.5, "all", ["png", "pdf", "svg"])
    assert bins2 == 10.0 and (bins3, region3, fmt3) == (10.0, "circle", None)
    assert [a[7:] for a in seen] == [("auto", 1, False)] * 3 + [("none", 2, True)]


def test_analyze_option_choices_are_those_of_the_library():
    import typing

    import simshear.cli as cli
    from simshear.analysis import options

    assert typing.get_args(cli.Region) == options.REGIONS
    assert typing.get_args(typing.get_args(cli.FiguresOpt)[0]) == options.FIGURES
    assert cli.FORMAT_CHOICES == options.FORMATS
    assert cli.BIN_CHOICES == options.BIN_CHOICES
    assert all(options.bin_width(180 / n) == 180 / n for n in range(3, 181))
    assert options.bin_width(0.5) is None and options.bin_width(7) is None
