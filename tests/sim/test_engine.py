"""The compiled engine (sim.engine) against a Python loop built from the reference functions,
and its mechanics: events that split the compiled loop change nothing, determinism, the
guard's stops and messages, monitors at their own rates, the estimator slot, buffer growth."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from seasnake.control.allocation import allocate_bounded
from seasnake.control.joint import JointGains, joint_pd
from seasnake.control.pose import PoseGains, PosePIDState, pose_error_body, pose_pid
from seasnake.control.speed import SpeedGains, SpeedPIDState, joystick_to_nu_cmd, speed_pid
from seasnake.physics.current import CurrentParams, CurrentState, current_step, current_velocity_ned
from seasnake.sim.engine import ShapeSchedule, simulate
from seasnake.sim.guard import LoopGuard
from seasnake.sim.joystick import JoystickSegment
from seasnake.sim.laws import JoystickController, StationController

CURRENT = CurrentParams(mean_speed_m_s=0.2, std_m_s=0.05, time_constant_s=20.0, beta_rad=0.7)
SCHEDULE = (JoystickSegment(0.2, 1.2, (0.6, 0.0, 0.3, -0.4)), JoystickSegment(1.5, 3.0, (0.0, 0.5, 0.0, 0.0)))


def python_joystick_loop(plant, schedule, n, state, qd, current, seed):
    """The closed loop written with the Python reference functions (no saturation)."""
    spec = plant.robot.spec
    sg, jg, tb = SpeedGains.from_spec(spec.control), JointGains.from_spec(spec.control), plant.thrusters
    w = np.asarray(spec.control.allocation_weights)
    rng, cur, pid = np.random.default_rng(seed), CurrentState.initial(current), SpeedPIDState.initial()
    seg_nu = [(s, joystick_to_nu_cmd(sg.k_js, np.asarray(s.command))) for s in schedule]
    rows = []
    for i in range(n):
        t = state.t
        nu_cmd = next((v for s, v in seg_nu if s.t_start_s <= t < s.t_end_s), np.zeros(6))
        M6, ff, B6 = plant.control_terms(state.q, nu_cmd)
        tau, pid = speed_pid(sg, pid, nu_cmd, state.zeta[:6], plant.dt, M6, ff)
        u = allocate_bounded(B6, tau, tb.max_thrust_n, tb.alive, w, preserve_direction=True, u_min=tb.min_thrust_n).thrust
        tau_j = joint_pd(jg, state.q[7:], state.zeta[6:], qd)
        rows.append((t, state.q, state.zeta, tau, u))
        v_c = current_velocity_ned(current, cur.speed_m_s)
        cur = current_step(current, cur, plant.dt, rng)
        if i < n - 1:
            state = plant.step(state, u, tau_j, v_c)
    return [np.array(c) for c in zip(*rows)]


def fly(plant, robot, duration_s=3.0, **kw):
    ctrl = JoystickController(plant, SCHEDULE, saturate=False)
    state0 = plant.initial_state(robot.configuration(q_joints=robot.straight()))
    return simulate(plant, ctrl, duration_s, state0=state0, disturbance=CURRENT, seed=4, **kw)


def test_engine_equals_the_python_loop(robot, plant):
    """Joystick law + allocation + joint PD + Gauss-Markov current: rows equal to 1e-12."""
    tr = fly(plant, robot)
    t, q, zeta, tau, u = python_joystick_loop(
        plant, SCHEDULE, len(tr.t), plant.initial_state(robot.configuration(q_joints=robot.straight())),
        robot.straight(), CURRENT, 4,
    )
    assert len(tr.t) == int(round(3.0 / plant.dt)) + 1
    np.testing.assert_allclose(tr.t, t, atol=1e-12)
    for a, b in ((tr.q, q), (tr.zeta, zeta), (tr.tau_c, tau), (tr.thrust_cmd, u)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert np.abs(tr.p_n[-1] - tr.p_n[0]).max() > 0.05  # it moved: the comparison is not vacuous


class EveryStep:
    """A monitor sampled at every control step (splits the compiled loop into one-step calls)."""

    name = "speed"

    def __init__(self, period_s):
        self.period_s = period_s

    def sample(self, t_s, state):
        return float(np.linalg.norm(state.zeta[:3]))


def test_events_do_not_change_the_trajectory_and_monitors_keep_their_rates(robot, plant):
    """A run cut into one-step calls of the compiled loop (a monitor at every step: the block
    draws of the current's normals restart each time) equals the uncut run bit for bit; a
    monitor at 0.1 s samples every fifth row, before that row's control."""
    whole = fly(plant, robot)
    cut = fly(plant, robot, monitors=(EveryStep(plant.dt),))
    slow = fly(plant, robot, monitors=(EveryStep(0.1),))
    for k in ("q", "zeta", "tau_c", "thrust_cmd", "thrust"):
        np.testing.assert_array_equal(getattr(cut, k), getattr(whole, k))
        np.testing.assert_array_equal(getattr(slow, k), getattr(whole, k))
    m = slow.monitors["speed"]
    np.testing.assert_array_equal(m.t, whole.t[::5])
    np.testing.assert_array_equal(m.values, [np.linalg.norm(z[:3]) for z in whole.zeta[::5]])
    assert len(cut.monitors["speed"].t) == len(whole.t)


def test_deterministic_per_seed(robot, plant):
    a, b = fly(plant, robot), fly(plant, robot)
    np.testing.assert_array_equal(a.q, b.q)
    ctrl = JoystickController(plant, SCHEDULE, saturate=False)
    c = simulate(plant, ctrl, 3.0, state0=plant.initial_state(robot.configuration()), disturbance=CURRENT, seed=5)
    assert np.abs(c.q - a.q).max() > 1e-6  # another seed, another current


def test_guard_cancel_and_divergence_stop_with_the_guards_messages(robot, plant):
    # cancel: polled every 0.5 s, asked from t > 1.1 s: stops at the 1.5 s poll, rows before it kept
    tr = fly(plant, robot, guard=LoopGuard(poll=lambda t: t > 1.1))
    assert tr.stop_reason == "cancelled" and len(tr.t) == 75
    # divergence, checked in the compiled loop: a body already spinning past 20 rad/s
    ctrl = JoystickController(plant, (), saturate=False)
    zeta = np.zeros(robot.nv)
    zeta[5] = 25.0
    state0 = plant.initial_state(robot.configuration(), zeta)
    guard = LoopGuard()
    tr = simulate(plant, ctrl, 2.0, state0=state0, guard=guard)
    assert len(tr.t) == 0 and tr.stop_reason == guard.check(state0)
    assert tr.stop_reason.startswith("diverged: |v| = 0 m/s, max rate = 25 rad/s")
    # a step that overflows (no guard): the row before it is kept, worded as guarded_step does
    zeta = np.zeros(robot.nv)
    zeta[0] = 1e150
    tr = simulate(plant, ctrl, 2.0, state0=plant.initial_state(robot.configuration(), zeta))
    assert len(tr.t) == 1 and tr.stop_reason == "diverged: non-finite state: integration diverged at t = 0.020 s"
    assert tr.final_state.t == 0.0 and tr.final_state.zeta[0] == 1e150  # the state it could not leave


def test_the_controller_reads_the_estimate_not_the_plant(robot, plant):
    """Estimator slot: a truthful estimator changes nothing; one that reports a surge 0.1 m/s
    too fast makes the speed PID's first wrench M6 K_p (nu_cmd - nu_hat) + tau_ff."""

    class Biased:
        def __init__(self, bias):
            self.bias = bias

        def update(self, t, name, value):
            pass

        def estimate(self, state):
            return state.q, state.zeta + self.bias

    truth = fly(plant, robot)
    same = fly(plant, robot, estimator=Biased(np.zeros(robot.nv)))
    np.testing.assert_array_equal(same.q, truth.q)
    bias = np.zeros(robot.nv)
    bias[0] = 0.1
    biased = fly(plant, robot, estimator=Biased(bias))
    sg = SpeedGains.from_spec(robot.spec.control)
    M6, ff, _ = plant.control_terms(biased.q[0], np.zeros(6))
    expected = M6 @ (sg.kp * (np.zeros(6) - bias[:6])) + ff
    np.testing.assert_allclose(biased.tau_c[0], expected, rtol=1e-12, atol=1e-12)


def test_sensors_feed_the_estimator_at_their_own_rate(robot, plant):
    """A sensor at 0.1 s: measured every fifth row (before its control), handed to the
    estimator by name; the estimator is asked at every row."""

    class Depth:
        name, period_s = "depth", 0.1

        def measure(self, t_s, state):
            return float(state.q[2])

    class Log:
        def __init__(self):
            self.got, self.asked = [], 0

        def update(self, t, name, value):
            self.got.append((t, name, value))

        def estimate(self, state):
            self.asked += 1
            return state.q, state.zeta

    log = Log()
    tr = fly(plant, robot, sensors=(Depth(),), estimator=log)
    assert [g[1] for g in log.got] == ["depth"] * len(tr.t[::5])
    np.testing.assert_array_equal([g[0] for g in log.got], tr.t[::5])
    np.testing.assert_array_equal([g[2] for g in log.got], tr.q[::5, 2])
    assert log.asked == len(tr.t)


def test_buffers_grow_past_their_first_capacity(robot, plant):
    """4096 rows are allocated first; a longer run doubles them and trims the result."""
    ctrl = JoystickController(plant, (), saturate=False)
    tr = simulate(plant, ctrl, 90.0, state0=plant.initial_state(robot.configuration()))
    assert len(tr.t) == 4501 and tr.q.shape == (4501, robot.nq)
    np.testing.assert_allclose(np.diff(tr.t), plant.dt, atol=1e-9)
    assert np.all(np.isfinite(tr.q)) and np.abs(tr.q[:, :3]).max() < 0.5  # at rest, held
    np.testing.assert_array_equal(tr.final_state.q, tr.q[-1])
    assert tr.final_state.t == pytest.approx(90.0)


def test_shape_schedule_as_a_compiled_table_equals_a_python_callable(robot, plant):
    """A joint schedule as a ShapeSchedule (compiled) and as a plain callable (Python, every
    step) give the same run; mission time = offset + segment time."""
    sched = ShapeSchedule(np.array([11.0]), np.stack([robot.straight(), robot.u_shape()]), offset_s=10.0)
    a = fly(plant, robot, duration_s=2.0, shape=sched)
    b = fly(plant, robot, duration_s=2.0, shape=lambda t: robot.straight() if 10.0 + t < 11.0 else robot.u_shape())
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.joint_torque, b.joint_torque)
    assert np.abs(a.joint_torque[-1]).max() > 1.0  # the shape change reached the joint PD


