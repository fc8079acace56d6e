"""The engine's controllers (``sim.engine`` states the protocol): a compiled law each, its
parameters and explicit state, built from the robot file.

- ``JoystickController``: joystick schedule -> nu_cmd (eq. 3.8-3.9), attainable-command
  saturation (a Python event: recomputed when the raw command changes or a joint moves more
  than ``RESATURATE_RAD`` since the last time), speed PID (eq. 3.10) with the model
  feed-forward.
- ``PathController``: LOS/ILOS guidance (``guidance.los``) -> path control (``control.path``).
- ``StationController``: the pose PID (eq. 3.13) on one link's centre frame.

Every law calls ``kernel.control_terms_into`` at the state (M6, tau_ff at its feed-forward
velocity, B6; the workspace ``w`` then holds M(q) and the poses, which the first RK stage of
the step reuses) and leaves allocation and the joint PD to the engine.

The engine calls ``law_step(law_id, params, ...)``, which branches to the law: a law passed
to the compiled loop as a function argument would be specialised per process and defeat
numba's on-disk cache (20 s of compilation at every start). So the parameters of every law
have one numba type, ``N_PARAMS`` flat float arrays (``pack``), and a new law gets an id
here.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit

from seasnake.control.allocation import attainable_scale
from seasnake.control.compiled import (
    R_to_quat_nb,
    path_control_nb,
    pose_pid_nb,
    speed_pid_nb,
)
from seasnake.control.path import PathGains
from seasnake.control.pose import PoseGains
from seasnake.control.speed import SpeedGains, attainable_command, drag_exponent, joystick_to_nu_cmd
from seasnake.guidance.los import LOSParams, WaypointPath, los_arrays, los_step_nb
from seasnake.physics import kernel
from seasnake.physics.simulator import Plant, State
from seasnake.sim.inspection_law import inspection_law_into

RESATURATE_RAD = 0.02
"""A joint move (rad) since the last saturation that makes the joystick law recompute it."""

N_PARAMS = 10
JOYSTICK, PATH, STATION, INSPECTION = 0, 1, 2, 3  # INSPECTION: sim.inspection_law


def pack(*arrays) -> tuple:
    """The law parameters as N_PARAMS flat, contiguous, writable float arrays (unused ones
    empty): copies, so that a read-only input (a WaypointPath's arrays) does not give the
    tuple another numba type (another compilation of the loop)."""
    flat = tuple(np.array(a, dtype=float).ravel() for a in arrays)
    return flat + (np.zeros(0),) * (N_PARAMS - len(flat))


# --- joystick ---------------------------------------------------------------------------
@njit(cache=True)
def joystick_law(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row):
    """p = (kp, ki, kd, flags [feedforward, saturate], seg_t (S, 2) s, seg_nu (S, 6), sat)
    flat, sat (8 + n_joints,) = [segment saturated for (-2: none), segment asked for, nu_sat (6)..]
    then the joint angles it was computed at; x (13,) the speed PID's state."""
    kp, ki, kd, flags, sat = p[0], p[1], p[2], p[3], p[6]
    seg_t = p[4].reshape((p[4].size // 2, 2))
    seg_nu = p[5].reshape((p[5].size // 6, 6))
    j = -1
    for s in range(seg_t.shape[0]):
        if seg_t[s, 0] <= t < seg_t[s, 1]:
            j = s
            break
    moving = False
    for a in range(6):
        nu_cmd[a] = seg_nu[j, a] if j >= 0 else 0.0
        moving = moving or nu_cmd[a] != 0.0
    if flags[1] != 0.0 and moving:
        dev = 0.0
        for k in range(q.shape[0] - 7):
            dev = max(dev, abs(q[7 + k] - sat[8 + k]))
        if sat[0] != j or dev > RESATURATE_RAD:
            sat[1] = j
            return 2
        for a in range(6):
            nu_cmd[a] = sat[2 + a]
    M6, tau_ff = np.empty((6, 6)), np.empty(6)
    kernel.control_terms_into(q, nu_cmd, ch, w, M6, tau_ff, B6)
    speed_pid_nb(kp, ki, kd, x, nu_cmd, zeta[:6], dt, M6, tau_ff, flags[0] != 0.0, tau_c)
    return 0


class JoystickController:
    """Joystick schedule + speed PID (``sim.joystick`` for the settings)."""

    columns = ()
    law_id = JOYSTICK

    def __init__(self, plant: Plant, schedule, feedforward: bool | None = None, saturate: bool | None = None):
        spec = plant.robot.spec
        sg = SpeedGains.from_spec(spec.control)
        ff = sg.damping_feedforward if feedforward is None else feedforward
        sat = ff if saturate is None else saturate
        self.plant = plant
        seg_t = np.array([[s.t_start_s, s.t_end_s] for s in schedule], float).reshape(-1, 2)
        # nu_cmd is piecewise constant: converted (and validated) once per segment
        seg_nu = np.array([joystick_to_nu_cmd(sg.k_js, np.asarray(s.command, float)) for s in schedule]).reshape(-1, 6)
        sat_arr = np.zeros(8 + plant.robot.n_joints)
        sat_arr[0] = -2.0
        self.params = pack(sg.kp, sg.ki, sg.kd, np.array([float(ff), float(sat)]), seg_t, seg_nu, sat_arr)
        self.x = np.zeros(13)

    def on_event(self, state: State, t: float) -> None:
        """Saturate the raw command of the segment the law asked for (the thrusters' reach in
        the current shape, ``attainable_command``)."""
        sat, seg_nu = self.params[6], self.params[5].reshape(-1, 6)
        j = int(sat[1])
        nu_raw = seg_nu[j]
        plant, tb = self.plant, self.plant.thrusters
        weights = np.asarray(plant.robot.spec.control.allocation_weights)
        _, ff_raw, B6 = plant.control_terms(state.q, nu_raw)
        _, ff_half, _ = plant.control_terms(state.q, 0.5 * nu_raw)
        scale = attainable_scale(B6, ff_raw, tb.max_thrust_n, tb.alive, weights, u_min=tb.min_thrust_n)
        nu_sat, _ = attainable_command(nu_raw, ff_raw, scale, exponent=drag_exponent(ff_raw, ff_half))
        sat[0] = j
        sat[2:8] = nu_sat
        sat[8:] = state.q[7:]


# --- waypoints: LOS + path control ---------------------------------------------------------
@njit(cache=True)
def path_law(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row):
    """p = (los arrays (8, ``los_arrays``), path gains (7,)) flat; x (7,) = [LOS leg, e_int, v_int;
    path control integrals (4)]; row <- [cross-track e, vertical-track e_v, along-track s, leg]."""
    lengths, pi_h, pi_v, radii, prm, gains = p[2], p[3], p[4], p[6], p[7], p[8]
    n = lengths.size
    points, R_legs, tangents = p[0].reshape((n + 1, 3)), p[1].reshape((n, 3, 3)), p[5].reshape((n, 3))
    out = np.empty(9)
    los_step_nb(points, R_legs, lengths, pi_h, pi_v, tangents, radii, prm, x[0:3], q[:3], dt, out)
    quat = np.empty(4)
    quat[0], quat[1], quat[2], quat[3] = q[6], q[3], q[4], q[5]
    for a in range(6):
        nu_cmd[a] = 0.0
    nu_cmd[0] = out[0]
    M6, tau_ff = np.empty((6, 6)), np.empty(6)
    kernel.control_terms_into(q, nu_cmd, ch, w, M6, tau_ff, B6)
    R = kernel._quat_xyzw_to_R(q[3], q[4], q[5], q[6])
    v_r = zeta[:3] - np.dot(R.T, v_c_prev_n)
    path_control_nb(gains, x[3:7], out[0], out[1:5], quat, zeta[:6], v_r, dt, M6, tau_ff, tau_c)
    row[0], row[1], row[2] = out[6], out[7], out[5]
    row[3] = lengths.shape[0] - 1 if out[8] != 0.0 else x[0]
    return 1 if out[8] != 0.0 else 0


class PathController:
    """Follow a WaypointPath with (I)LOS and the path controller."""

    columns = (("cross_track", 1), ("vertical_track", 1), ("along_track", 1), ("leg", 1))
    law_id = PATH

    def __init__(self, plant: Plant, path: WaypointPath, los: LOSParams, integral_limit: float = 1.0):
        g = PathGains.from_spec(plant.robot.spec.control)
        gains = np.array([g.kp_u, g.ki_u, g.kp_att, g.ki_att, g.kd_att, g.kv_lateral, integral_limit])
        self.params = pack(*los_arrays(los, path), gains)
        self.x = np.zeros(7)

    def on_event(self, state: State, t: float) -> None:  # the law never asks
        raise AssertionError("path_law has no Python events")


# --- station keeping: pose PID on a link ----------------------------------------------------
@njit(cache=True)
def station_law(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row):
    """p = (kp, ki, kd (6,), limits (3,) as ``pose_pid_nb``, link [body index], R_JL (3,3),
    p_JL (3,) the link frame in its body's joint frame, p_d_n (3,), quat_d (4,) w x y z) flat;
    x (6,) the integral; row <- p_link_n (3,) NED m, the controlled link's centre."""
    kp, ki, kd, lim, link, p_JL, p_d, quat_d = p[0], p[1], p[2], p[3], p[4], p[6], p[7], p[8]
    R_JL = p[5].reshape((3, 3))
    for k in range(6):
        nu_cmd[k] = 0.0
    M6, tau_ff = np.empty((6, 6)), np.empty(6)
    kernel.control_terms_into(q, nu_cmd, ch, w, M6, tau_ff, B6)  # also the poses in the head frame
    b = int(link[0])
    R_HF = w.R0b[b] @ R_JL
    p_HF = w.p0b[b] + w.R0b[b] @ p_JL
    R0 = w.Rw
    R_WF = R0 @ R_HF
    p_WF = q[:3] + R0 @ p_HF
    v, om = zeta[:3], zeta[3:6]
    wxp = np.array([om[1] * p_HF[2] - om[2] * p_HF[1], om[2] * p_HF[0] - om[0] * p_HF[2], om[0] * p_HF[1] - om[1] * p_HF[0]])
    nu_F = np.empty(6)
    nu_F[:3] = R_HF.T @ (v + wxp)
    nu_F[3:] = R_HF.T @ om
    quat = np.empty(4)
    R_to_quat_nb(R_WF, quat)
    R = kernel._quat_xyzw_to_R(quat[1], quat[2], quat[3], quat[0])
    e = np.empty(6)
    e[:3] = R.T @ (p_WF - p_d)
    aw, ax, ay, az = quat_d[0], -quat_d[1], -quat_d[2], -quat_d[3]
    qw, qx, qy, qz = quat[0], quat[1], quat[2], quat[3]
    ew = aw * qw - ax * qx - ay * qy - az * qz
    sign = 1.0 if ew >= 0 else -1.0
    e[3] = 2.0 * sign * (aw * qx + ax * qw + ay * qz - az * qy)
    e[4] = 2.0 * sign * (aw * qy - ax * qz + ay * qw + az * qx)
    e[5] = 2.0 * sign * (aw * qz + ax * qy - ay * qx + az * qw)
    a_F = np.empty(6)
    pose_pid_nb(kp, ki, kd, lim, x, e, nu_F, np.zeros(6), dt, a_F)
    # the link-frame acceleration in the head frame: Ad_HF a_F = [R a_v + p x (R a_w); R a_w]
    a_w = R_HF @ a_F[3:]
    a_H = np.empty(6)
    a_H[:3] = R_HF @ a_F[:3] + np.array([p_HF[1] * a_w[2] - p_HF[2] * a_w[1], p_HF[2] * a_w[0] - p_HF[0] * a_w[2], p_HF[0] * a_w[1] - p_HF[1] * a_w[0]])
    a_H[3:] = a_w
    for i in range(6):
        s = 0.0
        for k in range(6):
            s += M6[i, k] * a_H[k]
        tau_c[i] = s + tau_ff[i]
    row[0], row[1], row[2] = p_WF[0], p_WF[1], p_WF[2]
    return 0


class StationController:
    """Hold the pose of link ``control_link`` (1-based) where it is in configuration q_d."""

    columns = (("p_link_n", 3),)
    law_id = STATION

    def __init__(self, plant: Plant, q_d: np.ndarray, control_link: int = 3,
                 error_limit: tuple[float, float] | None = (0.5, 0.3), integral_limit: float = 2.0):
        robot = plant.robot
        g = PoseGains.from_spec(robot.spec.control)
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, np.asarray(q_d, float))
        X_WF_d = data.oMf[robot.link_frame_ids[control_link - 1]]
        qq = pin.Quaternion(X_WF_d.rotation)
        X_JL = robot.X_JL[control_link - 1]
        lim = np.array([integral_limit, *(error_limit if error_limit is not None else (0.0, 0.0))])
        body = robot.link_joint_ids[control_link - 1] - 1
        self.params = pack(g.kp, g.ki, g.kd, lim, np.array([float(body)]), X_JL.rotation,
                       np.array(X_JL.translation, float), np.array(X_WF_d.translation, float),
                       np.array([qq.w, qq.x, qq.y, qq.z]))
        self.x = np.zeros(6)

    def on_event(self, state: State, t: float) -> None:
        raise AssertionError("station_law has no Python events")


@njit(cache=True)
def law_step(law_id, p, x, q, zeta, v_c_prev_n, t, dt, chain, ch, w, nu_cmd, tau_c, B6, row):
    """The law ``law_id`` (``sim.engine`` for the arguments and the return code). chain: the
    allocating kernel API's arrays (``Plant._args``); ch, w: ``kernel.KernelChain`` and the
    loop's ``kernel.KernelWork`` for the allocation-free entry points."""
    if law_id == JOYSTICK:
        return joystick_law(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row)
    if law_id == PATH:
        return path_law(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row)
    if law_id == INSPECTION:
        return inspection_law_into(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row)
    return station_law(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row)
