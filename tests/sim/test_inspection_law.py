"""sim.inspection_law: every compiled piece against the Python it replaces (guidance, control,
Pinocchio kinematics, the plant), to ~1e-12."""

import math

import numpy as np
import pinocchio as pin
import pytest

from seasnake.control.allocation import allocate_bounded
from seasnake.control.joint import JointGains, joint_pd
from seasnake.control.pose import PoseGains, PosePIDState, pose_error_body, pose_pid, quat_to_R
from seasnake.guidance.trajectory import BodyTrack, PolylineTrajectory
from seasnake.guidance.wall_follow import WallFollowParams, WallFollowState, camera_reference, facing_attitude
from seasnake.physics.simulator import State
from seasnake.sim import inspection_law as law
from seasnake.sim.inspection import along_wall_rotation
from seasnake.sim.pipeline import UTurnReference

RNG = np.random.default_rng(12)


def random_R(rng=RNG) -> np.ndarray:
    q = rng.normal(size=4)
    return pin.Quaternion(*(q / np.linalg.norm(q))).toRotationMatrix()


def wxyz(R) -> np.ndarray:
    qq = pin.Quaternion(R)
    return np.array([qq.w, qq.x, qq.y, qq.z])


def test_quaternion_of_a_rotation_is_pinocchios_up_to_sign():
    out = np.zeros(4)
    # random rotations and rotations near 180 deg about each axis (negative trace branches)
    Rs = [random_R() for _ in range(300)]
    Rs += [pin.AngleAxis(math.pi - 1e-3 * k, np.eye(3)[a]).toRotationMatrix() for a in range(3) for k in range(3)]
    for R in Rs:
        law.R_to_quat_nb(R, out)
        ref = wxyz(R)
        assert np.array_equal(out, ref)  # bit for bit (the same branch, the same sums)
        Rb = law._quat_xyzw_to_R(out[1], out[2], out[3], out[0])
        np.testing.assert_allclose(Rb, quat_to_R(out), atol=0, rtol=0)
        np.testing.assert_allclose(Rb, R, atol=1e-14)


def test_along_wall_and_facing_frames_match_the_python():
    R, Rf = np.zeros((3, 3)), np.zeros((3, 3))
    for _ in range(300):
        a = RNG.normal(size=3)
        a /= np.linalg.norm(a)
        law.along_wall_into(a, R)
        np.testing.assert_allclose(R, along_wall_rotation(a), atol=1e-15)
        assert law.facing_into(a, Rf)
        np.testing.assert_allclose(Rf, quat_to_R(facing_attitude(a)), atol=1e-14)
    assert not law.facing_into(np.array([0.0, 0.0, 1.0]), Rf)


def test_link_in_head_is_pinocchio_forward_kinematics_bit_for_bit(robot, plant):
    data = robot.model.createData()
    parent, E, r, axis = plant._args[:4]
    R, p = np.zeros((3, 3)), np.zeros(3)
    for link in range(2, robot.spec.n_links + 1):
        body = robot.link_joint_ids[link - 1] - 1
        X_JL = robot.X_JL[link - 1]
        for _ in range(20):
            qj = RNG.uniform(-1.0, 1.0, robot.n_joints)
            q = robot.configuration(RNG.normal(size=3) * 30.0, wxyz(random_R()), qj)
            pin.framesForwardKinematics(robot.model, data, q)
            X = data.oMi[1].actInv(data.oMf[robot.link_frame_ids[link - 1]])
            law.link_in_head_into(q, parent, E, r, axis, body, np.array(X_JL.rotation), np.array(X_JL.translation), R, p)
            # bit for bit: the closed loop turns a last-bit difference into millimetres
            assert np.array_equal(R, X.rotation) and np.array_equal(p, X.translation)