def test_station_law_equals_the_python_pose_pid(robot, plant):
    """sim.laws.station_law at random states against pinocchio frames + pose_error_body +
    pose_pid (the Python station-keeping step), controlled link 3 and the head."""
    from seasnake.sim.laws import station_law

    rng = np.random.default_rng(8)
    q_d = robot.configuration(q_joints=robot.u_shape())
    pg = PoseGains.from_spec(robot.spec.control)
    data = robot.model.createData()
    for link in (3, 1):
        ctrl = StationController(plant, q_d, link)
        fid = robot.link_frame_ids[link - 1]
        pin.framesForwardKinematics(robot.model, data, q_d)
        X_WF_d = data.oMf[fid].copy()
        qd_w = pin.Quaternion(X_WF_d.rotation)
        pst, x = PosePIDState.initial(), np.zeros(6)
        for _ in range(10):
            q = robot.configuration(rng.normal(0, 0.4, 3), _unit(rng.standard_normal(4)), robot.u_shape() + rng.normal(0, 0.1, 8))
            zeta = rng.normal(0, 0.2, robot.nv)
            pin.framesForwardKinematics(robot.model, data, q)
            X_WF = data.oMf[fid]
            X_HF = data.oMi[1].actInv(X_WF)
            qq = pin.Quaternion(X_WF.rotation)
            e = pose_error_body(X_WF.translation, [qq.w, qq.x, qq.y, qq.z], X_WF_d.translation, [qd_w.w, qd_w.x, qd_w.y, qd_w.z])
            M6, ff, B6 = plant.control_terms(q, np.zeros(6))
            tau, pst = pose_pid(pg, pst, e, X_HF.inverse().action @ zeta[:6], np.zeros(6), 0.02, M6 @ X_HF.action, ff, error_limit=(0.5, 0.3))
            nu_cmd, tau_c, B, row = np.empty(6), np.empty(6), np.empty_like(B6), np.empty(3)
            station_law(ctrl.params, x, q, zeta, np.zeros(3), 0.0, 0.02, plant._chain, plant.kernel_work(), nu_cmd, tau_c, B, row)
            np.testing.assert_allclose(tau_c, tau, rtol=1e-10, atol=1e-9)
            np.testing.assert_allclose(row, X_WF.translation, atol=1e-12)
            np.testing.assert_allclose(x, pst.integral, atol=1e-12)
            np.testing.assert_array_equal(B, B6)


