"""Thrust configuration B(q) and thrust allocation.

B(q) is checked against an independent construction (virtual work of each unit thrust by
finite differences of the thruster positions through Pinocchio's kinematics, thesis eq.
3.17-3.22); the bounded allocator against the pseudo-inverse (eq. 3.23), against
scipy's lsq_linear and linprog (second algorithms), and box_qp against the KKT conditions.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog, lsq_linear

from seasnake.control.allocation import (
    allocate_bounded,
    allocate_pinv,
    attainable_scale,
    box_qp,
    thrust_configuration,
)
from seasnake.errors import NonFiniteError
from seasnake.physics.kernel import CompiledDynamics
from seasnake.physics.simulator import Plant
from seasnake.robot import build_model, eely500

LIMIT = math.radians(80.0)
HSET = dict(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def rm():
    return build_model(eely500())


@pytest.fixture(scope="module")
def cd(rm):
    return CompiledDynamics(rm)


@pytest.fixture(scope="module")
def B_straight(cd, rm):
    return thrust_configuration(cd, rm.configuration(q_joints=rm.straight()))


@pytest.fixture(scope="module")
def B_u(cd, rm):
    return thrust_configuration(cd, rm.configuration(q_joints=rm.u_shape()))


@pytest.fixture(scope="module")
def u_max(rm):
    return rm.spec.max_thrust_n


def _cos(a, b):
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


# --- B(q) ---------------------------------------------------------------------------------
def _virtual_work_B(rm, q, eps=1e-6):
    """(nv, r): Q_k = F_w . dp_j/dv_k, by central differences on the configuration manifold."""
    model = rm.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    F = np.stack([data.oMf[f].rotation[:, 0].copy() for f in rm.thruster_frame_ids], axis=1)  # (3, r)
    out = np.zeros((model.nv, F.shape[1]))
    for k in range(model.nv):
        dv = np.zeros(model.nv)
        dv[k] = eps
        pts = []
        for sgn in (1.0, -1.0):
            pin.framesForwardKinematics(model, data, pin.integrate(model, q, sgn * dv))
            pts.append(np.stack([data.oMf[f].translation.copy() for f in rm.thruster_frame_ids], axis=1))
        dp = (pts[0] - pts[1]) / (2 * eps)  # (3, r)
        out[k] = np.einsum("ij,ij->j", F, dp)
    return out


joint_angles = st.lists(st.floats(-LIMIT, LIMIT), min_size=8, max_size=8)
quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.3)
positions = st.lists(st.floats(-50, 50), min_size=3, max_size=3)


@settings(max_examples=6, **HSET)
@given(qj=joint_angles, quat=quats, p=positions)
def test_B_equals_virtual_work_of_unit_thrusts(rm, cd, qj, quat, p):
    q = rm.configuration(p, np.asarray(quat) / np.linalg.norm(quat), qj)
    B = cd.thrust_configuration(q)
    assert B.shape == (14, 12)
    B_fd = _virtual_work_B(rm, q)
    np.testing.assert_allclose(B, B_fd, rtol=0, atol=1e-6 * np.abs(B_fd).max())


@pytest.mark.parametrize("shape", ["straight", "u_shape"])
def test_B_virtual_work_in_the_thesis_shapes(rm, cd, shape):
    a = math.radians(-90.0)
    quat = [1, 0, 0, 0] if shape == "straight" else [math.cos(a / 2), 0, math.sin(a / 2), 0]
    q = rm.configuration([0, 0, 0], quat, getattr(rm, shape)())
    np.testing.assert_allclose(cd.thrust_configuration(q), _virtual_work_B(rm, q), atol=1e-8)


def test_B6_is_the_base_rows_and_matches_the_plant(rm, cd):
    q = rm.configuration(q_joints=rm.u_shape(0.3))
    B = cd.thrust_configuration(q)
    np.testing.assert_array_equal(thrust_configuration(cd, q), B[:6])
    _, _, B6 = Plant.create(rm).control_terms(q, np.zeros(6))
    np.testing.assert_allclose(B6, B[:6], atol=1e-12)


def test_B6_independent_of_head_pose(rm, cd):
    qj = rm.u_shape()
    B0 = thrust_configuration(cd, rm.configuration(q_joints=qj))
    B1 = thrust_configuration(cd, rm.configuration([5, -3, 20], [0.5, 0.5, -0.5, 0.5], qj))
    np.testing.assert_allclose(B1, B0, atol=1e-12)  # a BODY-frame quantity


def test_straight_shape_roll_moments(B_straight):
    side = 2 * 0.18 * math.sqrt(0.5)  # 0.2546 m: SPEC's "about 0.25 T"
    assert side == pytest.approx(0.2546, abs=1e-4)
    K = B_straight[3]
    for top, bottom, stb, port in ((0, 1, 2, 3), (4, 5, 6, 7), (8, 9, 10, 11)):
        assert abs(K[stb]) + abs(K[port]) == pytest.approx(side, abs=1e-12)
        assert abs(K[top]) + abs(K[bottom]) == pytest.approx(0.20, abs=1e-12)
        # same sign within each pair: both push the same roll for positive thrust
        assert K[stb] * K[port] > 0 and K[top] * K[bottom] > 0
        # pure forward thrust of the side pair: X adds, Z cancels, roll adds
        pair = B_straight[[0, 2], stb] + B_straight[[0, 2], port]
        np.testing.assert_allclose(pair, [2 * math.sqrt(0.5), 0], atol=1e-12)


def test_straight_shape_forces(B_straight):
    S = math.sqrt(0.5)
    # force rows are just the axes (every link frame aligned with the head)
    for k, ax in enumerate([(0, 1, 0), (0, -1, 0), (S, 0, S), (S, 0, -S)] * 3):
        np.testing.assert_allclose(B_straight[:3, k], ax, atol=1e-12)


def test_B_changes_with_shape(B_straight, B_u):
    diff = np.abs(B_u - B_straight)
    assert diff.max() > 0.5
    # a thruster on the 45 deg link 2 in the U-shape: its axis seen from the head is rotated
    # by -45 deg about y (head frame = link 1, joint 1 pitched +45 deg)
    S = math.sqrt(0.5)
    Ry = np.array([[S, 0, S], [0, 1, 0], [-S, 0, S]])
    np.testing.assert_allclose(B_u[:3, 2], Ry @ np.array([S, 0, S]), atol=1e-12)
    np.testing.assert_allclose(B_u[:3, 0], [0, 1, 0], atol=1e-12)  # y axis unchanged by pitch


# --- allocation of feasible wrenches ------------------------------------------------------
def _feasible_tau(B, u_max, direction, frac, alive=None):
    d = np.asarray(direction, float)
    u_p = allocate_pinv(B, d, alive)
    return d * frac * 0.9 / np.max(np.abs(u_p) / u_max)


def _assert_min_norm(B, tau, u, alive=None, eps=1e-6):
    """u is the minimum-norm solution of B u = tau over the live thrusters, up to the
    allocator's Tikhonov regularisation: exactly (BtB + lam I)^-1 Bt tau, and within the
    regularisation bias lam / (sigma_min^2 + lam) |u_p| of the pseudo-inverse."""
    alive = np.ones(B.shape[1], bool) if alive is None else alive
    Ba = B[:, alive]
    lam = _reg(B, eps)  # the allocator takes the trace over all r columns
    u_tik = np.linalg.solve(Ba.T @ Ba + lam * np.eye(Ba.shape[1]), Ba.T @ tau)
    np.testing.assert_allclose(u[alive], u_tik, atol=1e-6)
    u_p = allocate_pinv(B, tau, alive)
    sigma_min = np.linalg.svd(Ba, compute_uv=False)[-1]
    bias = lam / (sigma_min**2 + lam) * np.linalg.norm(u_p)
    assert bias < 0.1  # N: the regularisation is small next to the 40-50 N limits
    np.testing.assert_allclose(u, u_p, atol=max(1e-3, 1.01 * bias))


def _reg_bias(B, alive=None, eps=1e-6):
    """Relative wrench bias lam / (sigma_min^2 + lam) that the allocator's Tikhonov term
    (eps relative to the mean squared column norm) may leave in a feasible wrench."""
    alive = np.ones(B.shape[1], bool) if alive is None else alive
    lam = _reg(B, eps)
    smin = np.linalg.svd(B[:, alive], compute_uv=False)[-1]
    return lam / (smin**2 + lam)


def _assert_reproduced(B, tau, res, alive=None):
    """Plain mode: B u = tau up to the regularisation bias (<= 1.6e-4 for EELY500)."""
    tol = max(1e-4, 1.01 * _reg_bias(B, alive))
    np.testing.assert_allclose(res.wrench, tau, atol=tol * np.linalg.norm(tau))


def _assert_reproduced_direction_mode(B, tau, res, alive=None):
    """Direction mode: B u is parallel to tau and shortened by no more than the plain mode's
    regularisation bias (see test_direction_mode_feasible_roll_is_attained)."""
    assert _cos(res.wrench, tau) > 1 - 1e-6
    short = 1.01 * _reg_bias(B, alive)
    np.testing.assert_allclose(res.wrench, tau, atol=short * np.linalg.norm(tau))
    assert 1 - short <= res.scale <= 1 + 1e-9


directions = st.lists(st.floats(-1, 1), min_size=6, max_size=6).filter(lambda v: np.linalg.norm(v) > 0.2)


@settings(max_examples=25, **HSET)
@given(direction=directions, frac=st.floats(0.02, 1.0), u_shape=st.booleans())
def test_feasible_wrench_reproduced_with_min_norm_thrusts(B_straight, B_u, u_max, direction, frac, u_shape):
    B = B_u if u_shape else B_straight
    tau = _feasible_tau(B, u_max, direction, frac)
    u_p = allocate_pinv(B, tau)
    assert np.all(np.abs(u_p) <= u_max)
    res = allocate_bounded(B, tau, u_max)
    _assert_reproduced(B, tau, res)
    np.testing.assert_allclose(res.error, res.wrench - tau, atol=1e-12)
    _assert_min_norm(B, tau, res.thrust)
    assert not res.saturated.any()
    res_d = allocate_bounded(B, tau, u_max, preserve_direction=True)
    _assert_reproduced_direction_mode(B, tau, res_d)
    assert np.all(np.abs(res_d.thrust) <= u_max * (1 + 1e-12))


def test_pinv_is_minimum_norm(B_straight):
    tau = np.array([30.0, 5.0, -10.0, 1.0, 4.0, -3.0])
    u = allocate_pinv(B_straight, tau)
    np.testing.assert_allclose(B_straight @ u, tau, atol=1e-10)
    # any null-space move makes it longer
    _, _, Vt = np.linalg.svd(B_straight)
    for n in Vt[6:]:
        assert np.linalg.norm(u + 0.1 * n) > np.linalg.norm(u)
        np.testing.assert_allclose(u @ n, 0.0, atol=1e-9)


def test_feasible_wrench_with_spec_weights(B_straight, u_max, rm):
    W = np.asarray(rm.spec.control.allocation_weights)
    tau = _feasible_tau(B_straight, u_max, [1.0, 0.3, -0.2, 0.05, 0.1, -0.2], 0.8)
    res = allocate_bounded(B_straight, tau, u_max, weights=W)
    np.testing.assert_allclose(res.wrench, tau, atol=2e-4 * np.linalg.norm(tau))
    np.testing.assert_allclose(res.thrust, allocate_pinv(B_straight, tau), atol=1e-2)


# --- saturation ---------------------------------------------------------------------------
def _reg(B, eps=1e-6, w2=None):
    """The allocator's effective regularisation weight eps * trace(B^T W^2 B) / r."""
    w2 = np.ones(6) if w2 is None else w2
    return eps * np.trace(B.T @ (w2[:, None] * B)) / B.shape[1]


