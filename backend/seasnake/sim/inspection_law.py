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
from seasnake.physics.kernel import _legacy_chain, _new_work, _quat_xyzw_to_R, control_terms, control_terms_into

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
def _norm3(x0, x1, x2):
    """|x| as numpy's norm computes it (sqrt of the BLAS dot)."""
    v = np.array([x0, x1, x2])
    return np.sqrt(np.dot(v, v))


@njit(cache=True)
def along_wall_into(axis_n, R):
    """R (3,3) = sim.inspection.along_wall_rotation(axis_n): x the horizontal tangent
    (down x -axis), z down."""
    b0, b1, b2 = -axis_n[0], -axis_n[1], -axis_n[2]
    x0, x1, x2 = 0.0 * b2 - 1.0 * b1, 1.0 * b0 - 0.0 * b2, 0.0 * b1 - 0.0 * b0
    nx = _norm3(x0, x1, x2)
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


# ------------------------------------------------------------------------ kinematics


@njit(cache=True, inline="always")
def _sum3(a, b, c, row):
    """a + b + c in the order Eigen's fixed-size 3x3 products add them (SSE2: rows 0 and 1 as
    one packet, left to right; row 2 in scalar code, a + (b + c)): with it the SE3 algebra
    below is Pinocchio's bit for bit, as the Python loop computed it."""
    return (a + b) + c if row < 2 else a + (b + c)


@njit(cache=True)
def _mm_into(A, B, out):
    """out = A B (3x3), Eigen's summation (_sum3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = _sum3(A[i, 0] * B[0, j], A[i, 1] * B[1, j], A[i, 2] * B[2, j], i)


@njit(cache=True, inline="always")
def _mv_i(A, x, i):
    """(A x)[i] (3x3 A), Eigen's summation (_sum3)."""
    return _sum3(A[i, 0] * x[0], A[i, 1] * x[1], A[i, 2] * x[2], i)


@njit(cache=True)
def head_pose_into(q, R):
    """R (3,3) of the head from q's quaternion (x, y, z, w), Eigen's toRotationMatrix (as
    pin.XYZQUATToSE3, bit for bit)."""
    x, y, z, w = q[3], q[4], q[5], q[6]
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    R[0, 0], R[0, 1], R[0, 2] = 1.0 - (tyy + tzz), txy - twz, txz + twy
    R[1, 0], R[1, 1], R[1, 2] = txy + twz, 1.0 - (txx + tzz), tyz - twx
    R[2, 0], R[2, 1], R[2, 2] = txz - twy, tyz + twx, 1.0 - (txx + tyy)


@njit(cache=True)
def link_in_head_into(q, parent, E, r, axis, body, R_JL, p_JL, R_HF, p_HF):
    """X_HF = (R_HF (3,3), p_HF (3,) m): the centre frame of the link carried by ``body``
    ((R_JL, p_JL) its placement in that joint frame, robot.X_JL) in the head frame, at the
    configuration q (nq,). Pinocchio's forward kinematics in the world and oMi[1].actInv(oMf),
    operation for operation (the closed loop amplifies a last-bit difference to millimetres)."""
    nb = body + 1
    Rb = np.empty((nb, 3, 3))
    pb = np.empty((nb, 3))
    Rl = np.zeros((3, 3))
    Rj = np.empty((3, 3))
    head_pose_into(q, Rb[0])
    for i in range(3):
        pb[0, i] = q[i]
    for k in range(1, nb):
        pa = parent[k]
        # joint motion about the joint's axis (exact entries, as Pinocchio's RX / RY / RZ)
        a = 0 if axis[k, 0] != 0.0 else (1 if axis[k, 1] != 0.0 else 2)
        c, sn = math.cos(q[6 + k]), math.sin(q[6 + k])
        for i in range(3):
            for j in range(3):
                Rl[i, j] = 0.0
        i1, i2 = (a + 1) % 3, (a + 2) % 3
        Rl[a, a], Rl[i1, i1], Rl[i2, i2], Rl[i1, i2], Rl[i2, i1] = 1.0, c, c, -sn, sn
        _mm_into(E[k], Rl, Rj)
        _mm_into(Rb[pa], Rj, Rb[k])
        for i in range(3):
            pb[k, i] = pb[pa, i] + _mv_i(Rb[pa], r[k], i)
    R_f = np.empty((3, 3))
    _mm_into(Rb[body], R_JL, R_f)
    d = np.empty(3)
    for i in range(3):
        d[i] = (pb[body, i] + _mv_i(Rb[body], p_JL, i)) - pb[0, i]
    R0 = Rb[0]
    # actInv: products with R0 transposed, which Eigen adds left to right in every row
    for i in range(3):
        for j in range(3):
            R_HF[i, j] = R0[0, i] * R_f[0, j] + R0[1, i] * R_f[1, j] + R0[2, i] * R_f[2, j]
        p_HF[i] = R0[0, i] * d[0] + R0[1, i] * d[1] + R0[2, i] * d[2]