def test_pose_error_matches_control_pose():
    """(the PID itself is control.compiled.pose_pid_nb, tested with the engine)"""
    out = np.zeros(6)
    for k in range(200):
        p, pd = RNG.normal(size=3), RNG.normal(size=3)
        qa, qd = wxyz(random_R()), wxyz(random_R())
        law.pose_error_into(p, qa, pd, qd, out)
        np.testing.assert_allclose(out, pose_error_body(p, qa, pd, qd), atol=1e-14)


def _times(duration):
    return np.r_[-1.0, 0.0, np.linspace(0.0, duration + 10.0, 397), duration, duration - 1e-9]


def test_polyline_and_body_track_samplers_match_the_trajectories():
    pts = np.cumsum(RNG.normal(size=(30, 3)) * [3.0, 3.0, 0.3], axis=0)
    tr = PolylineTrajectory(pts, 0.4)
    ts = _times(tr.duration_s)
    P, V, Ra = np.zeros((len(ts), 3)), np.zeros((len(ts), 3)), np.zeros((len(ts), 3, 3))
    law.polyline_sample(tr.points_n, tr._cum, tr.speed_m_s, ts, P, V)
    for k, t in enumerate(ts):
        p, v = tr.at(t)
        np.testing.assert_allclose(P[k], p, atol=1e-13)
        np.testing.assert_allclose(V[k], v, atol=1e-15)
    bt = BodyTrack(tr, np.array([1.2, 0.1, 0.7]), window_s=4.0)
    law.body_track_sample(pts, tr._cum, tr.speed_m_s, bt.offset_F, bt.window_s, ts, P, V, Ra)
    for k, t in enumerate(ts):
        p, v = bt.at(t)
        np.testing.assert_allclose(P[k], p, atol=1e-13)
        np.testing.assert_allclose(V[k], v, atol=1e-15)
        np.testing.assert_allclose(Ra[k], bt.attitude(t), atol=1e-15)


def test_uturn_sampler_matches_both_references():
    s = np.linspace(0.0, 30.0, 61)
    track = np.column_stack([s, 2.0 * np.sin(s / 10.0), np.full_like(s, 15.0)])
    ref = UTurnReference(track, 0.2, turn_s=60.0)
    for r, cap in ((ref, math.inf), (ref.first_pass(), ref.pass_s)):
        ts = _times(ref.duration_s)
        ts = np.r_[ts, ref.pass_s, ref.pass_s + ref.turn_s, ref.pass_s + 0.5 * ref.turn_s]
        P, V, Ra = np.zeros((len(ts), 3)), np.zeros((len(ts), 3)), np.zeros((len(ts), 3, 3))
        law.uturn_sample(ref._P, ref._cum, ref.speed_m_s, ref.turn_s, ref.tangent_window_m, cap, ts, P, V, Ra)
        for k, t in enumerate(ts):
            p, v = r.at(t)
            np.testing.assert_allclose(P[k], p, atol=1e-13)
            np.testing.assert_allclose(V[k], v, atol=1e-15)
            np.testing.assert_allclose(Ra[k], r.attitude(t), atol=1e-14)


# ----------------------------------------------------------------------- the whole step


def python_target(mode, wall, wf, p_ref, axis_ref, R_att, X_HF_d, offset):
    """The head target as sim.inspection formed it before it was compiled."""
    p_cam, axis = camera_reference(wall, wf, p_ref, axis_ref) if wall is not None else (p_ref, axis_ref)
    if mode == law.MODE_ATTITUDE:
        quat = wxyz(R_att @ X_HF_d.rotation.T)
    elif mode == law.MODE_ALONG_WALL:
        quat = wxyz(along_wall_rotation(axis) @ X_HF_d.rotation.T)
    else:
        quat = facing_attitude(axis)
    return p_cam - quat_to_R(quat) @ offset, quat