@settings(max_examples=25, **HSET)
@given(direction=directions, over=st.floats(1.5, 30.0), u_shape=st.booleans())
def test_saturated_allocation_beats_clipped_pinv(B_straight, B_u, u_max, direction, over, u_shape):
    B = B_u if u_shape else B_straight
    tau = _feasible_tau(B, u_max, direction, over / 0.9)  # pinv exceeds the limits by `over`
    u_clip = np.clip(allocate_pinv(B, tau), -u_max, u_max)
    e_clip = np.linalg.norm(B @ u_clip - tau)
    res = allocate_bounded(B, tau, u_max)
    assert np.all(np.abs(res.thrust) <= u_max * (1 + 1e-12))
    assert res.saturated.any()
    e_b = np.linalg.norm(res.error)
    assert e_b <= e_clip + 1e-9
    # optimum of the same regularised least squares by a second algorithm
    lam = _reg(B)
    A = np.vstack([B, math.sqrt(lam) * np.eye(12)])
    b = np.r_[tau, np.zeros(12)]
    ref = lsq_linear(A, b, bounds=(-u_max, u_max), method="bvls", tol=1e-14)
    cost = lambda u: float(np.sum((A @ u - b) ** 2))  # noqa: E731
    assert cost(res.thrust) == pytest.approx(cost(ref.x), rel=1e-6)