@njit(cache=True)
def _se3_mul_into(Ra, pa, Rb, pb, R, p):
    """(R, p) = (Ra, pa) (Rb, pb), as Pinocchio's SE3 product."""
    _mm_into(Ra, Rb, R)
    for i in range(3):
        p[i] = pa[i] + _mv_i(Ra, pb, i)


@njit(cache=True)
def _action_into(R, p, A):
    """A (6,6) = Pinocchio's SE3 action [[R, [p]x R], [0, R]]."""
    for i in range(6):
        for j in range(6):
            A[i, j] = 0.0
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            A[i, j] = R[i, j]
            A[3 + i, 3 + j] = R[i, j]
            A[i, 3 + j] = p[i1] * R[i2, j] - p[i2] * R[i1, j]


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
    d = np.empty(3)
    for i in range(3):
        d[i] = p_n[i] - p_d_n[i]
    out[:3] = np.dot(R.T, d)  # BLAS, as numpy's R.T @ d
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
    if _norm3(x0, x1, 0.0) < 1e-9:  # path ends or a vertical leg: the first leg's heading
        x0, x1 = points[-1, 0] - points[0, 0], points[-1, 1] - points[0, 1]
    nx = _norm3(x0, x1, 0.0)
    _level_frame_into(x0 / nx, x1 / nx, 0.0 / nx, R_att)
    polyline_at_into(points, cum, speed, t, p, v)
    off = np.dot(np.ascontiguousarray(R_att), offset_F)
    for i in range(3):
        p[i] -= off[i]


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
        nd = _norm3(d0, d1, d2)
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
    nt = _norm3(t0, t1, 0.0)
    t0, t1, t2 = t0 / nt, t1 / nt, 0.0 / nt
    x0, x1, x2 = 0.0 * t2 - 1.0 * t1, 1.0 * t0 - 0.0 * t2, 0.0 * t1 - 0.0 * t0
    nx = _norm3(x0, x1, x2)
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    if ph == 2:
        x0, x1, x2 = -x0, -x1, -x2
    elif ph == 1:
        u = min(1.0, max(0.0, (ta - T) / turn_s))
        ang = -math.pi * (u * u * (3.0 - 2.0 * u))
        c, sn = math.cos(ang), math.sin(ang)
        Rz = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
        xr = np.dot(Rz, np.array([x0, x1, x2]))  # BLAS, as numpy's Rz @ x
        x0, x1, x2 = xr[0], xr[1], xr[2]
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
    MODE_FACING (no upright head attitude). Products through BLAS where the Python used
    numpy's @, so that the results are the same to the last bit."""
    p_cam = np.empty(3)
    axis = np.empty(3)
    if wall_valid:
        dist = np.dot(n_wall, p_ref) - wall_offset - standoff
        for i in range(3):
            p_cam[i] = p_ref[i] - dist * n_wall[i]
            axis[i] = -n_wall[i]
    else:
        for i in range(3):
            p_cam[i] = p_ref[i]
            axis[i] = axis_ref[i]
    R_HF_d_T = np.ascontiguousarray(R_HF_d.T)
    if mode == MODE_ATTITUDE:
        R_WH = np.dot(np.ascontiguousarray(R_att), R_HF_d_T)
    elif mode == MODE_ALONG_WALL:
        R_WF = np.empty((3, 3))
        along_wall_into(axis, R_WF)
        R_WH = np.dot(R_WF, R_HF_d_T)
    else:
        R_WH = np.empty((3, 3))
        if not facing_into(axis, R_WH):
            return False
    R_to_quat_nb(R_WH, quat_d)
    R_Hd = _quat_xyzw_to_R(quat_d[1], quat_d[2], quat_d[3], quat_d[0])
    off = np.dot(R_Hd, p_HF_d if track_link else cam_offset)
    for i in range(3):
        p_WH_d[i] = p_cam[i] - off[i]
    return True


