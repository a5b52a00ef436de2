"""Rolling resistance in the paper's dense test (slow: two runs of about 30 s each on one core).

Seed 1 of configs/oda_dense.yaml without rolling resistance and with `material.rolling.friction: 0.1`
(stiffness factor 2), on the same specimen (the preparation and consolidation run without it). What is
checked, with the reason for each bound (the ensemble is seeds 1-8, `scripts/rolling_study.py`, README
"Rolling resistance"):
- the specimen at gamma = 0 is the same (void ratio and wall forces identical): rolling resistance acts
  from the shear on;
- the largest q/p of the circle rises by more than 0.05 (measured +0.080 to +0.117 over seeds 1-8,
  +0.100 for seed 1), and so does the first peak of the top wall's tau/sigma by more than 0.01
  (+0.030 to +0.164; +0.030 for seed 1);
- the servo holds 130 kPa within 1% and the energy budget of the shear, with the rolling term, closes to
  1e-3 of the boundary work (measured 1.6e-5 +- 0.3e-5 over the 8 seeds), the same bounds as
  tests/validation/test_oda.py;
- rolling dissipates a good part of the interparticle dissipation (38 +- 2% over the seeds; above 20%).
The larger dilation with rolling resistance is an ensemble statement (7 of 8 seeds; seed 1 is the
exception, +0.07% less), not asserted here.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from simshear import config as cfgmod
from simshear.analysis.report import analyze_run
from simshear.io.hdf5 import read_run
from simshear.scenes.simple_shear import SimpleShear

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    out = {}
    for mu in (0.0, 0.1):
        path = tmp_path_factory.mktemp("rolling") / f"mu{mu}.h5"
        over = ["seed=1"] + ([f"material.rolling.friction={mu}"] if mu > 0 else [])
        SimpleShear(cfgmod.load(ROOT / "configs/oda_dense.yaml", over), path).run()
        out[mu] = (read_run(path), analyze_run(path).summary)
    return out


def test_same_specimen_then_stronger_with_rolling_resistance(pair):
    (r0, s0), (r1, s1) = pair[0.0], pair[0.1]
    assert r0.status["consolidation_void_ratio"] == r1.status["consolidation_void_ratio"]
    assert np.array_equal(r0.series["wall_force"][0], r1.series["wall_force"][0])
    assert s1["max_stress_ratio"] > s0["max_stress_ratio"] + 0.05
    assert s1["first_peak_boundary_stress_ratio"] > s0["first_peak_boundary_stress_ratio"] + 0.01


def test_servo_energy_and_rolling_dissipation(pair):
    run, _ = pair[0.1]
    assert run.status["state"] == "complete" and run.config.material.rolling.friction == 0.1
    s = run.series
    assert np.max(np.abs(s["top_normal_stress"] / 130e3 - 1.0)) < 0.01
    work = s["energy_boundary_work"][-1]
    assert work > 0 and abs(s["energy_error"][-1]) < 1e-3 * work
    assert s["energy_rolling"][-1] > 0.2 * (s["energy_rolling"][-1] + s["energy_friction"][-1])
    assert "energy_rolling" not in pair[0.0][0].series  # the model without it records no such term