def test_saturated_weighted_problem_against_lsq_linear(B_u, u_max, rm):
    W = np.asarray(rm.spec.control.allocation_weights)
    tau = np.array([400.0, -150.0, 200.0, 20.0, -80.0, 120.0])
    res = allocate_bounded(B_u, tau, u_max, weights=W)
    lam = _reg(B_u, w2=W**2)
    A = np.vstack([W[:, None] * B_u, math.sqrt(lam) * np.eye(12)])
    b = np.r_[W * tau, np.zeros(12)]
    ref = lsq_linear(A, b, bounds=(-u_max, u_max), method="bvls", tol=1e-14)
    cost = lambda u: float(np.sum((A @ u - b) ** 2))  # noqa: E731
    assert cost(res.thrust) == pytest.approx(cost(ref.x), rel=1e-6)
    np.testing.assert_allclose(res.thrust, ref.x, atol=1e-3)


@pytest.mark.parametrize("seed", range(4))
def test_asymmetric_limits_against_lsq_linear(B_straight, B_u, rm, seed):
    """The robot file's 50 N forward / 40 N reverse ratings: the bounded allocation honours
    [u_min, u_max] and reaches the optimum of the same weighted, regularised least squares
    solved by a second algorithm (scipy's BVLS) with those bounds."""
    u_hi, u_lo = rm.spec.max_thrust_n, rm.spec.min_thrust_n
    assert np.all(u_hi == 50.0) and np.all(u_lo == -40.0)
    W = np.asarray(rm.spec.control.allocation_weights)
    rng = np.random.default_rng(seed)
    B = B_u if seed % 2 else B_straight
    tau = rng.normal(size=6) * np.array([150.0, 150.0, 150.0, 10.0, 80.0, 80.0])
    res = allocate_bounded(B, tau, u_hi, weights=W, u_min=u_lo)
    assert np.all(res.thrust <= u_hi + 1e-9) and np.all(res.thrust >= u_lo - 1e-9)
    lam = _reg(B, w2=W**2)
    A = np.vstack([W[:, None] * B, math.sqrt(lam) * np.eye(12)])
    b = np.r_[W * tau, np.zeros(12)]
    ref = lsq_linear(A, b, bounds=(u_lo, u_hi), method="bvls", tol=1e-14)
    cost = lambda u: float(np.sum((A @ u - b) ** 2))  # noqa: E731
    assert cost(res.thrust) == pytest.approx(cost(ref.x), rel=1e-6)
    # these wrenches drive some thrusters to the reverse limit, which counts as saturated
    # although |u| < u_max there
    at_rev = res.thrust <= u_lo + 1e-6
    assert at_rev.any() and np.all(res.saturated[at_rev])