def _unit(v):
    return v / np.linalg.norm(v)


def test_shape_schedule_from_changes_takes_the_last_change_at_or_before_t(robot):
    """Unsorted changes, two at the same time (the later one in the list wins, as a stable
    sort then searchsorted(side='right') gives), the base before the first."""
    a, b, c = robot.straight(), robot.u_shape(), 0.5 * robot.u_shape()
    s = ShapeSchedule.from_changes(a, [(20.0, b), (10.0, c), (20.0, a + 0.1)])
    np.testing.assert_array_equal(s(9.999), a)
    np.testing.assert_array_equal(s(10.0), c)
    np.testing.assert_array_equal(s(19.0), c)
    np.testing.assert_array_equal(s(20.0), a + 0.1)
    np.testing.assert_array_equal(s.shifted(15.0)(5.0), a + 0.1)
    with pytest.raises(Exception, match="desired joint angles"):
        ShapeSchedule.from_changes(a, [(1.0, np.full_like(a, np.nan))])


def test_saturation_events_read_the_estimate_the_law_compares(robot, plant):
    """saturate=True with an estimator 0.05 rad off in every joint: the law compares the
    ESTIMATED joints with those the saturation was computed at, so on_event gets the estimate
    (given the truth, the row would ask again forever); the run finishes with every row."""

    class JointBias:
        def update(self, t, name, value):
            pass

        def estimate(self, state):
            q = state.q.copy()
            q[7:] += 0.05
            return q, state.zeta

    ctrl = JoystickController(plant, SCHEDULE, saturate=True)
    state0 = plant.initial_state(robot.configuration(q_joints=robot.straight()))
    tr = simulate(plant, ctrl, 3.0, state0=state0, estimator=JointBias())
    assert tr.stop_reason is None and len(tr.t) == round(3.0 / plant.dt) + 1
    assert ctrl.params[6][0] >= 0  # a saturation was computed


def test_no_monitor_sample_at_a_row_the_guard_refuses(robot, plant):
    """A guard without poll and a start spinning at 25 rad/s: the divergence check runs before
    the monitors, so no row and no monitor sample."""
    ctrl = JoystickController(plant, (), saturate=False)
    zeta = np.zeros(robot.nv)
    zeta[5] = 25.0
    state0 = plant.initial_state(robot.configuration(), zeta)
    guard = LoopGuard()
    tr = simulate(plant, ctrl, 2.0, state0=state0, guard=guard, monitors=(EveryStep(0.1),))
    assert len(tr.t) == 0 and tr.stop_reason == guard.check(state0)
    assert len(tr.monitors["speed"].t) == 0
