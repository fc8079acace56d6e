"""The inspection controller's law for ``sim.engine``, compiled: per control step

    pattern reference at the pattern clock t_ref (p_ref, v_ref, attitude: the samplers below
    for PolylineTrajectory, BodyTrack, UTurnReference; Python for any other) -> camera /
    control-link target (wall_follow.camera_reference, along_wall_rotation, facing_attitude)
    -> X_HF from the joints -> pose error of the control link (control.pose.pose_error_body)
    -> MIMO pose PID (thesis eq. 3.13) -> the BODY wrench tau_c and B(q) for the engine's
    bounded allocation, joint PD (eq. 3.14) and RKMK4 plant step.

The pattern clock runs at the governor's rate (sim.inspection sets it at monitor samples).
Everything with a frame is named p_XY / R_XY (Y in X); quaternions are (w, x, y, z) as in
``control.pose``; Pinocchio configurations store (x, y, z, w). Each function matches its
Python original to ~1e-12 (tests/sim/test_inspection_law.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from seasnake.control.compiled import R_to_quat_nb, pose_pid_nb
from seasnake.physics.kernel import _mat3_mul_into, _quat_xyzw_to_R, _rot_axis, control_terms

# head-attitude modes of the target (InspectionSettings): the control link's rotation given
# (attitude_ref), the control link along the wall, the head facing the camera axis
MODE_ATTITUDE, MODE_ALONG_WALL, MODE_FACING = 0, 1, 2

# where the references come from: compiled for the trajectory types the missions fly, else
# Python (the law asks for them through an engine event)
KIND_POLYLINE, KIND_BODY_TRACK, KIND_UTURN, KIND_PYTHON = 0, 1, 2, 3

# why the law asked for Python (flags[F_EVENT])
EVENT_NONE, EVENT_REFERENCE, EVENT_NONFINITE_POSE_ERROR, EVENT_NONFINITE_WRENCH, EVENT_VERTICAL_AXIS = 0, 1, 2, 3, 4

# flags (int64) of the law's parameters
F_KIND, F_MODE, F_TRACK_LINK, F_WALL_VALID, F_CTRL_BODY, F_NEED_AXIS, F_EVENT = range(7)


# ------------------------------------------------------------------------------ rotations


@njit(cache=True)
def _level_frame_into(x0, x1, x2, R):
    """R = [x, down x x, down] for a unit x (the written-out cross products of the Python)."""
    R[0, 0], R[1, 0], R[2, 0] = x0, x1, x2
    R[0, 1], R[1, 1], R[2, 1] = 0.0 * x2 - 1.0 * x1, 1.0 * x0 - 0.0 * x2, 0.0 * x1 - 0.0 * x0
    R[0, 2], R[1, 2], R[2, 2] = 0.0, 0.0, 1.0


@njit(cache=True)
def along_wall_into(axis_n, R):
    """R (3,3) = sim.inspection.along_wall_rotation(axis_n): x the horizontal tangent
    (down x -axis), z down."""
    b0, b1, b2 = -axis_n[0], -axis_n[1], -axis_n[2]
    x0, x1, x2 = 0.0 * b2 - 1.0 * b1, 1.0 * b0 - 0.0 * b2, 0.0 * b1 - 0.0 * b0
    nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    _level_frame_into(x0 / nx, x1 / nx, x2 / nx, R)


@njit(cache=True)
def facing_into(axis_n, R):
    """R (3,3) of wall_follow.facing_attitude(axis_n): x the axis, z as close to down as
    possible. Returns False for a vertical axis (no upright attitude)."""
    na = math.sqrt(axis_n[0] ** 2 + axis_n[1] ** 2 + axis_n[2] ** 2)
    x0, x1, x2 = axis_n[0] / na, axis_n[1] / na, axis_n[2] / na
    z0, z1, z2 = -x2 * x0, -x2 * x1, 1.0 - x2 * x2
    nz = math.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
    if nz < 1e-6:
        return False
    z0, z1, z2 = z0 / nz, z1 / nz, z2 / nz
    R[0, 0], R[1, 0], R[2, 0] = x0, x1, x2
    R[0, 1], R[1, 1], R[2, 1] = z1 * x2 - z2 * x1, z2 * x0 - z0 * x2, z0 * x1 - z1 * x0
    R[0, 2], R[1, 2], R[2, 2] = z0, z1, z2
    return True


@njit(cache=True)
def _mul_Bt_into(A, B, out):
    """out = A B^T (3x3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[j, 0] + A[i, 1] * B[j, 1] + A[i, 2] * B[j, 2]


@njit(cache=True)
def _mv3(R, x, i):
    return R[i, 0] * x[0] + R[i, 1] * x[1] + R[i, 2] * x[2]


@njit(cache=True)
def _mtv3(R, x, i):
    return R[0, i] * x[0] + R[1, i] * x[1] + R[2, i] * x[2]


# ------------------------------------------------------------------------ kinematics


@njit(cache=True)
def link_in_head_into(q_j, parent, E, r, axis, body, R_JL, p_JL, R_HF, p_HF):
    """X_HF = (R_HF (3,3), p_HF (3,) m): the control link's centre frame in the head frame for
    joint angles q_j (n_joints,) rad; ``body`` carries the link, (R_JL, p_JL) its placement in
    that joint frame (robot.X_JL). Forward kinematics of the chain from the head (body 0)."""
    nb = body + 1
    Rb = np.empty((nb, 3, 3))
    pb = np.empty((nb, 3))
    Rrel = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            Rb[0, i, j] = 1.0 if i == j else 0.0
        pb[0, i] = 0.0
    for k in range(1, nb):
        pa = parent[k]
        _mat3_mul_into(E[k], _rot_axis(axis[k], q_j[k - 1]), Rrel)
        _mat3_mul_into(Rb[pa], Rrel, Rb[k])
        for i in range(3):
            pb[k, i] = pb[pa, i] + Rb[pa, i, 0] * r[k, 0] + Rb[pa, i, 1] * r[k, 1] + Rb[pa, i, 2] * r[k, 2]
    _mat3_mul_into(Rb[body], R_JL, R_HF)
    for i in range(3):
        p_HF[i] = pb[body, i] + _mv3(Rb[body], p_JL, i)


@njit(cache=True)
def pose_error_into(p_n, quat, p_d_n, quat_d, out):
    """out (6,) = control.pose.pose_error_body: [R^T (p - p_d) m; 2 sign(w) vec(q_d^* q) rad]."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    aw, ax, ay, az = quat_d[0], -quat_d[1], -quat_d[2], -quat_d[3]
    ew = aw * w - ax * x - ay * y - az * z
    ex = aw * x + ax * w + ay * z - az * y
    ey = aw * y - ax * z + ay * w + az * x
    ez = aw * z + ax * y - ay * x + az * w
    R = _quat_xyzw_to_R(x, y, z, w)
    d0, d1, d2 = p_n[0] - p_d_n[0], p_n[1] - p_d_n[1], p_n[2] - p_d_n[2]
    for i in range(3):
        out[i] = R[0, i] * d0 + R[1, i] * d1 + R[2, i] * d2
    s = 2.0 if ew >= 0 else -2.0
    out[3], out[4], out[5] = s * ex, s * ey, s * ez


# ------------------------------------------------------------------------- references


@njit(cache=True)
def polyline_at_into(points, cum, speed, t, p, v):
    """p (3,) m, v (3,) m/s of guidance.trajectory.PolylineTrajectory.at(t)."""
    s = speed * max(t, 0.0)
    K = cum.shape[0]
    if s >= cum[K - 1]:
        for i in range(3):
            p[i] = points[K - 1, i]
            v[i] = 0.0
        return
    k = np.searchsorted(cum, s, side="right") - 1
    L = cum[k + 1] - cum[k]
    f = (s - cum[k]) / L
    for i in range(3):
        d = points[k + 1, i] - points[k, i]
        p[i] = points[k, i] + d * f
        v[i] = d / L * speed


@njit(cache=True)
def polyline_sample(points, cum, speed, ts, P, V):
    """Rows k of P, V (n, 3) = PolylineTrajectory.at(ts[k])."""
    for k in range(ts.shape[0]):
        polyline_at_into(points, cum, speed, ts[k], P[k], V[k])


@njit(cache=True)
def body_track_at_into(points, cum, speed, offset_F, window_s, t, p, v, R_att):
    """guidance.trajectory.BodyTrack: p, v (3,) = at(t), R_att (3, 3) = attitude(t)."""
    a = np.empty(3)
    b = np.empty(3)
    w = np.empty(3)
    polyline_at_into(points, cum, speed, t - window_s, a, w)
    polyline_at_into(points, cum, speed, t + window_s, b, w)
    x0, x1 = b[0] - a[0], b[1] - a[1]
    if math.sqrt(x0 * x0 + x1 * x1) < 1e-9:  # path ends or a vertical leg: the first leg's heading
        x0, x1 = points[-1, 0] - points[0, 0], points[-1, 1] - points[0, 1]
    nx = math.sqrt(x0 * x0 + x1 * x1)
    _level_frame_into(x0 / nx, x1 / nx, 0.0 / nx, R_att)
    polyline_at_into(points, cum, speed, t, p, v)
    for i in range(3):
        p[i] -= _mv3(R_att, offset_F, i)


@njit(cache=True)
def body_track_sample(points, cum, speed, offset_F, window_s, ts, P, V, R_att):
    """Rows k of P, V (n, 3), R_att (n, 3, 3) = BodyTrack.at / attitude at ts[k]."""
    for k in range(ts.shape[0]):
        body_track_at_into(points, cum, speed, offset_F, window_s, ts[k], P[k], V[k], R_att[k])


@njit(cache=True)
def _interp_point(P, cum, s, out):
    """UTurnReference._point: np.interp of each coordinate at arc length s (clamped)."""
    K = cum.shape[0]
    s = min(max(s, 0.0), cum[K - 1])
    if s >= cum[K - 1]:
        for i in range(3):
            out[i] = P[K - 1, i]
        return
    k = np.searchsorted(cum, s, side="right") - 1
    for i in range(3):
        slope = (P[k + 1, i] - P[k, i]) / (cum[k + 1] - cum[k])
        out[i] = slope * (s - cum[k]) + P[k, i]


@njit(cache=True)
def _uturn_phase(L, T, speed, turn_s, t):
    """UTurnReference.phase: (0 out / 1 turn / 2 back, arc length s m)."""
    if t < T:
        return 0, speed * max(t, 0.0)
    if t < T + turn_s:
        return 1, L
    return 2, max(0.0, L - speed * (t - T - turn_s))


@njit(cache=True)
def uturn_at_into(P, cum, speed, turn_s, window_m, t_cap, t, p, v, R_att):
    """sim.pipeline.UTurnReference: p, v (3,) = at(min(t, t_cap)), R_att (3, 3) =
    attitude(min(t, t_cap - 1e-9)) (t_cap = inf: both passes; the pass time: the first only,
    as UTurnFirstPass)."""
    K = cum.shape[0]
    L = cum[K - 1]
    T = L / speed
    # position and velocity
    ph, s = _uturn_phase(L, T, speed, turn_s, min(t, t_cap))
    _interp_point(P, cum, s, p)
    if ph == 1 or (ph == 2 and s <= 0.0):
        v[0], v[1], v[2] = 0.0, 0.0, 0.0
    else:
        j = min(max(np.searchsorted(cum, s, side="right") - 1, 0), K - 2)
        d0, d1, d2 = P[j + 1, 0] - P[j, 0], P[j + 1, 1] - P[j, 1], P[j + 1, 2] - P[j, 2]
        nd = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        sg = 1.0 if ph == 0 else -1.0
        v[0], v[1], v[2] = sg * (d0 / nd * speed), sg * (d1 / nd * speed), sg * (d2 / nd * speed)
    # attitude: x starboard of the forward tangent (chord over +-window), turned in the turn
    ta = min(t, t_cap - 1e-9)
    ph, s = _uturn_phase(L, T, speed, turn_s, ta)
    a = np.empty(3)
    b = np.empty(3)
    _interp_point(P, cum, s + window_m, b)
    _interp_point(P, cum, s - window_m, a)
    t0, t1 = b[0] - a[0], b[1] - a[1]
    nt = math.sqrt(t0 * t0 + t1 * t1)
    t0, t1, t2 = t0 / nt, t1 / nt, 0.0 / nt
    x0, x1, x2 = 0.0 * t2 - 1.0 * t1, 1.0 * t0 - 0.0 * t2, 0.0 * t1 - 0.0 * t0
    nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    if ph == 2:
        x0, x1, x2 = -x0, -x1, -x2
    elif ph == 1:
        u = min(1.0, max(0.0, (ta - T) / turn_s))
        ang = -math.pi * (u * u * (3.0 - 2.0 * u))
        c, sn = math.cos(ang), math.sin(ang)
        x0, x1, x2 = c * x0 - sn * x1 + 0.0 * x2, sn * x0 + c * x1 + 0.0 * x2, 0.0 * x0 + 0.0 * x1 + 1.0 * x2
    _level_frame_into(x0, x1, x2, R_att)


@njit(cache=True)
def uturn_sample(P, cum, speed, turn_s, window_m, t_cap, ts, Pout, V, R_att):
    """Rows k of Pout, V (n, 3), R_att (n, 3, 3) = uturn_at_into at ts[k]."""
    for k in range(ts.shape[0]):
        uturn_at_into(P, cum, speed, turn_s, window_m, t_cap, ts[k], Pout[k], V[k], R_att[k])


# ------------------------------------------------------------------------- the step


@njit(cache=True)
def head_target_into(
    p_ref, axis_ref, R_att, mode, track_link, wall_valid, n_wall, wall_offset, standoff,
    R_HF_d, p_HF_d, cam_offset, p_WH_d, quat_d,
):
    """The desired head pose (p_WH_d (3,) m, quat_d (4,) wxyz) of sim.inspection's head_target
    for the reference point p_ref (3,), the reference camera axis axis_ref (3,) and, in
    MODE_ATTITUDE, the control link's rotation R_att (3,3). False: a vertical camera axis in
    MODE_FACING (no upright head attitude)."""
    p_cam = np.empty(3)
    axis = np.empty(3)
    if wall_valid:
        dist = n_wall[0] * p_ref[0] + n_wall[1] * p_ref[1] + n_wall[2] * p_ref[2] - wall_offset - standoff
        for i in range(3):
            p_cam[i] = p_ref[i] - dist * n_wall[i]
            axis[i] = -n_wall[i]
    else:
        for i in range(3):
            p_cam[i] = p_ref[i]
            axis[i] = axis_ref[i]
    R_WF = np.empty((3, 3))
    R_WH = np.empty((3, 3))
    if mode == MODE_ATTITUDE:
        _mul_Bt_into(R_att, R_HF_d, R_WH)
    elif mode == MODE_ALONG_WALL:
        along_wall_into(axis, R_WF)
        _mul_Bt_into(R_WF, R_HF_d, R_WH)
    elif not facing_into(axis, R_WH):
        return False
    R_to_quat_nb(R_WH, quat_d)
    R_WH = _quat_xyzw_to_R(quat_d[1], quat_d[2], quat_d[3], quat_d[0])
    off = p_HF_d if track_link else cam_offset
    for i in range(3):
        p_WH_d[i] = p_cam[i] - _mv3(R_WH, off, i)
    return True


@njit(cache=True)
def control_point(
    q, zeta, p_ref, v_ref, axis_ref, R_att, rate,
    mode, track_link, wall_valid, n_wall, wall_offset, standoff, R_HF_d, p_HF_d, cam_offset,
    ctrl_body, R_JL, p_JL, chain,
    e_F, nu_F, nu_F_d, Ad_HF,
):
    """The control link's pose error and twists at one step (sim.inspection before the PID).

    Fills e_F (6,) pose error, nu_F (6,) its twist, nu_F_d (6,) the desired twist (reference
    velocity v_ref * rate), Ad_HF (6,6) twist map control link -> head; returns (M6 (6,6),
    tau_ff (6,) at the head's desired twist, B6 (6,r), ok)."""
    p_WH_d = np.empty(3)
    quat_d = np.empty(4)
    ok = head_target_into(
        p_ref, axis_ref, R_att, mode, track_link, wall_valid, n_wall, wall_offset, standoff,
        R_HF_d, p_HF_d, cam_offset, p_WH_d, quat_d,
    )
    R_HF = np.empty((3, 3))
    p_HF = np.empty(3)
    if ctrl_body < 0:
        R_HF[:, :] = R_HF_d
        p_HF[:] = p_HF_d
    else:
        link_in_head_into(q[7:], chain[0], chain[1], chain[2], chain[3], ctrl_body, R_JL, p_JL, R_HF, p_HF)
    # X_WH from the configuration (x, y, z, w stored), X_WH_d from the target
    R_WH = _quat_xyzw_to_R(q[3], q[4], q[5], q[6])
    R_WH_d = _quat_xyzw_to_R(quat_d[1], quat_d[2], quat_d[3], quat_d[0])
    R_WF = np.empty((3, 3))
    R_WF_d = np.empty((3, 3))
    _mat3_mul_into(R_WH, R_HF, R_WF)
    _mat3_mul_into(R_WH_d, R_HF_d, R_WF_d)
    p_WF = np.empty(3)
    p_WF_d = np.empty(3)
    for i in range(3):
        p_WF[i] = q[i] + _mv3(R_WH, p_HF, i)
        p_WF_d[i] = p_WH_d[i] + _mv3(R_WH_d, p_HF_d, i)
    # twists: nu_F = Ad_FH nu_H, Ad_HF = [[R, [p]x R], [0, R]] (Pinocchio's action matrix)
    v0, v1, v2, w0, w1, w2 = zeta[0], zeta[1], zeta[2], zeta[3], zeta[4], zeta[5]
    a0 = v0 + w1 * p_HF[2] - w2 * p_HF[1]
    a1 = v1 + w2 * p_HF[0] - w0 * p_HF[2]
    a2 = v2 + w0 * p_HF[1] - w1 * p_HF[0]
    v_d = np.empty(3)
    for i in range(3):
        v_d[i] = v_ref[i] * rate
    for i in range(3):
        nu_F[i] = R_HF[0, i] * a0 + R_HF[1, i] * a1 + R_HF[2, i] * a2
        nu_F[3 + i] = R_HF[0, i] * w0 + R_HF[1, i] * w1 + R_HF[2, i] * w2
        nu_F_d[i] = _mtv3(R_WF_d, v_d, i)
        nu_F_d[3 + i] = 0.0
    for i in range(6):
        for j in range(6):
            Ad_HF[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            Ad_HF[i, j] = R_HF[i, j]
            Ad_HF[3 + i, 3 + j] = R_HF[i, j]
            # [p]x R: row i of p x (column j of R)
            i1, i2 = (i + 1) % 3, (i + 2) % 3
            Ad_HF[i, 3 + j] = p_HF[i1] * R_HF[i2, j] - p_HF[i2] * R_HF[i1, j]
    nu_H_d = np.empty(6)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += Ad_HF[i, j] * nu_F_d[j]
        nu_H_d[i] = s
    M6, tau_ff, B6 = control_terms(q, nu_H_d, *chain)
    quat_F = np.empty(4)
    quat_F_d = np.empty(4)
    R_to_quat_nb(R_WF, quat_F)
    R_to_quat_nb(R_WF_d, quat_F_d)
    pose_error_into(p_WF, quat_F, p_WF_d, quat_F_d, e_F)
    return M6, tau_ff, B6, ok


@njit(cache=True)
def governor_terms(q, B6, nu_F_d, Ad_HF, rate, chain):
    """tau_ff (6,) at the nominal (un-slowed) desired twist Ad_HF nu_F_d / rate: what the
    governor compares with the attainable wrench of B6."""
    nominal = np.empty(6)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += Ad_HF[i, j] * (nu_F_d[j] / rate)
        nominal[i] = s
    _, ff_nom, _ = control_terms(q, nominal, *chain)
    return ff_nom




# -------------------------------------------------------------------------- the engine law
# parameters: sim.laws.pack-ed flat float arrays, in this order
P_FLAGS, P_GEO, P_PTS, P_CUM, P_OFF, P_EXT, P_WALL, P_FRAMES, P_PID, P_LIM = range(10)
# P_EXT: [t, p (3), v (3), axis (3), R (9)] a reference Python supplied at time t
# P_WALL: [plane offset m, stand-off m, pattern end s, normal (3)]
# P_FRAMES: [R_HF_d (9), p_HF_d (3), camera in the head (3), R_JL (9), p_JL (3)]


@njit(cache=True)
def _reference(p, t_ref, P, V, R):
    """The pattern's reference at t_ref into P, V (3,), R (3,3); False: Python must supply it
    (P_EXT is stamped with the time it holds)."""
    flags, geo, cum, off, ext = p[P_FLAGS], p[P_GEO], p[P_CUM], p[P_OFF], p[P_EXT]
    pts = p[P_PTS].reshape((cum.shape[0], 3))
    kind = int(flags[F_KIND])
    if kind == KIND_PYTHON or flags[F_NEED_AXIS] != 0.0:
        if ext[0] != t_ref:
            return False
    if kind == KIND_POLYLINE:
        polyline_at_into(pts, cum, geo[0], t_ref, P, V)
        for i in range(3):
            for j in range(3):
                R[i, j] = 1.0 if i == j else 0.0
    elif kind == KIND_BODY_TRACK:
        body_track_at_into(pts, cum, geo[0], off, geo[2], t_ref, P, V, R)
    elif kind == KIND_UTURN:
        uturn_at_into(pts, cum, geo[0], geo[1], geo[2], geo[3], t_ref, P, V, R)
    else:
        P[:] = ext[1:4]
        V[:] = ext[4:7]
        R[:, :] = ext[10:19].reshape((3, 3))
    return True


@njit(cache=True)
def inspection_terms(p, x, q, zeta, chain, e_F, nu_F, nu_F_d, Ad_HF):
    """control_point at the law's pattern clock x[0] and velocity scale x[2]: (M6, tau_ff, B6,
    event) with event EVENT_NONE or why Python is needed first (nothing computed then)."""
    flags, wall, fr = p[P_FLAGS], p[P_WALL], p[P_FRAMES]
    P = np.empty(3)
    V = np.empty(3)
    R = np.empty((3, 3))
    if not _reference(p, x[0], P, V, R):
        return np.zeros((6, 6)), np.zeros(6), np.zeros((6, 0)), EVENT_REFERENCE
    M6, tau_ff, B6, ok = control_point(
        q, zeta, P, V, p[P_EXT][7:10], R, x[2], int(flags[F_MODE]), flags[F_TRACK_LINK] != 0.0,
        flags[F_WALL_VALID] != 0.0, wall[3:6], wall[0], wall[1], fr[0:9].reshape((3, 3)), fr[9:12], fr[12:15],
        int(flags[F_CTRL_BODY]), fr[15:24].reshape((3, 3)), fr[24:27], chain, e_F, nu_F, nu_F_d, Ad_HF,
    )
    if not ok:
        return M6, tau_ff, B6, EVENT_VERTICAL_AXIS
    if not np.isfinite(e_F.sum()):
        return M6, tau_ff, B6, EVENT_NONFINITE_POSE_ERROR
    return M6, tau_ff, B6, EVENT_NONE


@njit(cache=True)
def inspection_law(p, x, q, zeta, v_c_prev_n, t, dt, chain, nu_cmd, tau_c, B6, row):
    """The inspection controller's law for sim.engine (protocol in its docstring); p as the
    P_* indices above (flags (7,) F_*, geo [speed m/s, turn s, window (s or m), t_cap s],
    the trajectory's points (K*3) and arc lengths (K,), a body track's offset (3), P_EXT,
    P_WALL, P_FRAMES, pid [kp, ki, kd] (18), lim (3) as pose_pid_nb).
    x (9,) = [t_ref s (the pattern clock), rate (governor), rate of this step's reference,
    PID integral (6)]; row <- [t_ref]. nu_cmd <- the head's reference twist (BODY), tau_c the
    pose PID's BODY wrench (eq. 3.13 on the control link, mapped to the head).
    Returns 0, 1 at the pattern's end (nothing integrated after the row), 2 for Python
    (flags[F_EVENT] says why)."""
    pid, lim, wall = p[P_PID], p[P_LIM], p[P_WALL]
    e_F = np.empty(6)
    nu_F = np.empty(6)
    nu_F_d = np.empty(6)
    Ad_HF = np.empty((6, 6))
    M6, tau_ff, B, event = inspection_terms(p, x, q, zeta, chain, e_F, nu_F, nu_F_d, Ad_HF)
    if event != EVENT_NONE:
        p[P_FLAGS][F_EVENT] = event
        return 2
    MA = np.empty((6, 6))
    for a in range(6):
        for b in range(6):
            s = 0.0
            for c in range(6):
                s += M6[a, c] * Ad_HF[c, b]
            MA[a, b] = s
    a_c = np.empty(6)
    integral = x[3:9]
    saved = integral.copy()
    pose_pid_nb(pid[0:6], pid[6:12], pid[12:18], lim, integral, e_F, nu_F, nu_F_d, dt, a_c)
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += MA[i, j] * a_c[j]
        tau_c[i] = s + tau_ff[i]
    if not np.isfinite(tau_c.sum()):
        integral[:] = saved  # nothing advanced: Python raises
        p[P_FLAGS][F_EVENT] = EVENT_NONFINITE_WRENCH
        return 2
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += Ad_HF[i, j] * nu_F_d[j]
        nu_cmd[i] = s
    B6[:, :] = B
    row[0] = x[0]
    if x[0] >= wall[2]:
        return 1
    x[0] = x[0] + dt * x[1]
    x[2] = x[1]
    return 0