def test_non_finite_wrench_rejected(B_straight, u_max):
    with pytest.raises(NonFiniteError):
        allocate_bounded(B_straight, np.array([np.nan, 0, 0, 0, 0, 0]), u_max)


# --- failed thrusters -----------------------------------------------------------------------
@pytest.mark.parametrize("failed", [(7,), (6, 7)])
@settings(max_examples=15, **HSET)
@given(direction=directions, frac=st.floats(0.05, 1.0), u_shape=st.booleans())
def test_failed_thrusters_still_produce_feasible_wrenches(B_straight, B_u, u_max, failed, direction, frac, u_shape):
    B = B_u if u_shape else B_straight
    alive = np.ones(12, bool)
    alive[list(failed)] = False
    assert np.linalg.matrix_rank(B[:, alive]) == 6
    tau = _feasible_tau(B, u_max, direction, frac, alive)
    res = allocate_bounded(B, tau, u_max, alive)
    assert all(res.thrust[k] == 0.0 for k in failed)
    _assert_reproduced(B, tau, res, alive)
    _assert_min_norm(B, tau, res.thrust, alive)
    res_d = allocate_bounded(B, tau, u_max, alive, preserve_direction=True)
    assert all(res_d.thrust[k] == 0.0 for k in failed)
    _assert_reproduced_direction_mode(B, tau, res_d, alive)


def test_failed_thruster_saturated_stays_zero(B_straight, u_max):
    alive = np.ones(12, bool)
    alive[7] = False
    res = allocate_bounded(B_straight, np.array([5000.0, 0, 0, 0, 0, 0]), u_max, alive)
    assert res.thrust[7] == 0.0
    assert np.all(np.abs(res.thrust) <= u_max * (1 + 1e-12))


