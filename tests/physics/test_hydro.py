"""Per-link hydrodynamics against closed forms (thesis eq. 2.51, 2.58-2.60, 2.66-2.71)."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from seasnake.physics.hydro import (
    LinkHydro,
    added_mass_matrix,
    axial_drag,
    cross_force,
    crossflow_drag,
    gauss_legendre_strips,
    move_to_centre,
    restoring_wrench,
    thesis_eq260_end_frame,
    twist_transform,
)
from seasnake.robot import eely500

RHO = 1025.0
PROFILES = ("physical", "thesis_eq260")
vec6 = st.lists(st.floats(-5, 5, allow_nan=False), min_size=6, max_size=6).map(np.array)


def _link_wrench(h: LinkHydro, i: int, nu: np.ndarray) -> np.ndarray:
    """(6,) damping wrench of link i at relative velocity nu (6,), link-centre frame."""
    nu_all = np.zeros((h.D_L.shape[0], 6))
    nu_all[i] = nu
    f = -h.D_L[i] @ nu
    f += crossflow_drag(nu_all, h.strip_x, h.strip_w, h.drag_coeff)[i]
    f += axial_drag(nu_all, h.axial_coeff)[i]
    return f


def test_link2_added_mass_matches_spec():
    """SPEC.md's worked example for link 2 (l = 1.185 m), eq. 2.51."""
    h = LinkHydro.from_spec(eely500())
    np.testing.assert_allclose(np.diag(h.M_A[1]), [4.68, 38.16, 38.16, 0.0, 4.466, 4.466], atol=0.01)


def test_physical_profile_coefficients_match_spec():
    """SPEC.md's table of the physical profile: broadside 1/2 rho C_D D l_h, X_uu, K_p, Y_v."""
    h = LinkHydro.from_spec(eely500(), "physical")
    assert h.profile == "physical"
    np.testing.assert_allclose(h.drag_coeff * h.strip_w.sum(axis=1), [71.8, 165.9, 194.0, 165.9, 99.6], atol=0.06)
    np.testing.assert_allclose(h.strip_w.sum(axis=1), [0.637, 1.471, 1.721, 1.471, 0.883], atol=1e-12)
    np.testing.assert_allclose(h.axial_coeff, [8.9, 12.1, 12.5, 12.1, 9.2], atol=0.06)
    np.testing.assert_allclose(h.D_L[:, 3, 3], [0.27, 0.66, 0.79, 0.66, 0.41], atol=0.006)
    np.testing.assert_allclose(h.D_L[:, 1, 1], [3.6, 8.3, 9.7, 8.3, 5.0], atol=0.06)
    l_h = h.strip_w.sum(axis=1)
    np.testing.assert_allclose(h.D_L[:, 5, 5], h.D_L[:, 1, 1] * l_h**2 / 12, rtol=1e-12)
    assert np.allclose(h.D_L - np.stack([np.diag(np.diag(d)) for d in h.D_L]), 0.0)  # no couplings
    assert np.all(h.D_L[:, 0, 0] == 0.0)  # axial drag is quadratic only
    # about 13.7 N for the whole straight robot at 0.5 m/s
    assert abs(h.axial_coeff.sum() * 0.25 - 13.7) < 0.05


def test_thesis_profile_is_eq260_as_printed_moved_to_the_centre():
    """Link 2: the printed diagonal (114, 1144, 1144, 2.3, 536, 536) and l/2 couplings belong
    to the link-end frame; at the centre the couplings vanish and l^2/3 becomes l^2/12."""
    spec = eely500()
    l = spec.geometry.link_lengths_m[1]
    D_end = thesis_eq260_end_frame(RHO, 0.1, l, 0.3, 1.0, 0.1, 0.2)
    np.testing.assert_allclose(np.diag(D_end), [114.5, 1144.8, 1144.8, 2.29, 535.9, 535.9], atol=0.2)
    assert np.isclose(D_end[1, 5], 1144.8 * l / 2, atol=0.2) and np.isclose(D_end[2, 4], -1144.8 * l / 2, atol=0.2)
    h = LinkHydro.from_spec(spec, "thesis_eq260")
    np.testing.assert_allclose(h.D_L[1], move_to_centre(D_end, l), rtol=1e-12)
    np.testing.assert_allclose(np.diag(h.D_L[1]), [114.5, 1144.8, 1144.8, 2.29, 1144.8 * l**2 / 12, 1144.8 * l**2 / 12], atol=0.2)
    assert np.allclose(h.D_L[1] - np.diag(np.diag(h.D_L[1])), 0.0, atol=1e-9)
    assert np.all(h.axial_coeff == 0.0)
    np.testing.assert_allclose(h.strip_w.sum(axis=1), spec.geometry.link_lengths_m, rtol=1e-12)


