"""The walls' stress and strain (simshear.analysis.boundary), the elastic correction
(simshear.analysis.elastic), strain paths (dilatancy.strain_path) and the gamma = 0 report
(simshear.analysis.initial_state)."""

import math

import numpy as np
import pytest

from simshear.analysis.boundary import boundary_strain_increments, boundary_stress
from simshear.analysis.dilatancy import strain_path
from simshear.analysis.elastic import elastic_increments, voigt_moduli
from simshear.analysis.initial_state import initial_state, initial_state_markdown
from simshear.analysis.tensors import deviator_magnitude, major_direction, mean_stress


def _wall_forces(sigma, width, h, phi):
    """Force received by each wall from a uniform compression-positive stress, integrated from the
    geometry: F = sigma n L with n the outward normal and L the wall's length in the specimen."""
    d = np.array([math.sin(phi), math.cos(phi)])  # side walls' direction, tops moved in +x for phi > 0
    L = h / math.cos(phi)
    n_right = np.array([d[1], -d[0]])  # d rotated by -90 deg: points out of the specimen (+x)
    F = np.zeros((4, 2))
    F[0] = sigma @ np.array([0.0, -1.0]) * width
    F[1] = sigma @ (-n_right) * L
    F[2] = sigma @ n_right * L
    F[3] = sigma @ np.array([0.0, 1.0]) * width
    return F


@pytest.mark.parametrize("phi", [0.0, 0.05, 0.15])
def test_boundary_stress_recovers_a_uniform_stress(phi):
    sigma = np.array([[9.0e4, -2.5e4], [-2.5e4, 1.3e5]])
    w, h = 0.16, 0.155
    F = _wall_forces(sigma, w, h, phi)
    got = boundary_stress(F[None], np.array([h]), w, np.array([phi]))[0]
    np.testing.assert_allclose(got, sigma, rtol=1e-12)
    # the top wall drags the particles in +x, they push it in -x: sigma_xy < 0, major direction > 0
    assert F[3, 0] < 0 and major_direction(got) > 0


def test_boundary_stress_shapes():
    with pytest.raises(ValueError):
        boundary_stress(np.zeros((3, 3, 2)), np.ones(3), 0.16)
    with pytest.raises(ValueError):
        boundary_stress(np.zeros((3, 4, 2)), np.ones(2), 0.16)


def test_boundary_increments_and_strain_path():
    gamma = np.linspace(0, 0.15, 151)
    eps_v = -0.1 * gamma**2
    d = boundary_strain_increments(gamma, eps_v)
    ev, es = strain_path(d)
    np.testing.assert_allclose(ev, eps_v, atol=1e-15)
    np.testing.assert_allclose(es[-1], np.sum(np.hypot(np.diff(gamma), np.diff(eps_v))), rtol=1e-12)
    # pure simple shear: eps_s = gamma, direction +45 deg
    d0 = boundary_strain_increments(gamma, np.zeros_like(gamma))
    np.testing.assert_allclose(strain_path(d0)[1], gamma, atol=1e-15)
    np.testing.assert_allclose(major_direction(d0), math.pi / 4)


def test_voigt_moduli_against_an_affine_contact_sum():
    """K, G from the closed form against the stress of an explicit isotropic set of contacts strained
    affinely (stratified directions: the angular sums are exact to round-off)."""
    kn, kt, z, phi, r, N = 5e7, 3e7, 4.0, 0.8, 0.004, 1000
    Nc = int(z * N / 2)
    A = N * math.pi * r * r / phi
    th = (np.arange(Nc) + 0.37) * math.pi / Nc
    n = np.stack([-np.sin(th), np.cos(th)], axis=1)
    t = np.stack([-n[:, 1], n[:, 0]], axis=1)
    l = 2 * r

    def stress(eps):  # compression positive: eps > 0 shortens the branch vectors
        fn = kn * l * np.einsum("ci,ij,cj->c", n, eps, n)
        ft = kt * l * np.einsum("ci,ij,cj->c", t, eps, n)
        s = (fn[:, None, None] * n[:, :, None] + ft[:, None, None] * t[:, :, None]) * l * n[:, None, :]
        s = s.sum(axis=0) / A
        return 0.5 * (s + s.T)

    K, G = voigt_moduli(kn, kt, z, phi)
    e = 1e-4
    assert mean_stress(stress(np.eye(2) * e / 2)) / e == pytest.approx(K, rel=1e-9)
    shear = np.array([[0.0, e / 2], [e / 2, 0.0]])  # eps_s = 2 q(eps) = e
    assert deviator_magnitude(stress(shear)) / e == pytest.approx(G, rel=1e-9)
    with pytest.raises(ValueError):
        voigt_moduli(kn, kt, z, 1.5)


