"""The biaxial scene on a tiny seeded specimen: a run end to end, the lateral servo, the stress from
the walls against the whole specimen's average stress, a resume bit for bit, and refused configs.

The tiny config (below) is the tiny simple-shear specimen (60 disks of the paper's radii, 6 cm wide,
radius expansion: the one-dimensional preparations need more disks to bracket the void ratio fast)
compressed to an axial strain of 0.02 at the default 0.05 1/s.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import ROOT, validate_config

from simshear import config as cfgmod
from simshear.driver import Driver
from simshear.errors import Interrupted
from simshear.io.hdf5 import read_checkpoint, read_run, results_digest
from simshear.plan import plan
from simshear.runner import resume, run_config
from simshear.scenes import registry
from simshear.scenes.biaxial import BiaxialTest

TINY = {
    "scene": "biaxial",
    "name": "tiny_biaxial",
    "seed": 3,
    "specimen": {
        "width": 0.06,
        "radii": [0.003, 0.004, 0.005],
        "counts": [30, 20, 10],
        "void_ratio": 0.27,
        "void_ratio_tolerance": 0.01,
        "preparation": "radius_expansion",
    },
    "walls": {"length": 0.09},
    "measurement": {"circle_radius": 0.02},
    "compression": {"target_axial_strain": 0.02},
    "output": {"series_interval": 1.0e-3, "frame_interval": 0.01, "frame_strains": [0.0, 0.01]},
}


def tiny(**overrides) -> cfgmod.BiaxialConfig:
    data = copy.deepcopy(TINY)
    cfgmod.apply_overrides(data, [f"{k}={v}" for k, v in overrides.items()])
    return cfgmod.validate(data)


@pytest.fixture(scope="module")
def tiny_biaxial(tmp_path_factory):
    out = tmp_path_factory.mktemp("biaxial") / "tiny.h5"
    cfg = tiny()
    summary = run_config(cfg, out, quiet=True)
    return cfg, summary, read_run(out), out


def test_the_scene_is_registered_with_the_shear_walls():
    scene = registry.get("biaxial")
    facts = scene.analysis
    assert scene.config is cfgmod.BiaxialConfig and facts.circle and facts.shear
    assert [facts.wall(n) for n in ("bottom", "left", "right", "top")] == [0, 1, 2, 3]
    p = plan(tiny())
    assert p.scene == "biaxial" and p.records == 21 and p.n_particles == 60


def test_a_tiny_run_completes_with_finite_series(tiny_biaxial):
    cfg, summary, run, _ = tiny_biaxial
    assert run.scene == "biaxial" and run.status["state"] == "complete" and summary.scene == "biaxial"
    s = run.series
    eps1 = s["axial_strain"]
    n = len(eps1)
    assert n == 21 and all(len(v) == n for v in s.values())
    for name, v in s.items():
        assert np.all(np.isfinite(v)), name
    # records every series_interval of axial strain, each within one step's strain of its target (the
    # top wall moves at a constant speed, so the strain per step is rate x dt exactly)
    per_step = cfg.compression.axial_strain_rate * run.status["timestep"]
    assert np.max(np.abs(eps1 - np.arange(n) * cfg.output.series_interval)) < 2 * per_step
    assert eps1[-1] == pytest.approx(cfg.compression.target_axial_strain, abs=2 * per_step)
    # shear_strain is the deviatoric strain eps_1 - eps_3, eps_v = eps_1 + eps_3
    assert np.array_equal(s["shear_strain"], eps1 - s["lateral_strain"])
    assert np.array_equal(s["volumetric_strain"], eps1 + s["lateral_strain"])
    labels = [run.frame(k).label for k in range(run.n_frames)]
    assert labels[0] == "eps_a=0" and "eps_a=0.01" in labels


def test_the_lateral_servo_holds_the_confining_stress(tiny_biaxial):
    cfg, _, run, _ = tiny_biaxial
    # each lateral wall's |F_x| / h, held by its servo at 0.5 of the wall's stiffness-based gain per
    # step while the axial stress triples: within 1% of the confining stress (measured 0.25%)
    f = run.series["wall_force"]
    h = run.series["height"]
    sigma_c = cfg.compression.confining_stress
    for k, sign in ((1, -1.0), (2, 1.0)):
        assert np.max(np.abs(sign * f[:, k, 0] / h / sigma_c - 1.0)) < 0.01, k


def test_the_wall_stress_equals_the_whole_specimen_average(tiny_biaxial):
    """In static equilibrium the average stress of all particles (Love-Weber, every contact's force
    times its arm from the particle's centre, over the specimen's area) equals the first moment of the
    wall forces over the same area (the divergence theorem): an identity the scene's `wall_stress`
    record must meet at each frame, up to the unbalanced forces (tolerance 2% of the mean stress)."""
    _, _, run, _ = tiny_biaxial
    t = run.series["time"]
    for k in range(run.n_frames):
        fr = run.frame(k)
        c, pos = fr.contacts, fr.particles["position"]
        normal = c["normal"]
        tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
        force = c["fn"][:, None] * normal + c["ft"][:, None] * tangent  # by i on j
        love = np.zeros((2, 2))
        for a in range(len(c["i"])):
            i, j = c["i"][a], c["j"][a]
            love += np.outer(force[a], c["point"][a] - pos[i])  # particle i receives -F: minus twice
            if j >= 0:
                love -= np.outer(force[a], c["point"][a] - pos[j])
        w = fr.walls
        area = (w[2, 0, 0] - w[1, 0, 0]) * (w[3, 0, 1] - w[0, 0, 1])
        love = 0.5 * (love + love.T) / area  # symmetrised, as the boundary average is
        row = int(np.argmin(np.abs(t - fr.time)))
        boundary = run.series["wall_stress"][row]
        p = 0.5 * np.trace(love)
        assert np.max(np.abs(love - boundary)) < 0.02 * p, (k, love, boundary)


def test_the_stress_ratio_rises_from_one(tiny_biaxial):
    """From the isotropic start (each wall within stress_tolerance of the confining stress) the axial
    stress rises under the constant lateral stress: sigma_1 / sigma_3 from 1 to well above it."""
    cfg, _, run, _ = tiny_biaxial
    ratio = run.series["axial_stress"] / run.series["lateral_stress"]
    assert abs(ratio[0] - 1.0) < 2 * cfg.consolidation.stress_tolerance
    assert ratio[5] > 1.3 and ratio[-1] > 2.0  # measured 1.57 at eps_1 = 0.005, 3.0 at 0.02
    sigma = run.series["stress"]  # the circle's, a few dozen disks: only the trend
    assert sigma[-1, 1, 1] / sigma[-1, 0, 0] > 1.5


def test_the_energy_budget_balances(tiny_biaxial):
    _, _, run, _ = tiny_biaxial
    work = run.series["energy_boundary_work"][-1]
    assert work > 0 and abs(run.series["energy_error"][-1]) < 0.01 * work


def test_interrupted_and_resumed_equals_uninterrupted(tiny_biaxial, tmp_path):
    cfg, _, _, ref = tiny_biaxial
    out = tmp_path / "cut.h5"
    seen = []

    def stop(info):
        if info.get("stage") == "compression":
            seen.append(info)
            if len(seen) == 7:
                driver.request_stop("test interrupt")

    driver = Driver(registry.get("biaxial"), BiaxialTest(cfg), cfg, out, stop)
    with pytest.raises(Interrupted):
        driver.run()
    cut = read_run(out)
    assert cut.status["state"] == "interrupted" and len(cut.series["time"]) == 7
    assert "record" in read_checkpoint(out)["triggers"]
    resume(out, quiet=True)
    assert read_run(out).status["state"] == "complete"
    assert results_digest(out) == results_digest(ref)


@pytest.mark.parametrize(
    ("edit", "sets", "fragments"),
    [
        ({"shear": {"friction": 0.4}}, (), ("shear: unknown key", "compression")),
        ({}, ("shear.side_wall_rate=0.05",), ("shear: unknown key",)),
        ({}, ("compression.axial_strain_rate=-0.05",), ("compression.axial_strain_rate = -0.05",)),
        ({}, ("output.frame_strains=[0.0, 0.5]",), ("output.frame_strains", "target_axial_strain")),
    ],
)
def test_bad_input_exits_2_naming_the_key(tmp_path, edit, sets, fragments):
    res = validate_config(tmp_path, {**copy.deepcopy(TINY), **edit}, *sets)
    assert res.returncode == 2, (res.returncode, res.stderr)
    for f in fragments:
        assert f in res.stderr, (f, res.stderr)
    assert "Traceback" not in res.stderr + res.stdout


def test_the_paper_config_validates():
    cfg = cfgmod.load(ROOT / "configs/biaxial.yaml")
    assert cfg.scene == "biaxial" and cfg.specimen.n_particles == 467
    assert cfg.specimen.preparation == "oedometric" and cfg.specimen.void_ratio == 0.22
    assert cfg.compression.confining_stress == 130e3 and cfg.compression.target_axial_strain == 0.15