# --- direction preservation ---------------------------------------------------------------
def test_direction_mode_feasible_roll_is_attained(B_straight, u_max):
    tau = _feasible_tau(B_straight, u_max, [0, 0, 0, 1.0, 0, 0], 1.0 / 0.9 * 0.5)
    assert np.all(np.abs(allocate_pinv(B_straight, tau)) <= 0.5 * u_max + 1e-9)  # well inside
    plain = allocate_bounded(B_straight, tau, u_max)
    assert np.linalg.norm(plain.error) <= 2e-4 * np.linalg.norm(tau)  # the plain mode does it
    kept = allocate_bounded(B_straight, tau, u_max, preserve_direction=True)
    assert kept.scale >= 0.999
    np.testing.assert_allclose(kept.wrench, tau, atol=1e-3 * np.linalg.norm(tau))


@pytest.mark.parametrize("axis", [1, 2, 5])  # sway, heave, yaw: out of reach at 5000
def test_direction_preserved_for_unattainable_wrench(B_straight, u_max, axis):
    tau = np.zeros(6)
    tau[axis] = 5000.0
    plain = allocate_bounded(B_straight, tau, u_max)
    kept = allocate_bounded(B_straight, tau, u_max, preserve_direction=True)
    strict = allocate_bounded(B_straight, tau, u_max, preserve_direction=True, direction_weight=1e4)
    c_plain, c_kept, c_strict = _cos(plain.wrench, tau), _cos(kept.wrench, tau), _cos(strict.wrench, tau)
    # plain least squares trades the direction for magnitude (measured cos 0.38 / 0.33 / 0.94)
    assert c_plain < 0.95
    # the default direction weight (100) keeps it to a few degrees (measured 0.9985 / 0.997 / 0.992)
    assert c_kept > 0.999 and c_kept > c_plain
    # and a stricter weight makes B u parallel to tau
    assert c_strict > 0.999
    for r in (kept, strict):
        assert 0.0 < r.scale < 1.0
        assert np.all(np.abs(r.thrust) <= u_max * (1 + 1e-12))
    # the plain solution has a larger wrench along tau but off-axis components
    off_plain = np.linalg.norm(plain.wrench - (plain.wrench @ tau) / (tau @ tau) * tau)
    off_strict = np.linalg.norm(strict.wrench - (strict.wrench @ tau) / (tau @ tau) * tau)
    assert off_strict < 0.05 * off_plain
    # with a strict weight, the scale is the fraction of tau actually produced
    assert strict.scale == pytest.approx((strict.wrench @ tau) / (tau @ tau), rel=1e-2)


def test_preserved_direction_scale_attains_what_the_thrusters_can(B_straight, u_max):
    # a pure sway force: the largest attainable multiple from an LP, vs the strict allocator
    tau = np.array([0.0, 5000.0, 0, 0, 0, 0])
    s_lp = _lp_scale(B_straight, tau, u_max)
    strict = allocate_bounded(B_straight, tau, u_max, preserve_direction=True, direction_weight=1e4)
    assert (strict.wrench @ tau) / (tau @ tau) == pytest.approx(s_lp, rel=1e-2)


# --- attainable_scale ----------------------------------------------------------------------
def _lp_scale(B, tau, u_max, alive=None):
    """max s s.t. B u = s tau, |u| <= u_max (u = 0 for failed): a linear programme."""
    r = B.shape[1]
    alive = np.ones(r, bool) if alive is None else alive
    c = np.r_[np.zeros(r), -1.0]
    A_eq = np.hstack([B, -tau[:, None]])
    bounds = [(-m, m) if a else (0.0, 0.0) for m, a in zip(u_max, alive)] + [(0.0, None)]
    sol = linprog(c, A_eq=A_eq, b_eq=np.zeros(6), bounds=bounds, method="highs")
    assert sol.status == 0
    return float(sol.x[-1])


def _residual(B, tau, u_max, alive=None):
    res = allocate_bounded(B, tau, u_max, alive, eps=1e-10)
    return np.linalg.norm(res.error) / np.linalg.norm(tau)