@njit(cache=True)
def control_point(
    q, zeta, p_ref, v_ref, axis_ref, R_att, rate,
    mode, track_link, wall_valid, n_wall, wall_offset, standoff, R_HF_d, p_HF_d, cam_offset,
    ctrl_body, R_JL, p_JL, ch, w,
    e_F, nu_F, nu_F_d, Ad_HF,
):
    """The control link's pose error and twists at one step (sim.inspection before the PID).

    Fills e_F (6,) pose error, nu_F (6,) its twist, nu_F_d (6,) the desired twist (reference
    velocity v_ref * rate), Ad_HF (6,6) twist map control link -> head; returns (M6 (6,6),
    tau_ff (6,) at the head's desired twist, B6 (6,r), ok). ch, w: ``kernel.KernelChain`` and a
    ``kernel.KernelWork`` (left with M(q) and the poses at q). The SE3 algebra as Pinocchio's,
    the matrix products as numpy's: the Python loop's results, bit for bit."""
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
        link_in_head_into(q, ch.parent, ch.E, ch.r, ch.axis, ctrl_body, R_JL, p_JL, R_HF, p_HF)
    R_WH = np.empty((3, 3))
    head_pose_into(q, R_WH)
    R_WH_d = _quat_xyzw_to_R(quat_d[1], quat_d[2], quat_d[3], quat_d[0])
    R_WF, R_WF_d = np.empty((3, 3)), np.empty((3, 3))
    p_WF, p_WF_d = np.empty(3), np.empty(3)
    _se3_mul_into(R_WH, q[:3], R_HF, p_HF, R_WF, p_WF)
    _se3_mul_into(R_WH_d, p_WH_d, R_HF_d, p_HF_d, R_WF_d, p_WF_d)
    # twists: nu_F = Ad_FH nu_H with X_FH = X_HF^-1 = (R^T, -R^T p)
    R_FH = np.ascontiguousarray(R_HF.T)
    p_FH = np.empty(3)
    for i in range(3):
        p_FH[i] = -(R_HF[0, i] * p_HF[0] + R_HF[1, i] * p_HF[1] + R_HF[2, i] * p_HF[2])
    Ad_FH = np.empty((6, 6))
    _action_into(R_FH, p_FH, Ad_FH)
    nu_F[:] = np.dot(Ad_FH, zeta[:6].copy())
    _action_into(R_HF, p_HF, Ad_HF)
    v_d = np.empty(3)
    for i in range(3):
        v_d[i] = v_ref[i] * rate
    nu_F_d[:3] = np.dot(np.ascontiguousarray(R_WF_d.T), v_d)
    nu_F_d[3:] = 0.0
    M6 = np.empty((6, 6))
    tau_ff = np.empty(6)
    B6 = np.empty((6, ch.thr_link.shape[0]))
    control_terms_into(q, np.dot(Ad_HF, nu_F_d), ch, w, M6, tau_ff, B6)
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
    _, ff_nom, _ = control_terms(q, np.dot(Ad_HF, nu_F_d / rate), *chain)
    return ff_nom


@njit(cache=True)
def cap_error(e, lim_p, lim_r):
    """control.pose.pose_pid's error_limit: the norms (as numpy's) of the position and the
    attitude error capped at lim_p m and lim_r rad, in place."""
    for lo, lim in ((0, lim_p), (3, lim_r)):
        part = e[lo:lo + 3].copy()
        n = np.sqrt(np.dot(part, part))
        if n > lim:
            for i in range(lo, lo + 3):
                e[i] *= lim / n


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
def _chain_work(chain, q):
    """KernelChain and a fresh KernelWork from the allocating kernel API's arrays."""
    ch = _legacy_chain(*chain)
    return ch, _new_work(chain[0].shape[0], q.shape[0] - 1, chain[4].shape[0], chain[9].shape[2])


@njit(cache=True)
def inspection_terms(p, x, q, zeta, chain, e_F, nu_F, nu_F_d, Ad_HF):
    """inspection_terms_into with the allocating kernel API's arrays (``Plant._args``)."""
    ch, w = _chain_work(chain, q)
    return inspection_terms_into(p, x, q, zeta, ch, w, e_F, nu_F, nu_F_d, Ad_HF)


@njit(cache=True)
def inspection_terms_into(p, x, q, zeta, ch, w, e_F, nu_F, nu_F_d, Ad_HF):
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
        int(flags[F_CTRL_BODY]), fr[15:24].reshape((3, 3)), fr[24:27], ch, w, e_F, nu_F, nu_F_d, Ad_HF,
    )
    if not ok:
        return M6, tau_ff, B6, EVENT_VERTICAL_AXIS
    if not np.isfinite(e_F.sum()):
        return M6, tau_ff, B6, EVENT_NONFINITE_POSE_ERROR
    return M6, tau_ff, B6, EVENT_NONE


@njit(cache=True)
def inspection_law(p, x, q, zeta, v_c_prev_n, t, dt, chain, nu_cmd, tau_c, B6, row):
    """inspection_law_into with the allocating kernel API's arrays (``Plant._args``)."""
    ch, w = _chain_work(chain, q)
    return inspection_law_into(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row)


@njit(cache=True)
def inspection_law_into(p, x, q, zeta, v_c_prev_n, t, dt, ch, w, nu_cmd, tau_c, B6, row):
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
    M6, tau_ff, B, event = inspection_terms_into(p, x, q, zeta, ch, w, e_F, nu_F, nu_F_d, Ad_HF)
    if event != EVENT_NONE:
        p[P_FLAGS][F_EVENT] = event
        return 2
    a_c = np.empty(6)
    integral = x[3:9]
    saved = integral.copy()
    if lim[1] > 0.0:
        cap_error(e_F, lim[1], lim[2])
    pose_pid_nb(pid[0:6], pid[6:12], pid[12:18], np.array([lim[0], 0.0, 0.0]), integral, e_F, nu_F, nu_F_d, dt, a_c)
    tau_c[:] = np.dot(np.dot(M6, Ad_HF), a_c) + tau_ff
    if not np.isfinite(tau_c.sum()):
        integral[:] = saved  # nothing advanced: Python raises
        p[P_FLAGS][F_EVENT] = EVENT_NONFINITE_WRENCH
        return 2
    nu_cmd[:] = np.dot(Ad_HF, nu_F_d)
    B6[:, :] = B
    row[0] = x[0]
    if x[0] >= wall[2]:
        return 1
    x[0] = x[0] + dt * x[1]
    x[2] = x[1]
    return 0
