"""Ensemble statistics over realisations (simshear.analysis.ensemble) on synthetic summaries and tables
with known answers, the per-run claims (simshear.analysis.claims), and `simshear analyze` of tiny runs
that differ in seed (an ensemble) and in friction (not averaged)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import ROOT, simshear

from simshear.analysis import ensemble as E
from simshear.analysis.claims import paper_claims


def _summary(x, y, flag, holds, value, vec):
    return {
        "x": x, "nested": {"y": y, "text": "ignored"}, "flag": flag, "vec": vec,
        "at_strains": [{"a": x + 1}, {"a": x + 2}], "file": "ignored.h5",
        "claims": {"c": {"holds": holds, "value": value, "definition": "x > 0"}},
    }  # fmt: skip


def test_mean_and_standard_error_known_values():
    s = E.mean_se([1.0, 2.0, 3.0, 4.0, math.nan])
    sd = math.sqrt(((1.5**2) * 2 + (0.5**2) * 2) / 3)  # ddof = 1
    assert s == {"n": 4, "mean": 2.5, "sd": pytest.approx(sd), "se": pytest.approx(sd / 2)}
    one = E.mean_se([7.0])
    assert one["mean"] == 7.0 and math.isnan(one["sd"]) and math.isnan(one["se"])


def test_ensemble_statistics_of_synthetic_summaries():
    xs = [0.1, 0.2, 0.4, 0.5]
    sums = [
        _summary(0.1, 10.0, True, True, 1.0, [1.0, 2.0]),
        _summary(0.2, None, False, False, -1.0, [3.0, 2.0]),  # a JSON null is a missing number
        _summary(0.4, 30.0, True, None, None, [5.0, 2.0]),  # the claim is undecided in this run
        _summary(0.5, 20.0, True, True, 3.0, [7.0, 2.0]),
    ]
    ens = E.ensemble_statistics(sums, labels=list("abcd"))
    assert ens.n == 4 and ens.labels == list("abcd")
    x = ens.scalar("x")
    assert x["n"] == 4 and x["mean"] == pytest.approx(0.3)
    assert x["se"] == pytest.approx(np.std(xs, ddof=1) / 2, rel=1e-12)
    y = ens.scalar("nested.y")
    assert y["n"] == 3 and y["mean"] == pytest.approx(20.0) and y["se"] == pytest.approx(10 / math.sqrt(3))
    assert ens.scalar("at_strains.1.a")["mean"] == pytest.approx(2.3)
    assert "nested.text" not in ens.scalars and "file" not in ens.scalars
    assert ens.fractions["flag"] == {"n": 4, "fraction": 0.75}
    np.testing.assert_allclose(ens.vectors["vec"]["mean"], [4.0, 2.0])
    np.testing.assert_allclose(ens.vectors["vec"]["se"], [np.std([1, 3, 5, 7], ddof=1) / 2, 0.0])
    c = ens.claims["c"]
    assert (c["holds_in"], c["decided"], c["of"]) == (2, 3, 4)
    assert c["fraction"] == pytest.approx(2 / 3)
    assert c["value_mean"] == pytest.approx(1.0) and c["value_se"] == pytest.approx(2 / math.sqrt(3))
    with pytest.raises(ValueError):
        E.ensemble_statistics([])


def test_standard_error_is_the_scatter_of_the_mean():
    """200 draws of N(mu, sigma): the mean lies within 4 standard errors of mu and the standard error
    is sigma / sqrt(200) within 15% (the sample sd of 200 normal draws scatters by 1/sqrt(400) = 5%)."""
    rng = np.random.default_rng(5)
    mu, sigma = 0.09, 0.02
    vals = mu + sigma * rng.standard_normal(200)
    ens = E.ensemble_statistics([{"g": float(v)} for v in vals])
    s = ens.scalar("g")
    assert abs(s["mean"] - mu) < 4 * s["se"]
    assert s["se"] == pytest.approx(sigma / math.sqrt(200), rel=0.15)


def test_directions_get_the_axial_mean():
    s = E.axial_mean_se([89.0, -89.0, 88.0, -88.0])  # all within 2 deg of the vertical axis at 90
    assert s["mean"] == pytest.approx(90.0) and s["sd"] == pytest.approx(1.58, abs=0.02) and s["R"] > 0.99
    ens = E.ensemble_statistics([{"initial_state": {"theta_a_deg": v}} for v in (89.0, -89.0)])
    assert ens.scalar("initial_state.theta_a_deg")["mean"] == pytest.approx(90.0)
    spread = E.axial_mean_se([0.0, 45.0, 90.0, -45.0])
    assert spread["R"] == pytest.approx(0.0, abs=1e-12)  # isotropic: the mean direction means nothing


def test_ensemble_curves_on_a_common_grid():
    """Runs with different record spacings and end strains: y_k = c_k gamma + d_k interpolates exactly,
    so the mean curve and its standard error are known in closed form on the common grid."""
    c, d = np.array([1.0, 2.0, 4.0]), np.array([0.0, 0.1, -0.1])
    ends = [0.15, 0.12, 0.149]
    tables = []
    for k in range(3):
        g = np.linspace(0, ends[k], 100 + 37 * k)
        tables.append(
            {"shear_strain": g, "stress_ratio": c[k] * g + d[k], "a": np.where(g < 0.05, np.nan, g)}
        )
    grid, curves = E.ensemble_curves(tables, ("stress_ratio", "a", "missing"))
    assert (
        grid[0] == 0.0
        and grid[-1] <= 0.12 + 1e-12
        and grid[-1] > 0.12 - np.diff(tables[0]["shear_strain"])[0]
    )
    Y = c[:, None] * grid + d[:, None]
    np.testing.assert_allclose(curves["stress_ratio"]["mean"], Y.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(curves["stress_ratio"]["se"], Y.std(axis=0, ddof=1) / math.sqrt(3), atol=1e-12)
    assert "missing" not in curves
    # a column known only for gamma >= 0.05 is held constant before its first finite sample
    np.testing.assert_allclose(curves["a"]["mean"][grid >= 0.05], grid[grid >= 0.05], atol=1e-12)


def test_grouping_by_config_without_seed_and_name(tmp_path):
    base = {"name": "d", "seed": 1, "shear": {"friction": 0.4}, "numerics": {"threads": 1}}
    seed2 = {**base, "seed": 2, "name": "d2", "numerics": {"threads": 2}}
    other = {**base, "seed": 3, "shear": {"friction": 0.3}}
    groups, notes = E.group_realisations([base, seed2, other, base])
    assert groups == [[0, 1, 3], [2]]
    assert len(notes) == 1 and "shear.friction: 0.4 vs 0.3" in notes[0]
    ens = E.ensemble_statistics(
        [{"x": 1.0, "claims": {"c": {"holds": True, "value": 1.0, "definition": "d"}}}, {"x": math.nan}],
        [{"shear_strain": np.linspace(0, 0.1, 11), "stress_ratio": np.ones(11)}] * 2,
    )
    paths = E.write_ensemble(ens, tmp_path)
    assert [p.name for p in paths] == ["ensemble.json", "ensemble.csv", "ensemble.md", "ensemble_curves.csv"]
    assert "| c | 1/1 | [0.02, 1.00] | undecided | 1 | d |" in paths[2].read_text()  # CP(1, 1) = (0.0250, 1)
    doc = json.loads(paths[0].read_text())  # NaN written as null: valid JSON
    assert doc["realisations"] == 2 and doc["claims"]["c"]["holds_in"] == 1
    assert "x,1,1.0,," in paths[1].read_text()
    assert paths[3].read_text().splitlines()[0] == "shear_strain,stress_ratio_mean,stress_ratio_se"


def test_group_labels():
    from simshear.analysis.report import group_label

    assert group_label(["tiny", "tiny"], 1) == "tiny"
    assert group_label(["dense_1", "dense_2", "dense_10"], 1) == "dense"
    assert group_label(["a", "b"], 2) == "group2"


def test_claims_on_a_synthetic_run():
    g = np.linspace(0, 0.15, 151)
    ts = np.radians(45 * (1 - np.exp(-g / 0.01)))
    cols = {
        "shear_strain": g,
        "theta_sigma": ts,
        "theta_a": np.where(g < 0.005, 1.0, ts - np.radians(5.0)),  # the fabric 5 deg behind the stress
        "a": np.where(g < 0.005, 0.0, 0.2),  # an isotropic start: its direction gets no weight
        "stress_ratio": np.full(g.size, 0.3),
        "theta_strain_rate_window": ts + np.radians(10.0),  # the strain rate 10 deg ahead
        "volumetric_strain": -0.1 * g,
    }
    summary = {
        "mae_eq14": 0.01, "mae_eq16": 0.02,
        "peaks": {"stress_ratio": {"found": True, "first_x": 0.085}},
        "dilatancy": {"default": "circle_plastic", "variants": {
            "circle_plastic": {"mae_eq21": 0.05, "mae_eq22": 0.04, "mean_eq21_minus_eq22": 0.01},
            "boundary_total": {"mae_eq21": 0.03, "mae_eq22": 0.04, "mean_eq21_minus_eq22": 0.0},
        }},
    }  # fmt: skip
    c = paper_claims(cols, summary)
    assert c["eq14_closer_than_eq16"]["holds"] and c["eq14_closer_than_eq16"]["value"] == pytest.approx(0.01)
    assert c["eq21_closer_than_eq22"]["holds"] is False and c["eq21_closer_than_eq22_boundary_total"]["holds"]
    assert c["eq21_less_dilatant_than_eq22"]["holds"]
    assert (
        c["fabric_lags_stress"]["value"] == pytest.approx(5.0)
        and c["fabric_lags_stress"]["upper_strain"] == 0.085
    )
    assert c["stress_lags_strain_rate"]["value"] == pytest.approx(10.0)
    assert c["dilates"]["holds"] and c["dilates"]["value"] == pytest.approx(0.015)
    assert c["peak_near_0.09"]["holds"] and c["peak_near_0.09"]["value"] == 0.085
    summary["peaks"]["stress_ratio"] = {"found": False}
    assert paper_claims(cols, summary)["peak_near_0.09"]["holds"] is False


# ---------------------------------------------------------------------------------------------
# simshear analyze of real (tiny) runs


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("ens")
    runs = {"s3": ["--set", "seed=3"], "s4": ["--set", "seed=4"], "mu": ["--set", "shear.friction=0.3"]}
    for name, extra in runs.items():
        res = simshear("run", ROOT / "configs/tiny.yaml", "-o", d / f"{name}.h5", "--quiet", *extra)
        assert res.returncode == 0, res.stderr
    return d


def test_analyze_realisations_adds_an_ensemble(tiny_runs, tmp_path):
    out = tmp_path / "o"
    r = simshear("analyze", *(tiny_runs / f"{n}.h5" for n in ("s3", "s4", "mu")), "-o", out)
    assert r.returncode == 0, r.stderr
    assert "ensemble tiny: 2 realisations (tiny, tiny-2)" in r.stdout
    assert "differ from runs tiny, tiny-2 in more than seed and name (shear.friction: 0.4 vs 0.3)" in r.stdout
    s = json.loads((out / "summary.json").read_text())
    ens = s["ensemble"]
    assert ens["realisations"] == 2 and ens["runs"] == ["tiny", "tiny-2"]
    # the ensemble statistics are those of the two runs' own summaries
    vals = [s["runs"][lab]["max_stress_ratio"] for lab in ("tiny", "tiny-2")]
    st = ens["scalars"]["max_stress_ratio"]
    assert st["mean"] == pytest.approx(np.mean(vals)) and st["se"] == pytest.approx(
        np.std(vals, ddof=1) / math.sqrt(2)
    )
    assert set(ens["claims"]) >= {"eq14_closer_than_eq16", "eq21_closer_than_eq22", "fabric_lags_stress",
                                  "stress_lags_strain_rate", "dilates", "peak_near_0.09"}  # fmt: skip
    # every finding has its interval and verdict; the property has none; tiny's target (e 0.27) is loose
    for name, c in ens["claims"].items():
        assert c["verdict"] in ("reproduced", "not reproduced", "undecided", "property"), name
        assert len(c["interval"]) == 2 and c["interval"][0] <= c["fraction"] <= c["interval"][1], name
    assert ens["claims"]["eq21_less_dilatant_than_eq22"]["verdict"] == "property"
    assert ens["claims"]["dilates"]["paper"] is False
    assert "ci_lo" in ens["scalars"]["max_stress_ratio"]
    assert "95% Clopper-Pearson interval" in r.stdout
    assert 0.1 < ens["scalars"]["initial_state.void_ratio_circle"]["mean"] < 0.4
    for name in ("fig04_stress_strain", "fig05_principal_directions", "fig10_anisotropy", "fig11_directions",
                 "fig12_stress_fabric", "fig13_stress_dilatancy", "fig13b_dilatancy_error_vs_M"):  # fmt: skip
        assert (out / "ensemble" / f"{name}.png").stat().st_size > 1000, name
    assert (out / "ensemble.csv").exists() and (out / "ensemble_curves.csv").exists()
    md = (out / "initial_state.md").read_text()
    assert "| at gamma = 0 | tiny | tiny-2 | tiny-3 | tiny, 2 runs |" in md
    # every run's own summary has its gamma = 0 state, its peaks and its claims
    for lab in ("tiny", "tiny-2", "tiny-3"):
        run = s["runs"][lab]
        assert 0.0 < run["initial_state"]["k0_walls"] < 2.0 and run["initial_state"]["shear_strain"] == 0.0
        assert run["peaks"]["stress_ratio"]["max_y"] == run["max_stress_ratio"]
        assert set(run["dilatancy"]["variants"]) == {"circle_total", "circle_plastic", "boundary_total",
                                                     "boundary_plastic"}  # fmt: skip


def test_identical_directions_have_zero_spread_however_many():
    """Issue 24 case 2: the mean of ten or more equal unit vectors can exceed 1 by an ulp (R = 1 +
    2e-16 at -87.9309 deg over 10): the axial sd is 0 there, not the square root of a negative log."""
    for n in (2, 10, 11, 20, 100):
        for angle in (-87.9309, -12.345, 0.0, 33.3, 89.9):
            r = E.axial_mean_se([angle] * n)
            assert r["n"] == n and math.isclose(r["mean"], angle, abs_tol=1e-9)
            assert 0.0 <= r["sd"] < 1e-5 and 0.0 <= r["se"] < 1e-5, (n, angle, r)