def python_step(plant, robot, pst, q, zeta, Omega, target, v_ref, X_HF_d, qd, v_c):
    """One control step as sim.inspection ran it in Python (Pinocchio SE3, control.pose,
    allocate_bounded, joint_pd, plant.step)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    X_HF = data.oMi[1].actInv(data.oMf[robot.link_frame_ids[2]])
    p_d, quat_d = target
    X_WF = pin.XYZQUATToSE3(q[:7]) * X_HF
    X_WF_d = pin.SE3(quat_to_R(quat_d), p_d) * X_HF_d
    nu_F = X_HF.inverse().action @ zeta[:6]
    nu_F_d = np.concatenate([X_WF_d.rotation.T @ v_ref, np.zeros(3)])
    M6, tau_ff, B6 = plant.control_terms(q, X_HF.action @ nu_F_d)
    e_F = pose_error_body(X_WF.translation, wxyz(X_WF.rotation), X_WF_d.translation, wxyz(X_WF_d.rotation))
    tau, pst = pose_pid(PoseGains.from_spec(robot.spec.control), pst, e_F, nu_F, nu_F_d, plant.dt, M6 @ X_HF.action, tau_ff, error_limit=(0.5, 0.3))
    tb = plant.thrusters
    res = allocate_bounded(B6, tau, tb.max_thrust_n, tb.alive, np.asarray(robot.spec.control.allocation_weights), preserve_direction=True, u_min=tb.min_thrust_n)
    tau_j = joint_pd(JointGains.from_spec(robot.spec.control), q[7:], zeta[6:], qd)
    st = plant.step(State(0.0, q, zeta, Omega), res.thrust, tau_j, v_c)
    return st, pst, res, e_F, X_HF.action @ nu_F_d


@pytest.mark.parametrize("mode", [law.MODE_ALONG_WALL, law.MODE_ATTITUDE, law.MODE_FACING])
def test_law_steps_match_the_python_loop(robot, plant, mode):
    """Five steps of inspection_law (a sensed plane; in MODE_ATTITUDE a Python attitude through
    the law's reference event; a slowed pattern clock) against the Python step: wrench, B(q),
    reference twist, PID integral and pattern clock bit for bit (1e-12 in MODE_FACING, whose
    Python uses scipy's quaternion). The state is advanced by the plant with the Python
    allocation (the engine's part, tested there)."""
    from seasnake.sim.inspection import InspectionController, InspectionSettings

    qd = np.asarray(robot.u_shape(), float)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q_joints=qd))
    X_HF_d = data.oMi[1].actInv(data.oMf[robot.link_frame_ids[2]])
    cam = np.asarray(robot.spec.geometry.camera_position_m, float)
    wall = WallFollowParams(standoff_m=2.0)
    n_wall = np.array([0.1, -0.99, 0.05])
    n_wall /= np.linalg.norm(n_wall)
    wf = WallFollowState(n_wall, -10.0, 0.0)
    tr = PolylineTrajectory(np.array([[0.0, 7.0, 10.0], [20.0, 7.5, 11.0]]), 0.3)
    R_att = random_R()
    axis_ref = np.array([0.0, 1.0, 0.0])
    settings = InspectionSettings(
        qd, axis_ref=lambda t: axis_ref, wall=None if mode == law.MODE_ATTITUDE else wall,
        attitude_ref=(lambda t: R_att) if mode == law.MODE_ATTITUDE else None, body_along_wall=mode != law.MODE_FACING,
    )
    ctrl = InspectionController(plant, tr, settings, X_HF_d, t_end_s=100.0)
    ctrl.set_wall(wf)
    dt, rate = plant.dt, 0.8
    ctrl.x[:3] = 1.0, rate, rate
    target0 = python_target(mode, settings.wall, wf, tr.at(1.0)[0], axis_ref, R_att, X_HF_d, cam)
    q0 = robot.configuration(target0[0] + [0.05, -0.1, 0.02], target0[1], qd + 0.02)
    st = State(0.0, q0, RNG.normal(size=robot.nv) * 0.05, RNG.uniform(-30, 30, plant.thrusters.n))
    pst = PosePIDState(ctrl.x[3:9].copy())
    nu_cmd, tau_c, B6, row = np.zeros(6), np.zeros(6), np.zeros((6, plant.thrusters.n)), np.zeros(1)
    events = 0
    for k in range(5):
        t_ref = ctrl.x[0]
        while (code := law.inspection_law(ctrl.params, ctrl.x, st.q, st.zeta, np.zeros(3), st.t, dt, plant._args,
                                          nu_cmd, tau_c, B6, row)) == 2:
            ctrl.on_event(st, st.t)  # the attitude (Python) at this t_ref
            events += 1
        assert code == 0 and row[0] == t_ref and ctrl.x[0] == t_ref + dt * rate
        p_ref, v_ref = tr.at(t_ref)
        target = python_target(mode, settings.wall, wf, p_ref, axis_ref, R_att, X_HF_d, cam)
        nxt, pst, res, _, nu_py = python_step(plant, robot, pst, st.q, st.zeta, st.Omega, target, v_ref * rate, X_HF_d, qd, np.zeros(3))
        if mode == law.MODE_FACING:  # scipy's matrix-to-quaternion in facing_attitude: not bitwise
            np.testing.assert_allclose(tau_c, res.tau, rtol=1e-12, atol=1e-10)
            np.testing.assert_allclose(nu_cmd, nu_py, atol=1e-14)
            np.testing.assert_allclose(ctrl.x[3:9], pst.integral, atol=1e-14)
        else:  # the same operations as the Python loop: the same bits
            assert np.array_equal(nu_cmd, nu_py), (k, nu_cmd - nu_py)
            assert np.array_equal(ctrl.x[3:9], pst.integral), (k, ctrl.x[3:9] - pst.integral)
            assert np.array_equal(tau_c, res.tau), (k, tau_c - res.tau)
        assert np.array_equal(B6, plant.control_terms(st.q, nu_py)[2]) or mode == law.MODE_FACING
        st = State(st.t + dt, nxt.q, nxt.zeta, nxt.Omega)
    assert events == (5 if mode == law.MODE_ATTITUDE else 0)


def test_law_finishes_at_the_pattern_end_and_asks_python_for_non_finite_errors(robot, plant):
    from seasnake.sim.inspection import InspectionController, InspectionSettings

    tr = PolylineTrajectory(np.array([[0.0, 0.0, 10.0], [1.0, 0.0, 10.0]]), 0.5)
    ctrl = InspectionController(plant, tr, InspectionSettings(np.zeros(robot.n_joints), axis_ref=lambda t: np.array([0.0, 1.0, 0.0])), pin.SE3.Identity(), t_end_s=2.0)
    q = robot.configuration(q_joints=np.zeros(robot.n_joints))
    out = (np.zeros(6), np.zeros(6), np.zeros((6, plant.thrusters.n)), np.zeros(1))
    ctrl.x[0] = 2.0
    ctrl.supply(2.0)
    assert law.inspection_law(ctrl.params, ctrl.x, q, np.zeros(robot.nv), np.zeros(3), 0.0, 0.02, plant._args, *out) == 1
    assert ctrl.x[0] == 2.0  # the clock stops with the pattern
    q_bad = q.copy()
    q_bad[0] = np.nan
    assert law.inspection_law(ctrl.params, ctrl.x, q_bad, np.zeros(robot.nv), np.zeros(3), 0.0, 0.02, plant._args, *out) == 2
    with pytest.raises(Exception, match="non-finite pose error"):
        ctrl.on_event(State(0.0, q_bad, np.zeros(robot.nv), np.zeros(plant.thrusters.n)), 0.0)


def test_block_of_normals_is_the_stream_of_single_draws():
    """run_inspection draws the current's normals per chunk (and the range fan's between
    chunks): a block draw must equal the same number of single draws, and leave the stream
    where they would."""
    a, b = np.random.default_rng(4), np.random.default_rng(4)
    block = a.standard_normal(50)
    assert np.array_equal(block, [b.standard_normal() for _ in range(50)])
    assert a.standard_normal() == b.standard_normal()
