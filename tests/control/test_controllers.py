"""Speed, pose and joint controllers (thesis eq. 3.8-3.14): pure functions with explicit
state, checked against their equations, then two short closed loops on the plant."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from seasnake.control.allocation import allocate_bounded, attainable_scale
from seasnake.control.joint import JointGains, joint_pd
from seasnake.control.pose import PoseGains, PosePIDState, pose_error_body, pose_pid, quat_mul, quat_to_R
from seasnake.control.speed import (
    SpeedGains,
    SpeedPIDState,
    attainable_command,
    joystick_to_nu_cmd,
    speed_pid,
)
from seasnake.errors import NonFiniteError
from seasnake.physics.simulator import Plant
from seasnake.robot import build_model, eely500


@pytest.fixture(scope="module")
def rm():
    return build_model(eely500())


@pytest.fixture(scope="module")
def plant(rm):
    return Plant.create(rm)


@pytest.fixture(scope="module")
def M6(plant, rm):
    M, _, _ = plant.control_terms(rm.configuration(), np.zeros(6))
    return M


def _quat_axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.r_[math.cos(angle / 2), math.sin(angle / 2) * axis]


def _Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# --- speed controller -----------------------------------------------------------------------
def test_speed_gains_linear_as_thesis_angular_an_attitude_hold(rm):
    """Linear rows as Table B.1 (Kp 0.5, Ki 0, Kd 0.2, K_js 0.5); the angular rows of our
    controller hold the attitude (the integral of the rate error is the attitude error): a PD
    on attitude with natural frequency sqrt(Ki) and damping ratio Kp / (2 sqrt(Ki)) well
    damped. The thesis's own controller (validation) keeps Table B.1 unchanged."""
    from seasnake.validation.cases import thesis_gain_spec

    g = SpeedGains.from_spec(rm.spec.control)
    np.testing.assert_array_equal(g.kp[:3], [0.5] * 3)
    np.testing.assert_array_equal(g.ki[:3], [0.0] * 3)
    np.testing.assert_array_equal(g.kd[:3], [0.2] * 3)
    assert g.k_js[0] == 0.5
    w_n, zeta = np.sqrt(g.ki[3:]), g.kp[3:] / (2 * np.sqrt(g.ki[3:]))
    assert np.all(w_n > 0.3) and np.all((zeta > 0.6) & (zeta < 1.0))
    t = SpeedGains.from_spec(thesis_gain_spec(rm.spec).control)
    np.testing.assert_array_equal(t.kp, [0.5] * 3 + [0.1] * 3)
    np.testing.assert_array_equal(t.ki, [0.0] * 6)
    np.testing.assert_array_equal(t.kd, [0.2] * 3 + [0.05] * 3)


