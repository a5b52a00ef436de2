"""The top-level Python API (`simshear.load_config`, `run`, `open_run`, `analyze`) against the command
line it stands beside: the same configs, the same series.csv numbers, the same summary; the progress
displays; and the tutorial notebook, executed."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import conftest
import numpy as np
import pytest

import simshear
from simshear.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "configs" / "tiny.yaml"


def test_import_is_light_and_names_load_on_use():
    code = "import sys, simshear; assert 'numpy' not in sys.modules and 'simshear.api' not in sys.modules; simshear.load_config; assert 'simshear.api' in sys.modules"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert set(simshear.__all__) <= set(dir(simshear))
    with pytest.raises(AttributeError):
        simshear.no_such_name  # noqa: B018


def test_load_config_overrides_as_dict_list_and_keywords():
    cfg = simshear.load_config(
        TINY,
        {"shear.friction": 0.3, "specimen.counts": (30, 20, 12)},
        seed=7,
        output__frame_strains=[0.0, 0.03],
    )
    assert (cfg.shear.friction, cfg.specimen.counts, cfg.seed, cfg.output.frame_strains) == (
        0.3,
        [30, 20, 12],
        7,
        [0.0, 0.03],
    )
    assert simshear.load_config(TINY, ["shear.friction=0.3"]).shear.friction == 0.3
    again = simshear.load_config(cfg, numerics__threads=2)  # a config, changed
    assert again.numerics.threads == 2 and again.seed == 7
    data = cfg.model_dump(mode="json")
    assert simshear.load_config(data) == cfg  # a mapping
    assert (
        simshear.load_config(TINY, {"numerics.timestep_factor": np.float64(0.5)}).numerics.timestep_factor
        == 0.5
    )


def test_load_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="shear.frictoin"):
        simshear.load_config(TINY, shear__frictoin=0.3)
    with pytest.raises(ConfigError, match="shear.friction"):
        simshear.load_config(TINY, {"shear.friction": "high"})
    with pytest.raises(ConfigError, match="a dict"):
        simshear.load_config(TINY, "shear.friction=0.3")


@pytest.fixture(scope="module")
def api_run(tmp_path_factory):
    """The tiny config run through the API, and the command line's analysis of the same file."""
    d = tmp_path_factory.mktemp("api")
    out = d / "tiny.h5"
    result = simshear.run(simshear.load_config(TINY), out, progress="off")
    cli = d / "cli"
    assert conftest.simshear("analyze", out, "-o", cli).returncode == 0
    return result, out, cli


def test_run_returns_the_summary_of_the_command_line(api_run):
    result, out, _ = api_run
    assert result.out == out and result.steps > 0 and out.is_file()
    assert result.line().startswith(f"{out}: simple_shear, ")


def test_run_digest_equals_the_command_lines_run(api_run, tiny_run):
    from simshear.io.hdf5 import results_digest

    assert results_digest(api_run[1])["all"] == results_digest(tiny_run)["all"]


