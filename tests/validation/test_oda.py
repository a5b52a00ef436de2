"""The paper's dense and loose tests end to end (slow: about a minute each on 2 cores).

What is checked, with the reason for each bound:
- the void ratio after consolidation is within the configured 0.005 of the target (issue requirement);
- the servo holds the top-wall normal stress within 1% of 130 kPa throughout the shear of the dense test
  (requirement; measured 0.11-0.85% over seeds 1-8); in the loose test it spikes higher in some
  realisations (0.22-2.14% over seeds 1-8 of the core before issue 11, 1.56% for seed 1 after it), so
  the loose bound is 2.5%;
- the energy budget of the shear stage closes to 0.1% of the boundary work (the leapfrog budget is exact
  up to O(dt^2) terms; measured ~5e-5 on this test, so 1e-3 leaves margin for other seeds and machines);
- the dense specimen dilates clearly by the end (Fig 4 of the paper); the loose one ends denser than the
  dense one (it dilates less or contracts). The slight initial contraction of Fig 4 is an ensemble
  statement, not asserted on one run: volumetric strain above 0 before gamma 0.02 in 7 of 8 dense
  realisations (2e-5 to 6e-4; none for seed 3 of the old core and seed 1 of the new one);
- both start from the one-dimensional (oedometric) preparation's K0 state: sigma_xx / sigma_yy from the
  walls at gamma = 0 below 0.9 (measured 0.75-0.80 dense, 0.60-0.70 loose over seeds 1-4; a specimen
  jammed isotropically by radius expansion gives 0.9 +- 0.2).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from simshear import config as cfgmod
from simshear.analysis.boundary import boundary_stress
from simshear.io.hdf5 import read_run
from simshear.scenes.simple_shear import SimpleShear

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = {}
    for name in ("dense", "loose"):
        path = tmp_path_factory.mktemp(name) / f"{name}.h5"
        SimpleShear(cfgmod.load(ROOT / f"configs/oda_{name}.yaml"), path).run()
        out[name] = read_run(path)
    return out


@pytest.mark.parametrize("name", ["dense", "loose"])
def test_consolidation_servo_and_energy(runs, name):
    run = runs[name]
    cfg = run.config
    assert run.status["state"] == "complete"
    assert abs(run.status["consolidation_void_ratio"] - cfg.specimen.void_ratio) <= 0.005
    sigma = run.series["top_normal_stress"]
    assert np.max(np.abs(sigma / 130e3 - 1.0)) < (0.01 if name == "dense" else 0.025)
    work = run.series["energy_boundary_work"][-1]
    assert work > 0 and abs(run.series["energy_error"][-1]) < 1e-3 * work
    assert run.series["shear_strain"][-1] == pytest.approx(0.15, abs=1e-5)


def test_dense_contracts_then_dilates_and_loose_dilates_less(runs):
    g = runs["dense"].series["shear_strain"]
    ev = runs["dense"].series["volumetric_strain"]
    assert g[-1] > 0.1 and ev[-1] < -0.005  # clear dilation (compression positive)
    assert runs["loose"].series["volumetric_strain"][-1] > ev[-1] + 0.005


@pytest.mark.parametrize("name", ["dense", "loose"])
def test_specimens_start_in_a_k0_state(runs, name):
    s = runs[name].series
    sigma = boundary_stress(s["wall_force"][:1], s["height"][:1], runs[name].config.specimen.width)[0]
    assert runs[name].config.specimen.preparation == "oedometric"
    assert sigma[0, 0] / sigma[1, 1] < 0.9