@settings(max_examples=10, **HSET)
@given(direction=directions, target=st.floats(0.3, 3.5), u_shape=st.booleans(), fail7=st.booleans())
def test_attainable_scale_brackets_the_boundary(B_straight, B_u, u_max, direction, target, u_shape, fail7):
    B = B_u if u_shape else B_straight
    alive = np.ones(12, bool)
    alive[7] = not fail7
    d = np.asarray(direction, float)
    tau = d * _lp_scale(B, d, u_max, alive) / target  # the true limit of s is `target`
    s = attainable_scale(B, tau, u_max, alive)
    step = 1e-3 * 4.0  # rel_tol * s_max: the bisection resolution
    assert target - step - 1e-6 <= s <= target * (1 + 1e-4)
    assert _residual(B, s * (1 - 1e-3) * tau, u_max, alive) <= 1e-5
    assert _residual(B, (s + 2 * step) * tau, u_max, alive) > 1e-5


def test_attainable_scale_saturates_at_s_max(B_straight, u_max):
    assert attainable_scale(B_straight, np.array([1.0, 0, 0, 0, 0, 0]), u_max) == 4.0
    assert attainable_scale(B_straight, np.zeros(6), u_max) == 4.0


# --- box_qp ----------------------------------------------------------------------------------
@st.composite
def qp_problems(draw):
    n = draw(st.integers(1, 10))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    cond = draw(st.sampled_from([1e-3, 0.1, 1.0]))
    H = A @ A.T + cond * np.eye(n)
    g = rng.normal(size=n) * draw(st.sampled_from([0.1, 1.0, 10.0]))
    lo = -rng.uniform(0.01, 2.0, n)
    hi = rng.uniform(0.01, 2.0, n)
    fixed = rng.random(n) < 0.2
    return H, g, lo, hi, fixed


@settings(max_examples=60, **HSET)
@given(problem=qp_problems())
def test_box_qp_kkt(problem):
    H, g, lo, hi, fixed = problem
    n = H.shape[0]
    max_iter = 4 * n + 10
    u, it = box_qp(H, g, lo, hi, fixed, max_iter)
    assert it < max_iter or _kkt_ok(H, g, lo, hi, fixed, u)  # converged, not cut off
    tol = 1e-9 * (1 + np.abs(H).max() + np.abs(g).max())
    assert np.all(u[fixed] == 0.0)
    assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
    grad = H @ u + g
    at_lo = ~fixed & (u <= lo + 1e-12)
    at_hi = ~fixed & (u >= hi - 1e-12)
    free = ~fixed & ~at_lo & ~at_hi
    np.testing.assert_allclose(grad[free], 0.0, atol=1e-7 * (1 + np.abs(g).max()))
    # multipliers: at a lower bound the objective must rise inward (grad >= 0), at an upper
    # bound grad <= 0
    assert np.all(grad[at_lo] >= -tol)
    assert np.all(grad[at_hi] <= tol)


def _kkt_ok(H, g, lo, hi, fixed, u):
    grad = H @ u + g
    free = ~fixed & (u > lo + 1e-12) & (u < hi - 1e-12)
    return np.allclose(grad[free], 0, atol=1e-7)


def test_box_qp_against_lsq_linear():
    rng = np.random.default_rng(11)
    n = 8
    A = rng.normal(size=(n, n))
    H = A @ A.T + 0.05 * np.eye(n)
    g = 5 * rng.normal(size=n)
    lo, hi = -np.ones(n), np.ones(n)
    u, _ = box_qp(H, g, lo, hi, np.zeros(n, bool), 4 * n + 10)
    # 1/2 u^T H u + g^T u = 1/2 |L^T u + L^-1 g|^2 + const with H = L L^T
    Lc = np.linalg.cholesky(H)
    ref = lsq_linear(Lc.T, -np.linalg.solve(Lc, g), bounds=(lo, hi), method="bvls", tol=1e-14)
    np.testing.assert_allclose(u, ref.x, atol=1e-8)
    assert np.sum(np.abs(u) >= 1 - 1e-12) >= 1  # the case really has active bounds


def test_box_qp_unconstrained_interior():
    H = np.array([[4.0, 1.0], [1.0, 3.0]])
    g = np.array([-1.0, -2.0])
    u, _ = box_qp(H, g, -10 * np.ones(2), 10 * np.ones(2), np.zeros(2, bool), 18)
    np.testing.assert_allclose(u, np.linalg.solve(H, -g), atol=1e-12)


def test_box_qp_bounds_not_containing_zero():
    H = np.array([[2.0, 0.5], [0.5, 1.0]])
    g = np.array([-1.0, -1.0])
    lo, hi = np.array([1.0, 1.0]), np.array([2.0, 2.0])
    u, _ = box_qp(H, g, lo, hi, np.zeros(2, bool), 18)
    assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