def test_end_frame_damping_moved_by_power_preserving_transform():
    """Ad^T D Ad gives the same dissipated power for the same motion seen at either frame,
    and a pure sway velocity at the centre meets the end-frame matrix as v - r l/2."""
    l = 1.435
    D_end = thesis_eq260_end_frame(RHO, 0.1, l, 0.3, 1.0, 0.1, 0.2)
    Ad = twist_transform(np.array([-l / 2, 0.0, 0.0]))
    rng = np.random.default_rng(3)
    for _ in range(5):
        nu_c = rng.normal(size=6)
        nu_e = Ad @ nu_c
        assert np.isclose(nu_c @ move_to_centre(D_end, l) @ nu_c, nu_e @ D_end @ nu_e, rtol=1e-12)
    assert np.allclose(Ad @ np.array([0, 0, 0, 0, 0, 1.0]), [0, -l / 2, 0, 0, 0, 1.0])


def test_added_mass_and_damping_are_symmetric_positive():
    M = added_mass_matrix(RHO, 0.1, 1.4, 50.0, 0.1)
    assert np.allclose(M, M.T) and np.all(np.linalg.eigvalsh(M) >= 0)
    D = thesis_eq260_end_frame(RHO, 0.1, 1.4, 0.3, 1.0, 0.1, 0.2)
    assert np.allclose(D, D.T) and np.all(np.linalg.eigvalsh(D) > 0)
    for profile in PROFILES:
        for D in LinkHydro.from_spec(eely500(), profile).D_L:
            assert np.allclose(D, D.T) and np.all(np.linalg.eigvalsh(D) >= -1e-12)


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("link", range(5))
def test_pure_sway_and_heave_give_no_moment_about_the_centre(profile, link):
    """Couplings centred: sway gives no yaw moment, heave no pitch moment, in both profiles."""
    h = LinkHydro.from_spec(eely500(), profile)
    for v in (0.05, 0.3, -0.7):
        f = _link_wrench(h, link, np.array([0.0, v, 0.0, 0.0, 0.0, 0.0]))
        assert abs(f[5]) <= 1e-9 * abs(f[1]) and abs(f[1]) > 0
        f = _link_wrench(h, link, np.array([0.0, 0.0, v, 0.0, 0.0, 0.0]))
        assert abs(f[4]) <= 1e-9 * abs(f[2]) and abs(f[2]) > 0


@pytest.mark.parametrize("radius", [0.10, 0.20])
def test_physical_crossflow_drag_against_the_cylinder_closed_forms(radius):
    """Profile physical, link 3 (l_h = 1.721 m): pure sway gives rho/2 C_D D l_h v|v| and pure
    yaw N = rho C_D r |r| r l_h^4 / 32 (the linear low-speed term removed), within 1%; with
    the radius doubled both double (D = 2 r)."""
    spec = eely500()
    spec = spec.with_changes(geometry=replace(spec.geometry, radius_m=radius))
    h = LinkHydro.from_spec(spec, "physical")
    cd, l_h = 1.1, 1.721
    h_quad = replace(h, D_L=np.zeros_like(h.D_L))
    v = 0.4
    f = _link_wrench(h_quad, 2, np.array([0.0, v, 0.0, 0.0, 0.0, 0.0]))
    expected = -0.5 * RHO * cd * (2 * radius) * l_h * v * abs(v)
    assert abs(f[1] / expected - 1) < 0.01
    rate = 0.3
    f = _link_wrench(h_quad, 2, np.array([0.0, 0.0, 0.0, 0.0, 0.0, rate]))
    expected_N = -RHO * cd * radius * abs(rate) * rate * l_h**4 / 32
    assert abs(f[5] / expected_N - 1) < 0.01 and abs(f[1]) < 1e-9
    # with the linear term: at 0.05 m/s it adds exactly as much again as the quadratic drag
    f_lin = _link_wrench(h, 2, np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0]))
    assert np.isclose(f_lin[1], 2 * -0.5 * RHO * cd * 2 * radius * l_h * 0.05**2, rtol=1e-9)