def test_series_frame_is_series_csv(api_run):
    _, out, cli = api_run
    df = simshear.open_run(out).series_frame()
    with open(cli / "series.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert list(df.columns) == rows[0]
    for j, name in enumerate(rows[0]):
        csv_col = np.array([float(r[j]) if r[j] else math.nan for r in rows[1:]])
        np.testing.assert_array_equal(np.asarray(df[name], float), csv_col, err_msg=name)  # repr: exact
    assert df["theta_sigma"].abs().max() > 1.0  # degrees, not radians


def test_dataset_has_the_strain_as_coordinate_and_tensors(api_run):
    _, out, _ = api_run
    rf = simshear.open_run(out)
    ds = rf.dataset()
    df = rf.series_frame()
    np.testing.assert_array_equal(ds["shear_strain"].values, df["shear_strain"].values)
    np.testing.assert_array_equal(ds["stress_ratio"].values, df["stress_ratio"].values)
    assert ds["theta_sigma"].attrs["units"] == "deg" and ds["stress"].dims == ("record", "i", "j")
    np.testing.assert_array_equal(ds["stress"].values, rf.run.series["stress"])
    by_strain = ds.swap_dims(record="shear_strain")
    assert (
        float(by_strain["stress_ratio"].sel(shear_strain=0.0, method="nearest")) == df["stress_ratio"].iloc[0]
    )
    assert rf.frame(-1).step == rf.frame(rf.n_frames - 1).step and rf.status["state"] == "complete"
    with pytest.raises(IndexError):
        rf.frame(rf.n_frames)


def test_analyze_gives_the_command_lines_summary_and_figures(api_run):
    from matplotlib.figure import Figure

    _, out, cli = api_run
    a = simshear.analyze(out)
    cli_summary = json.loads((cli / "summary.json").read_text())
    ours = a.summary.to_dict()
    ours.pop("output", None)
    cli_summary.pop("output", None)
    assert json.loads(json.dumps(ours)) == cli_summary
    assert a.summary.first_peak_stress_ratio == cli_summary["first_peak_stress_ratio"]
    assert a.summary.flat()["critical_state.M"] == cli_summary["critical_state"]["M"]
    figs = a.figures()
    assert "fig04_stress_strain" in figs and "fig13_stress_dilatancy" in figs
    assert all(isinstance(f, Figure) and f.axes for f in figs.values())
    with pytest.raises(AttributeError, match="keys"):
        a.summary.no_such_key  # noqa: B018


def test_analyze_an_ensemble_averages_realisations(tmp_path):
    paths = []
    for seed in (3, 4):
        p = tmp_path / f"s{seed}.h5"
        simshear.run(simshear.load_config(TINY, seed=seed, name=f"tiny_{seed}"), p, progress="off")
        paths.append(p)
    a = simshear.analyze(paths)
    assert len(a.ensembles) == 1 and a.ensembles[0][1].n == 2
    s = a.summary
    assert s.realisations == 2 and "scalars" in s
    firsts = [a.run_summary(k).first_peak_stress_ratio for k in range(2)]
    mean = s["scalars"]["first_peak_stress_ratio"]["mean"]
    if all(math.isfinite(x) for x in firsts):
        assert mean == pytest.approx(np.mean(firsts), rel=1e-12)
    figs = a.figures()
    assert "fig04_stress_strain" in figs and set(a.figures(run=1)) >= {"fig04_stress_strain"}
    written = a.write(tmp_path / "analysis")
    assert (tmp_path / "analysis" / "ensemble.json").is_file() and written.files


class _Pipe(io.StringIO):
    def isatty(self):
        return False


def test_progress_lines_where_output_is_not_a_terminal():
    from simshear import progress as pg

    stream = _Pipe()
    display = pg.display("auto", interval=0.0, stream=stream)
    assert isinstance(display, pg.Lines)
    with display as d:
        d({"stage": "consolidation (trial 1)", "stress": 120e3, "ubf": 1e-2, "step": 10})
        d({"stage": "shear", "gamma": 0.01, "target": 0.05, "stress_ratio": 0.3, "step": 100})
        d({"stage": "shear", "gamma": 0.05, "target": 0.05, "stress_ratio": 0.31, "step": 200})
    lines = stream.getvalue().splitlines()
    assert len(lines) == 4  # three updates (interval 0) and the end
    assert "consolidation (trial 1)" in lines[0] and "120.0 kPa" in lines[0]
    assert "shear:  20.0%" in lines[1] and "gamma 0.0100" in lines[1] and "q/p 0.300" in lines[1]
    assert "shear: 100.0%" in lines[-1]


def test_progress_lines_are_periodic():
    from simshear import progress as pg

    stream = _Pipe()
    with pg.Lines(interval=3600.0, stream=stream) as d:
        for k in range(50):
            d({"stage": "shear", "gamma": k / 1000, "target": 0.05, "stress_ratio": 0.3, "step": k})
    assert len(stream.getvalue().splitlines()) == 2  # the stage's start and the end, nothing between


def test_progress_modes():
    from simshear import progress as pg
    from simshear.errors import UsageError

    assert isinstance(pg.display(False), pg.Off) and type(pg.display("off")) is pg.Off
    assert isinstance(pg.display("lines"), pg.Lines)
    with pytest.raises(UsageError, match="allowed"):
        pg.display("fancy")
    assert not pg.in_jupyter()


@pytest.mark.slow
def test_the_tutorial_notebook_runs_and_shows_the_command_lines_numbers(tmp_path, tiny_run):
    nbformat = pytest.importorskip("nbformat", reason="the docs extra (make install)")
    nbclient = pytest.importorskip("nbclient", reason="the docs extra (make install)")
    pytest.importorskip("ipykernel", reason="the docs extra (make install)")
    nb = nbformat.read(ROOT / "docs" / "tutorials" / "simshear.ipynb", as_version=4)
    os.environ["SIMSHEAR_NOTEBOOK_OUT"] = str(tmp_path)
    try:
        client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                         resources={"metadata": {"path": str(ROOT / "docs" / "tutorials")}})  # fmt: skip
        client.execute()
    finally:
        os.environ.pop("SIMSHEAR_NOTEBOOK_OUT", None)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    text = "\n".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "numbers compared, 0 differ" in text
    # the run's numbers printed by the notebook are those of the command line's run of the same config
    start = text.index('{\n "first_peak_stress_ratio"')
    printed = json.loads(text[start : text.index("}", start) + 1])
    cli = tmp_path / "cli_check"
    assert conftest.simshear("analyze", tiny_run, "-o", cli).returncode == 0
    summary = json.loads((cli / "summary.json").read_text())
    assert printed["first_peak_stress_ratio"] == summary["first_peak_stress_ratio"]
    assert printed["critical_state.M"] == summary["critical_state"]["M"]
    assert printed["void_ratio_at_gamma_0"] == summary["initial_state"]["void_ratio"]
    # the progress display updated in place (Jupyter), and the figure was shown as an image
    kinds = {o.get("output_type") for o in outputs}
    assert "display_data" in kinds
    assert any("image/png" in o.get("data", {}) for o in outputs)