def test_joystick_to_nu_cmd(rm):
    k_js = SpeedGains.from_spec(rm.spec.control).k_js
    np.testing.assert_array_equal(joystick_to_nu_cmd(k_js, [1, 0, 0, 0]), [0.5, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(joystick_to_nu_cmd(k_js, [0, -1, 0, 0]), [0, -0.5, 0, 0, 0, 0])
    np.testing.assert_array_equal(joystick_to_nu_cmd(k_js, [0, 0, 0.5, 0]), [0, 0, 0.25, 0, 0, 0])
    # yaw goes to r (no roll or pitch command: eq. 3.9)
    np.testing.assert_array_equal(joystick_to_nu_cmd(k_js, [0, 0, 0, 1]), [0, 0, 0, 0, 0, k_js[3]])
    k = np.array([0.3, 0.4, 0.6, 0.7])
    np.testing.assert_allclose(joystick_to_nu_cmd(k, [1, 1, -1, -1]), [0.3, 0.4, -0.6, 0, 0, -0.7])


@pytest.mark.parametrize("bad", [[1.01, 0, 0, 0], [0, -1.5, 0, 0], [0, 0, 0, 7]])
def test_joystick_out_of_range_rejected(rm, bad):
    k_js = SpeedGains.from_spec(rm.spec.control).k_js
    with pytest.raises(ValueError, match=r"\[-1, 1\]"):
        joystick_to_nu_cmd(k_js, bad)


def test_joystick_non_finite_and_shape_rejected(rm):
    k_js = SpeedGains.from_spec(rm.spec.control).k_js
    with pytest.raises(NonFiniteError) as info:
        joystick_to_nu_cmd(k_js, [np.nan, 0, 0, 0])
    assert "joystick" in info.value.quantity
    with pytest.raises(NonFiniteError):
        joystick_to_nu_cmd(k_js, [0, np.inf, 0, 0])
    with pytest.raises(ValueError, match="4 entries"):
        joystick_to_nu_cmd(k_js, [1, 0, 0])


def _gains(kp=0.0, ki=0.0, kd=0.0):
    z = np.zeros(6)
    return SpeedGains(z + kp, z + ki, z + kd, np.full(4, 0.5), False)


def test_speed_pid_is_pure(rm, M6):
    g = SpeedGains.from_spec(rm.spec.control)
    g = replace(g, ki=np.full(6, 0.05))
    state = SpeedPIDState(np.array([0.1, 0, 0, 0, 0, 0.02]), np.array([0.2, 0.01, 0, 0, 0, 0.0]))
    integral0, prev0 = state.integral.copy(), state.nu_prev.copy()
    nu_cmd = np.array([0.5, 0, 0, 0, 0, 0.1])
    nu = np.array([0.25, 0.02, -0.01, 0.001, 0, 0.03])
    tau1, s1 = speed_pid(g, state, nu_cmd, nu, 0.01, M6)
    tau2, s2 = speed_pid(g, state, nu_cmd, nu, 0.01, M6)
    np.testing.assert_array_equal(tau1, tau2)
    np.testing.assert_array_equal(s1.integral, s2.integral)
    np.testing.assert_array_equal(state.integral, integral0)
    np.testing.assert_array_equal(state.nu_prev, prev0)
    assert s1 is not state and s1.integral is not state.integral
    # the returned state holds a copy of the measurement, not the caller's array
    nu[0] = 99.0
    assert s1.nu_prev[0] == 0.25


def test_speed_pid_proportional(M6):
    kp = np.array([0.5, 0.5, 0.5, 0.1, 0.1, 0.1])
    g = SpeedGains(kp, np.zeros(6), np.zeros(6), np.full(4, 0.5), False)
    nu_cmd = np.array([0.5, 0.1, 0, 0, 0, 0.2])
    nu = np.array([0.1, 0.0, 0.05, 0.01, -0.02, 0.0])
    tau, _ = speed_pid(g, SpeedPIDState.initial(), nu_cmd, nu, 0.01, M6)
    np.testing.assert_array_equal(tau, M6 @ (kp * (nu_cmd - nu)))  # tau_c = M a_c
    ff = np.array([10.0, 0, 0, 0, 0, -1.0])
    tau_ff, _ = speed_pid(g, SpeedPIDState.initial(), nu_cmd, nu, 0.01, M6, ff)
    np.testing.assert_allclose(tau_ff, M6 @ (kp * (nu_cmd - nu)) + ff, atol=1e-12)


def test_speed_pid_integral(M6):
    g = _gains(ki=0.3)
    e = np.array([0.2, -0.1, 0.05, 0.0, 0.01, 0.03])
    nu = np.zeros(6)
    state = SpeedPIDState.initial()
    dt = 0.02
    for _ in range(50):
        tau, state = speed_pid(g, state, e, nu, dt, M6)
    np.testing.assert_allclose(state.integral, 50 * dt * e, rtol=1e-12)
    np.testing.assert_allclose(tau, M6 @ (0.3 * 50 * dt * e), rtol=1e-12)


def test_speed_pid_derivative_on_measurement(M6):
    g = _gains(kd=0.2)
    dt = 0.01
    nu = np.array([0.1, 0, 0, 0, 0, 0])
    _, state = speed_pid(g, SpeedPIDState.initial(), np.zeros(6), nu, dt, M6)
    tau_before, state = speed_pid(g, state, np.zeros(6), nu, dt, M6)
    # a joystick step: the command jumps, the measurement does not: no kick
    tau_after, state = speed_pid(g, state, np.array([0.5, 0, 0, 0, 0, 0.2]), nu, dt, M6)
    np.testing.assert_array_equal(tau_before, 0.0)
    np.testing.assert_array_equal(tau_after, 0.0)
    # the measurement changes: -Kd M nu_dot
    nu2 = nu + np.array([0.001, 0, 0.002, 0, 0, 0])
    tau, _ = speed_pid(g, state, np.array([0.5, 0, 0, 0, 0, 0.2]), nu2, dt, M6)
    np.testing.assert_allclose(tau, -M6 @ (0.2 * (nu2 - nu) / dt), rtol=1e-9, atol=1e-12)


def test_speed_pid_first_step_has_no_derivative(M6):
    tau, state = speed_pid(_gains(kd=5.0), SpeedPIDState.initial(), np.zeros(6), np.ones(6), 0.01, M6)
    np.testing.assert_array_equal(tau, 0.0)
    np.testing.assert_array_equal(state.nu_prev, np.ones(6))


def test_speed_pid_rejects_non_finite(M6):
    with pytest.raises(NonFiniteError):
        speed_pid(_gains(kp=1), SpeedPIDState.initial(), np.full(6, np.nan), np.zeros(6), 0.01, M6)
    with pytest.raises(NonFiniteError):
        speed_pid(_gains(kp=1), SpeedPIDState.initial(), np.zeros(6), np.r_[np.inf, np.zeros(5)], 0.01, M6)


def test_attainable_command_scales_only_when_needed():
    nu = np.array([0.5, 0, 0, 0, 0, 0])
    ff = np.array([80.0, 0, 0, 0, 0, 0])
    out, f = attainable_command(nu, ff, 2.0)
    assert f == 1.0 and out is nu
    out, f = attainable_command(nu, ff, 1 / 0.9)  # exactly the margin: still untouched
    assert f == 1.0
    out, f = attainable_command(nu, ff, 0.5)
    assert f == pytest.approx(0.45)
    np.testing.assert_allclose(out, 0.45 * nu)
    out, f = attainable_command(nu, ff, 1.05)  # attainable but inside the margin
    assert f == pytest.approx(0.945)
    out, f = attainable_command(np.zeros(6), ff, 0.01)
    assert f == 1.0


def test_attainable_command_on_the_robot(rm, plant):
    """Full joystick per axis in both shapes: the command is cut only where the thrusters
    cannot hold it, and after the cut its feed-forward is attainable."""
    k_js = SpeedGains.from_spec(rm.spec.control).k_js
    u_max = rm.spec.max_thrust_n
    for shape in (rm.straight(), rm.u_shape()):
        q = rm.configuration(q_joints=shape)
        for js in np.eye(4):
            nu = joystick_to_nu_cmd(k_js, js)
            _, ff, B6 = plant.control_terms(q, nu)
            s = attainable_scale(B6, ff, u_max)
            nu_sat, f = attainable_command(nu, ff, s)
            if s >= 1 / 0.9:
                assert f == 1.0
            else:
                assert f < 1.0
                np.testing.assert_allclose(nu_sat, f * nu)
            _, ff_sat, _ = plant.control_terms(q, nu_sat)
            assert attainable_scale(B6, ff_sat, u_max) >= 1.0


# --- pose error and pose PID ---------------------------------------------------------------
def test_pose_error_zero_at_setpoint():
    rng = np.random.default_rng(5)
    for _ in range(5):
        p = rng.normal(size=3) * 10
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        np.testing.assert_allclose(pose_error_body(p, quat, p, quat), 0.0, atol=1e-15)


def test_pose_error_position_in_body_frame():
    yaw = math.radians(90)
    q = _quat_axis_angle([0, 0, 1], yaw)  # heading east
    e = pose_error_body([1.0, 0, 0], q, [0, 0, 0], q)
    # 1 m north of the setpoint while facing east: the offset is to port (-y)
    np.testing.assert_allclose(e[:3], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(e[3:], 0, atol=1e-15)
    # a general attitude against an explicit rotation matrix
    ang = math.radians(30)
    R_hand = _Rz(ang) @ np.array([[math.cos(0.4), 0, math.sin(0.4)], [0, 1, 0], [-math.sin(0.4), 0, math.cos(0.4)]])
    qz, qy = _quat_axis_angle([0, 0, 1], ang), _quat_axis_angle([0, 1, 0], 0.4)
    qb = quat_mul(qz, qy)
    np.testing.assert_allclose(quat_to_R(qb), R_hand, atol=1e-12)
    d = np.array([2.0, -1.0, 0.5])
    e = pose_error_body(d + 3, qb, np.full(3, 3.0), qb)
    np.testing.assert_allclose(e[:3], R_hand.T @ d, atol=1e-12)


def test_pose_error_small_angle_is_rotation_vector():
    ident = np.array([1.0, 0, 0, 0])
    for axis in np.eye(3):
        e = pose_error_body(np.zeros(3), _quat_axis_angle(axis, 0.01), np.zeros(3), ident)
        np.testing.assert_allclose(e[3:], 0.01 * axis, atol=1e-6)
        np.testing.assert_allclose(e[:3], 0, atol=1e-15)
    # the sign: the body is rotated +0.01 about z from the setpoint, the error is +
    e = pose_error_body(np.zeros(3), _quat_axis_angle([0, 0, 1], -0.01), np.zeros(3), ident)
    assert e[5] == pytest.approx(-0.01, abs=1e-6)


def test_pose_error_at_pitch_minus_90():
    qd = _quat_axis_angle([0, 1, 0], math.radians(-90))  # U-shape head attitude
    # small body-frame rotations about each axis at the Euler singularity
    for axis in np.eye(3):
        q = quat_mul(qd, _quat_axis_angle(axis, 0.01))
        e = pose_error_body(np.zeros(3), q, np.zeros(3), qd)
        np.testing.assert_allclose(e[3:], 0.01 * axis, atol=1e-6)
    # sweeping the pitch through -90 deg: the error is continuous and equals the offset
    for deg in np.linspace(-92, -88, 9):
        e = pose_error_body(np.zeros(3), _quat_axis_angle([0, 1, 0], math.radians(deg)), np.zeros(3), qd)
        assert e[4] == pytest.approx(2 * math.sin(math.radians(deg + 90) / 2), abs=1e-12)
        np.testing.assert_allclose(e[[3, 5]], 0, atol=1e-12)


def test_pose_error_quaternion_double_cover():
    rng = np.random.default_rng(9)
    for _ in range(10):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        qd = rng.normal(size=4)
        qd /= np.linalg.norm(qd)
        e = pose_error_body([1, 2, 3], q, [0, 0, 0], qd)
        for a, b in ((-q, qd), (q, -qd), (-q, -qd)):
            np.testing.assert_allclose(pose_error_body([1, 2, 3], a, [0, 0, 0], b), e, atol=1e-12)
        # the shorter way round: the error angle never exceeds pi (|e_att| <= 2)
        assert np.linalg.norm(e[3:]) <= 2.0 + 1e-12


def test_pose_error_rejects_non_finite():
    with pytest.raises(NonFiniteError):
        pose_error_body([0, np.nan, 0], [1, 0, 0, 0], [0, 0, 0], [1, 0, 0, 0])


def test_pose_pid_formula_and_purity(rm, M6):
    g = PoseGains.from_spec(rm.spec.control)
    st = PosePIDState(np.array([0.1, 0, 0, 0, 0, -0.05]))
    before = st.integral.copy()
    e = np.array([0.3, -0.2, 0.1, 0.01, 0.02, -0.05])
    nu = np.array([0.05, 0, 0.01, 0, 0.002, 0.01])
    nu_d = np.array([0.02, 0, 0, 0, 0, 0])
    ff = np.array([1.0, 2, 3, 0, 0, 0])
    tau, st2 = pose_pid(g, st, e, nu, nu_d, 0.1, M6, ff)
    integral = before + 0.1 * e
    np.testing.assert_allclose(st2.integral, integral, rtol=1e-12)
    np.testing.assert_allclose(tau, -M6 @ (g.kp * e + g.kd * (nu - nu_d) + g.ki * integral) + ff, rtol=1e-12)
    np.testing.assert_array_equal(st.integral, before)


def test_pose_pid_integral_clamps(M6):
    g = PoseGains(np.zeros(6), np.full(6, 0.5), np.zeros(6))
    st = PosePIDState.initial()
    e = np.array([10.0, -10.0, 1.0, 0.5, -3.0, 0.0])
    for _ in range(20):
        tau, st = pose_pid(g, st, e, np.zeros(6), np.zeros(6), 0.1, M6, integral_limit=1.5)
    np.testing.assert_allclose(st.integral, [1.5, -1.5, 1.5, 1.0, -1.5, 0.0], rtol=1e-12)
    np.testing.assert_allclose(tau, -M6 @ (0.5 * st.integral), rtol=1e-12)
    # unwinds from the limit as soon as the error changes sign
    _, st = pose_pid(g, st, -e, np.zeros(6), np.zeros(6), 0.1, M6, integral_limit=1.5)
    np.testing.assert_allclose(st.integral[0], 0.5, rtol=1e-12)


# --- joint PD ---------------------------------------------------------------------------------
def test_joint_pd():
    g = JointGains(kp=2000.0, kd=100.0, tau_max=500.0)
    q = np.array([0.1, -0.05, 0.0, 0.0, 0.01, 0, 0, 0])
    qd = np.array([0.1, 0.0, 0.0, 0.1, 0.0, 0, 0, 0])
    q_dot = np.array([0.0, 0.1, -0.2, 0.0, 0.0, 0, 0, 0.5])
    tau = joint_pd(g, q, q_dot, qd)
    np.testing.assert_allclose(tau, -2000 * (q - qd) - 100 * q_dot, rtol=1e-12)
    # saturation at the motor limit, both signs
    tau = joint_pd(g, np.array([1.0, -1.0] + [0] * 6), np.zeros(8), np.zeros(8))
    np.testing.assert_array_equal(tau[:2], [-500.0, 500.0])
    # a moving setpoint: damping acts on the rate error
    tau = joint_pd(g, qd, np.full(8, 0.3), qd, np.full(8, 0.3))
    np.testing.assert_allclose(tau, 0.0, atol=1e-12)


def test_joint_pd_rejects_non_finite_target():
    g = JointGains(1.0, 1.0, 1.0)
    with pytest.raises(NonFiniteError):
        joint_pd(g, np.zeros(8), np.zeros(8), np.r_[np.nan, np.zeros(7)])


def test_joint_gains_from_spec(rm):
    g = JointGains.from_spec(rm.spec.control)
    c = rm.spec.control
    assert (g.kp, g.kd, g.tau_max) == (c.joint_kp_nm_rad, c.joint_kd_nms_rad, c.joint_max_torque_nm)


# --- closed loops ---------------------------------------------------------------------------
def test_station_keeping_with_pose_pid(rm, plant):
    """Straight shape, 0.5 m north of the setpoint with 5 deg yaw error: pose PID (eq. 3.13)
    -> direction-preserving allocation -> thrusters, joint PD holding the shape, 60 s."""
    spec = rm.spec
    pg = PoseGains.from_spec(spec.control)
    jg = JointGains.from_spec(spec.control)
    W = np.asarray(spec.control.allocation_weights)
    u_max, alive = plant.thrusters.max_thrust_n, plant.thrusters.alive
    yaw0 = math.radians(5.0)
    state = plant.initial_state(rm.configuration([0.5, 0, 0], _quat_axis_angle([0, 0, 1], yaw0), rm.straight()))
    p_d, q_d = np.zeros(3), np.array([1.0, 0, 0, 0])
    ctrl = PosePIDState.initial()
    z6 = np.zeros(6)
    qj_d = rm.straight()
    n = int(round(60.0 / plant.dt))
    max_thrust = 0.0
    for _ in range(n):
        e = pose_error_body(state.p_n, state.quat_wxyz, p_d, q_d)
        M6, ff, B6 = plant.control_terms(state.q, z6)
        tau, ctrl = pose_pid(pg, ctrl, e, state.nu, z6, plant.dt, M6, ff)
        u = allocate_bounded(B6, tau, u_max, alive, W, preserve_direction=True).thrust
        max_thrust = max(max_thrust, float(np.abs(u).max()))
        state = plant.step(state, u, joint_pd(jg, state.q_joints, state.q_joints_dot, qj_d))
    assert state.t == pytest.approx(60.0)
    e = pose_error_body(state.p_n, state.quat_wxyz, p_d, q_d)
    # measured at 60 s: 2.1 cm and 0.58 deg (the yaw error overshoots to about -1.4 deg at 40 s)
    assert np.linalg.norm(state.p_n - p_d) < 0.05
    assert abs(math.degrees(e[5])) < 1.0
    assert max_thrust <= u_max.max()
    # roll and pitch stay small throughout the correction
    assert np.abs(np.degrees(e[3:5])).max() < 1.0


def test_joint_pd_holds_a_shape_change(rm, plant):
    """Command straight -> U-shape at t = 0 with zero thrust: after 10 s the joints are
    within 1 deg and B(q) follows the shape."""
    jg = JointGains.from_spec(rm.spec.control)
    qj_d = rm.u_shape()
    state = plant.initial_state(rm.configuration(q_joints=rm.straight()))
    zero = np.zeros(plant.thrusters.n)
    for _ in range(int(round(10.0 / plant.dt))):
        state = plant.step(state, zero, joint_pd(jg, state.q_joints, state.q_joints_dot, qj_d))
    err_deg = np.degrees(np.abs(state.q_joints - qj_d))
    assert err_deg.max() < 1.0  # measured 0.46 deg (steady restoring torque against the PD)
    z6 = np.zeros(6)
    _, _, B_final = plant.control_terms(state.q, z6)
    _, _, B_exact = plant.control_terms(rm.configuration(state.p_n, state.quat_wxyz, qj_d), z6)
    _, _, B_straight = plant.control_terms(rm.configuration(q_joints=rm.straight()), z6)
    rel = np.linalg.norm(B_final - B_exact) / np.linalg.norm(B_exact)
    assert rel < 1e-2  # measured 0.0084
    assert np.linalg.norm(B_final - B_exact) < 0.02 * np.linalg.norm(B_straight - B_exact)


# --- compiled forms (control.compiled): the Python functions above are the reference ---------
def _random_quat(rng):
    q = rng.standard_normal(4)
    return q / np.linalg.norm(q)


def test_compiled_speed_pid_matches_the_reference(rm, M6):
    from seasnake.control.compiled import speed_pid_nb

    g = SpeedGains.from_spec(rm.spec.control)
    rng = np.random.default_rng(1)
    st, x, out = SpeedPIDState.initial(), np.zeros(13), np.empty(6)
    for k in range(50):
        nu_cmd, nu, ff = rng.standard_normal(6), rng.standard_normal(6), rng.standard_normal(6)
        use_ff = k % 3 != 0
        tau, st = speed_pid(g, st, nu_cmd, nu, 0.02, M6, ff if use_ff else None)
        speed_pid_nb(g.kp, g.ki, g.kd, x, nu_cmd, nu, 0.02, M6, ff, use_ff, out)
        np.testing.assert_allclose(out, tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(x[:6], st.integral, rtol=1e-12, atol=1e-15)


def test_compiled_path_control_matches_the_reference(rm, M6):
    from seasnake.control.compiled import path_control_nb
    from seasnake.control.path import PathControlState, PathGains, path_control

    g = PathGains.from_spec(rm.spec.control)
    gv = np.array([g.kp_u, g.ki_u, g.kp_att, g.ki_att, g.kd_att, g.kv_lateral, 1.0])
    rng = np.random.default_rng(2)
    st, x, out = PathControlState.initial(), np.zeros(4), np.empty(6)
    for _ in range(60):  # large errors: the integrals reach their clamp
        qd, q = _random_quat(rng), _random_quat(rng)
        nu, v_r, ff = rng.standard_normal(6), rng.standard_normal(3), rng.standard_normal(6)
        u_d = float(rng.uniform(0, 1))
        tau, st = path_control(g, st, u_d, qd, q, nu, 0.5, M6, ff, v_r=v_r)
        path_control_nb(gv, x, u_d, qd, q, nu, v_r, 0.5, M6, ff, out)
        np.testing.assert_allclose(out, tau, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(x, [st.integral_u, *st.integral_att], rtol=1e-12, atol=1e-15)
    assert np.any(np.abs(x) == 1.0)


@pytest.mark.parametrize("error_limit", [None, (0.5, 0.3)])
def test_compiled_pose_pid_matches_the_reference(rm, M6, error_limit):
    from seasnake.control.compiled import pose_pid_nb

    g = PoseGains.from_spec(rm.spec.control)
    lim = np.array([2.0, *(error_limit or (0.0, 0.0))])
    rng = np.random.default_rng(3)
    st, x, a = PosePIDState.initial(), np.zeros(6), np.empty(6)
    for _ in range(40):
        e, nu, nu_d = 2 * rng.standard_normal(6), rng.standard_normal(6), rng.standard_normal(6)
        tau, st = pose_pid(g, st, e, nu, nu_d, 0.3, M6, None, error_limit=error_limit)
        pose_pid_nb(g.kp, g.ki, g.kd, lim, x, e.copy(), nu, nu_d, 0.3, a)
        np.testing.assert_allclose(M6 @ a, tau, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(x, st.integral, rtol=1e-12, atol=1e-15)


def test_compiled_joint_pd_matches_the_reference():
    from seasnake.control.compiled import joint_pd_nb

    g = JointGains(kp=2000.0, kd=100.0, tau_max=500.0)
    rng = np.random.default_rng(4)
    out = np.empty(8)
    for _ in range(20):
        q, qd, q_dot = 0.3 * rng.standard_normal(8), 0.3 * rng.standard_normal(8), rng.standard_normal(8)
        joint_pd_nb(g.kp, g.kd, g.tau_max, q, q_dot, qd, out)
        np.testing.assert_array_equal(out, joint_pd(g, q, q_dot, qd))


@pytest.mark.parametrize("failed", [(), (7,)])
def test_compiled_allocation_matches_the_reference(rm, failed):
    from seasnake.control.allocation import allocate_pinv
    from seasnake.control.compiled import allocate_nb

    plant = Plant.create(rm, failed)
    tb = plant.thrusters
    w = np.asarray(rm.spec.control.allocation_weights, float)
    _, _, B6 = plant.control_terms(rm.configuration(q_joints=rm.u_shape()), np.zeros(6))
    rng = np.random.default_rng(5)
    u, err = np.empty(tb.n), np.empty(6)
    for scale in (1.0, 30.0, 300.0):  # feasible, partly saturated, far outside the envelope
        tau = scale * rng.standard_normal(6)
        ref = allocate_bounded(B6, tau, tb.max_thrust_n, tb.alive, w, preserve_direction=True, u_min=tb.min_thrust_n)
        allocate_nb(0, B6, tau, tb.min_thrust_n, tb.max_thrust_n, tb.alive, w * w, u, err)
        np.testing.assert_array_equal(u, ref.thrust)
        np.testing.assert_allclose(err, ref.error, rtol=1e-12, atol=1e-12)
        pinv = np.clip(allocate_pinv(B6, tau, tb.alive), tb.min_thrust_n, tb.max_thrust_n)
        allocate_nb(1, B6, tau, tb.min_thrust_n, tb.max_thrust_n, tb.alive, w * w, u, err)
        np.testing.assert_allclose(u, pinv, rtol=1e-12, atol=1e-11)


def test_compiled_quaternion_of_a_rotation_matches_pinocchio():
    import pinocchio as pin

    from seasnake.control.compiled import R_to_quat_nb

    rng = np.random.default_rng(6)
    out = np.empty(4)
    # random rotations and half turns (trace < 0: the branch on the largest diagonal entry)
    Rs = [quat_to_R(_random_quat(rng)) for _ in range(50)]
    Rs += [np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])]
    for R in Rs:
        R_to_quat_nb(R, out)
        qq = pin.Quaternion(R)
        np.testing.assert_allclose(out, [qq.w, qq.x, qq.y, qq.z], atol=1e-15)