def test_physical_crossflow_force_scales_with_radius():
    spec = eely500()
    big = spec.with_changes(geometry=replace(spec.geometry, radius_m=0.2))
    nu = np.array([0.0, 0.3, -0.1, 0.0, 0.0, 0.0])
    f1 = _link_wrench(replace(LinkHydro.from_spec(spec), D_L=np.zeros((5, 6, 6))), 1, nu)
    f2 = _link_wrench(replace(LinkHydro.from_spec(big), D_L=np.zeros((5, 6, 6))), 1, nu)
    np.testing.assert_allclose(f2[1:3], 2 * f1[1:3], rtol=1e-12)


def test_axial_drag_is_quadratic_along_the_axis():
    h = LinkHydro.from_spec(eely500(), "physical")
    for u in (0.1, 0.5, -0.5):
        f = _link_wrench(h, 1, np.array([u, 0.0, 0.0, 0.0, 0.0, 0.0]))
        assert np.isclose(f[0], -h.axial_coeff[1] * abs(u) * u, rtol=1e-12)
        assert np.allclose(f[1:], 0.0)


@settings(max_examples=50, deadline=None)
@given(vec6, vec6)
def test_cross_force_does_no_work(nu, mu):
    """nu . (nu x* mu) = 0: the Coriolis terms neither add nor remove energy."""
    assert abs(nu @ cross_force(nu, mu)) <= 1e-9 * (1 + np.abs(nu).sum() ** 2 * np.abs(mu).sum())


def test_munk_moment_of_added_mass():
    """A body moving obliquely with m22 > m11 feels the destabilising Munk moment
    N = -(m22 - m11) u v (Fossen 6.43 for diagonal M_A)."""
    M_A = added_mass_matrix(RHO, 0.1, 1.185, 46.8, 0.1)
    nu = np.array([0.4, 0.1, 0.0, 0.0, 0.0, 0.0])
    f = -cross_force(nu, M_A @ nu)
    assert np.isclose(f[5], -(M_A[1, 1] - M_A[0, 0]) * 0.4 * 0.1, rtol=1e-12)
    assert np.allclose(f[:5], 0.0)


def test_crossflow_drag_pure_sway_and_yaw():
    """Pure sway v: F = -rho C_D r l |v| v (exact for any quadrature); pure yaw rate r about
    the centre: no net force and N = -rho C_D r |r| r l^4 / 32 (to quadrature accuracy)."""
    l, r, cd = 1.435, 0.1, 0.3
    x, w = gauss_legendre_strips(np.array([l]), 64)
    coeff = np.array([RHO * cd * r])
    f = crossflow_drag(np.array([[0.0, 0.3, 0.0, 0.0, 0.0, 0.0]]), x, w, coeff)[0]
    assert np.isclose(f[1], -RHO * cd * r * l * 0.3 * 0.3, rtol=1e-12)
    assert np.allclose(f[[0, 2, 3, 4, 5]], 0.0, atol=1e-12)
    rate = 0.2
    f = crossflow_drag(np.array([[0.0, 0.0, 0.0, 0.0, 0.0, rate]]), x, w, coeff)[0]
    assert abs(f[1]) < 1e-9
    assert np.isclose(f[5], -RHO * cd * r * abs(rate) * rate * l**4 / 32, rtol=1e-3)
    # heave with pitch: w - q x is the normal velocity; a pure axial velocity gives nothing
    f = crossflow_drag(np.array([[0.7, 0.0, 0.0, 0.0, 0.0, 0.0]]), x, w, coeff)[0]
    assert np.allclose(f, 0.0)


def test_restoring_righting_moment_sign():
    """CB above CG (z_b < 0 in a z-down frame) rights a rolled link: K = -B |z_b| sin(phi)."""
    phi = np.radians(10.0)
    down_L = np.array([[0.0, np.sin(phi), np.cos(phi)]])  # R^T e_z for roll phi
    W = B = np.array([100.0])
    f = restoring_wrench(down_L, W, B, np.zeros(3), np.array([0.0, 0.0, -0.025]))[0]
    assert np.allclose(f[:3], 0.0)  # neutrally buoyant
    assert np.isclose(f[3], -100.0 * 0.025 * np.sin(phi), rtol=1e-12)