def test_elastic_increments_invert_an_isotropic_elastic_law():
    rng = np.random.default_rng(2)
    K, G = 2.3e7, 1.8e7
    eps = np.cumsum(rng.normal(0, 1e-4, (40, 2, 2)), axis=0)
    eps = 0.5 * (eps + np.swapaxes(eps, 1, 2))
    ev = eps[:, 0, 0] + eps[:, 1, 1]
    dev = eps - 0.5 * ev[:, None, None] * np.eye(2)
    sigma = 1.3e5 * np.eye(2) + (K * ev)[:, None, None] * np.eye(2) + 2 * G * dev
    np.testing.assert_allclose(elastic_increments(sigma, K, G), np.diff(eps, axis=0), atol=1e-15)


def test_initial_state_reads_the_first_record():
    cols = {
        "shear_strain": np.array([0.0, 0.001]),
        "k0_circle": np.array([0.6, 0.9]),
        "k0_walls": np.array([0.55, 0.9]),
        "theta_a": np.radians([3.0, 20.0]),
        "a": np.array([0.12, 0.2]),
        "void_ratio": np.array([0.22, 0.221]),
    }
    st = initial_state(cols)
    assert st["k0_circle"] == 0.6 and st["k0_walls"] == 0.55 and st["a"] == 0.12
    assert st["theta_a_deg"] == pytest.approx(3.0)
    assert math.isnan(st["coordination_number"])  # missing column
    assert "note" not in st
    cols["shear_strain"] = np.array([0.01, 0.02])
    assert "not 0" in initial_state(cols)["note"]
    md = initial_state_markdown(
        {
            "dense": st,
            "loose (8)": {"void_ratio": {"mean": 0.26, "se": 0.001}, "k0_circle": {"mean": 0.7, "se": None}},
        }
    )
    assert "| at gamma = 0 | dense | loose (8) |" in md
    assert "| void ratio e | 0.2200 | 0.2600 +- 0.0010 |" in md
    assert "| K0 = sigma_xx/sigma_yy, circle | 0.600 | 0.700 |" in md


def _boundary_forces(stress_at, width, h, phi, n_seg=400):
    """Midpoint-rule boundary forces of a stress field sigma(x) (2, 2) on the parallelogram of the
    device (bottom-left corner at 0, side walls turned by phi): points (M, 2), forces received by the
    walls F = sigma n dL (M, 2)."""
    t = np.tan(phi)
    corners = np.array([[0.0, 0.0], [width, 0.0], [width + h * t, h], [h * t, h]])  # counterclockwise
    pts, frc = [], []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        d = (b - a) / n_seg
        n = np.array([d[1], -d[0]]) / np.hypot(*d)  # outward for a counterclockwise polygon
        for k in range(n_seg):
            x = a + (k + 0.5) * d
            pts.append(x)
            frc.append(stress_at(x) @ n * np.hypot(*d))
    return np.array(pts), np.array(frc)


@pytest.mark.parametrize("phi", [0.0, 0.1])
def test_boundary_average_stress_is_the_area_mean(phi):
    """A uniform stress, and a linear field in equilibrium (sigma_xx = s0 + c y, div sigma = 0): the
    first moment of the boundary forces is the area mean of sigma (the midpoint rule is exact for
    these fields, so to round-off)."""
    from simshear.analysis.boundary import boundary_average_stress

    w, h = 0.16, 0.155
    uni = np.array([[9.0e4, -2.5e4], [-2.5e4, 1.3e5]])
    p, f = _boundary_forces(lambda x: uni, w, h, phi)
    np.testing.assert_allclose(boundary_average_stress(p, f, w * h), uni, rtol=1e-9)
    c = 4.0e5  # Pa/m: the side walls push harder near the top
    lin = lambda x: np.array([[1.0e5 + c * x[1], -2.0e4], [-2.0e4, 1.3e5]])  # noqa: E731
    p, f = _boundary_forces(lin, w, h, phi)
    mean = np.array([[1.0e5 + c * h / 2, -2.0e4], [-2.0e4, 1.3e5]])
    np.testing.assert_allclose(boundary_average_stress(p, f, w * h), mean, rtol=1e-9)
