"""The inspection control law compiled: the per-step part of ``sim.inspection`` in numba.

One control step (``control_point`` + the body of ``run_chunk``):

    reference (p_ref, v_ref, attitude) -> camera / control-link target (wall_follow.camera_reference,
    along_wall_rotation, facing_attitude) -> X_HF from the joints -> pose error of the control
    link (control.pose.pose_error_body) -> MIMO pose PID (thesis eq. 3.13, control.pose.pose_pid)
    -> bounded allocation (control.allocation._allocate_wls) -> joint PD (eq. 3.14) -> RKMK4
    plant step (physics.kernel.rk4_step)

``run_chunk`` runs that for a block of steps whose references were sampled beforehand
(``reference.py``-style samplers below) and returns to Python at the next event (range-fan
sample, monitor sample, guard poll, end of the pattern, non-finite state). Everything with a
frame is named p_XY / R_XY (Y in X); quaternions are (w, x, y, z) as in ``control.pose``;
Pinocchio configurations store (x, y, z, w). Each function matches its Python original to
~1e-12 (tests/sim/test_inspection_law.py).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from seasnake.control.allocation import _allocate_wls
from seasnake.physics.kernel import _mat3_mul_into, _rot_axis, _thrust, control_terms, rk4_step

# head-attitude modes of the target (InspectionSettings): the control link's rotation given
# (attitude_ref), the control link along the wall, the head facing the camera axis
MODE_ATTITUDE, MODE_ALONG_WALL, MODE_FACING = 0, 1, 2

# run_chunk status codes
OK, NONFINITE_POSE_ERROR, NONFINITE_WRENCH, DIVERGED, VERTICAL_AXIS = 0, 1, 2, 3, 4


# ------------------------------------------------------------------------------ rotations


@njit(cache=True)
def quat_to_R_into(qw, qx, qy, qz, R):
    """R (3,3) = control.pose.quat_to_R of a unit quaternion (w, x, y, z)."""
    R[0, 0] = 1 - 2 * (qy * qy + qz * qz)
    R[0, 1] = 2 * (qx * qy - qz * qw)
    R[0, 2] = 2 * (qx * qz + qy * qw)
    R[1, 0] = 2 * (qx * qy + qz * qw)
    R[1, 1] = 1 - 2 * (qx * qx + qz * qz)
    R[1, 2] = 2 * (qy * qz - qx * qw)
    R[2, 0] = 2 * (qx * qz - qy * qw)
    R[2, 1] = 2 * (qy * qz + qx * qw)
    R[2, 2] = 1 - 2 * (qx * qx + qy * qy)


@njit(cache=True)
def quat_from_R_into(R, out):
    """out (4,) w, x, y, z of a rotation matrix: Eigen's algorithm (what pin.Quaternion(R)
    runs; Shepperd's largest-pivot choice, so no cancellation near 180 deg)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        t = math.sqrt(tr + 1.0)
        out[0] = 0.5 * t
        t = 0.5 / t
        out[1] = (R[2, 1] - R[1, 2]) * t
        out[2] = (R[0, 2] - R[2, 0]) * t
        out[3] = (R[1, 0] - R[0, 1]) * t
        return
    i = 0
    if R[1, 1] > R[0, 0]:
        i = 1
    if R[2, 2] > R[i, i]:
        i = 2
    j = (i + 1) % 3
    k = (j + 1) % 3
    t = math.sqrt(R[i, i] - R[j, j] - R[k, k] + 1.0)
    out[1 + i] = 0.5 * t
    t = 0.5 / t
    out[0] = (R[k, j] - R[j, k]) * t
    out[1 + j] = (R[j, i] + R[i, j]) * t
    out[1 + k] = (R[k, i] + R[i, k]) * t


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
    R = np.empty((3, 3))
    quat_to_R_into(w, x, y, z, R)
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
def body_track_sample(points, cum, speed, offset_F, window_s, ts, P, V, R_att):
    """guidance.trajectory.BodyTrack: P, V (n, 3) = at(ts[k]), R_att (n, 3, 3) = attitude(ts[k])."""
    a = np.empty(3)
    b = np.empty(3)
    w = np.empty(3)
    for k in range(ts.shape[0]):
        t = ts[k]
        polyline_at_into(points, cum, speed, t - window_s, a, w)
        polyline_at_into(points, cum, speed, t + window_s, b, w)
        x0, x1 = b[0] - a[0], b[1] - a[1]
        if math.sqrt(x0 * x0 + x1 * x1) < 1e-9:  # path ends or a vertical leg: the first leg's heading
            x0, x1 = points[-1, 0] - points[0, 0], points[-1, 1] - points[0, 1]
        nx = math.sqrt(x0 * x0 + x1 * x1)
        _level_frame_into(x0 / nx, x1 / nx, 0.0 / nx, R_att[k])
        polyline_at_into(points, cum, speed, t, P[k], V[k])
        for i in range(3):
            P[k, i] -= _mv3(R_att[k], offset_F, i)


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
def uturn_sample(P, cum, speed, turn_s, window_m, t_cap, ts, Pout, V, R_att):
    """sim.pipeline.UTurnReference: Pout, V (n, 3) = at(t), R_att (n, 3, 3) = attitude(t) at
    t = min(ts[k], t_cap) for the position and min(ts[k], t_cap - 1e-9) for the attitude
    (t_cap = inf: both passes; the pass time: only the first, as runner._OnePass)."""
    K = cum.shape[0]
    L = cum[K - 1]
    T = L / speed
    a = np.empty(3)
    b = np.empty(3)
    for k in range(ts.shape[0]):
        # position and velocity
        t = min(ts[k], t_cap)
        if t < T:
            ph, s = 0, speed * max(t, 0.0)
        elif t < T + turn_s:
            ph, s = 1, L
        else:
            ph, s = 2, max(0.0, L - speed * (t - T - turn_s))
        _interp_point(P, cum, s, Pout[k])
        if ph == 1 or (ph == 2 and s <= 0.0):
            for i in range(3):
                V[k, i] = 0.0
        else:
            j = min(max(np.searchsorted(cum, s, side="right") - 1, 0), K - 2)
            d0, d1, d2 = P[j + 1, 0] - P[j, 0], P[j + 1, 1] - P[j, 1], P[j + 1, 2] - P[j, 2]
            nd = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            sg = 1.0 if ph == 0 else -1.0
            V[k, 0], V[k, 1], V[k, 2] = sg * (d0 / nd * speed), sg * (d1 / nd * speed), sg * (d2 / nd * speed)
        # attitude: x starboard of the forward tangent (chord over +-window), turned in the turn
        t = min(ts[k], t_cap - 1e-9)
        if t < T:
            ph, s = 0, speed * max(t, 0.0)
        elif t < T + turn_s:
            ph, s = 1, L
        else:
            ph, s = 2, max(0.0, L - speed * (t - T - turn_s))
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
            u = min(1.0, max(0.0, (t - T) / turn_s))
            ang = -math.pi * (u * u * (3.0 - 2.0 * u))
            c, sn = math.cos(ang), math.sin(ang)
            x0, x1, x2 = c * x0 - sn * x1 + 0.0 * x2, sn * x0 + c * x1 + 0.0 * x2, 0.0 * x0 + 0.0 * x1 + 1.0 * x2
        _level_frame_into(x0, x1, x2, R_att[k])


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
    quat_from_R_into(R_WH, quat_d)
    quat_to_R_into(quat_d[0], quat_d[1], quat_d[2], quat_d[3], R_WH)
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
    R_WH = np.empty((3, 3))
    quat_to_R_into(q[6], q[3], q[4], q[5], R_WH)
    R_WH_d = np.empty((3, 3))
    quat_to_R_into(quat_d[0], quat_d[1], quat_d[2], quat_d[3], R_WH_d)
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
    quat_from_R_into(R_WF, quat_F)
    quat_from_R_into(R_WF_d, quat_F_d)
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


@njit(cache=True)
def pose_pid_into(kp, ki, kd, integral, e_F, nu_F, nu_F_d, dt, MA, tau_ff, integral_limit, lim_p, lim_r, tau):
    """control.pose.pose_pid with error_limit (lim_p m, lim_r rad): tau (6,) = MA a_c + tau_ff,
    integral (6,) updated in place (clipped to +-integral_limit)."""
    e = e_F.copy()
    for lo, lim in ((0, lim_p), (3, lim_r)):
        n = math.sqrt(e[lo] ** 2 + e[lo + 1] ** 2 + e[lo + 2] ** 2)
        if n > lim:
            for i in range(lo, lo + 3):
                e[i] *= lim / n
    a_c = np.empty(6)
    for i in range(6):
        integral[i] = min(max(integral[i] + e[i] * dt, -integral_limit), integral_limit)
        a_c[i] = -(kp[i] * e[i] + kd[i] * (nu_F[i] - nu_F_d[i]) + ki[i] * integral[i])
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += MA[i, j] * a_c[j]
        tau[i] = s + tau_ff[i]


@njit(cache=True)
def run_chunk(
    n_steps, final, i0, q, zeta, Omega, t, integral, v_c, cur_speed,
    P_ref, V_ref, A_ref, R_att, T_ref, rate_v, rate,
    mode, track_link, wall_valid, n_wall, wall_offset, standoff, R_HF_d, p_HF_d, cam_offset,
    ctrl_body, R_JL, p_JL, chain, thr,
    pid, integral_limit, lim_p, lim_r, alloc, joint, q_jd, dt, substeps,
    cur, normals,
    T, Q, TH, Z, NU, THC, AE, TR,
):
    """Steps i0 .. i0 + n_steps - 1 of the inspection loop; the last one is not integrated when
    ``final`` (the pattern ended there). References per step k: P_ref, V_ref, A_ref (n, 3),
    R_att (n, 3, 3), the pattern clock T_ref (n,), the velocity scale rate_v (n,) (the
    governor's rate in force when the step's reference was formed). State q, zeta, Omega,
    integral (6,), v_c (3,) updated in place; rows i0.. of T, Q, TH, Z, NU, THC, AE, TR written.

    pid: (3, 6) kp, ki, kd; alloc: (u_min, u_max, fixed, w2); joint: (kp, kd, tau_max);
    cur: (on, mean, std, phi, sqrt(1 - phi^2), min, max, dir_n (3)) of the Gauss-Markov
    current (eq. 2.72-2.73), normals (n,) its standard normal draws.
    Returns (steps recorded, status, t, current speed)."""
    e_F = np.empty(6)
    nu_F = np.empty(6)
    nu_F_d = np.empty(6)
    Ad_HF = np.empty((6, 6))
    MA = np.empty((6, 6))
    tau = np.empty(6)
    u_min, u_max, fixed, w2 = alloc
    nr = u_max.shape[0]
    nj = q_jd.shape[0]
    tau_j = np.empty(nj)
    h = dt / substeps
    for k in range(n_steps):
        i = i0 + k
        M6, tau_ff, B6, ok = control_point(
            q, zeta, P_ref[k], V_ref[k], A_ref[k], R_att[k], rate_v[k],
            mode, track_link, wall_valid, n_wall, wall_offset, standoff, R_HF_d, p_HF_d, cam_offset,
            ctrl_body, R_JL, p_JL, chain, e_F, nu_F, nu_F_d, Ad_HF,
        )
        if not ok:
            return k, VERTICAL_AXIS, t, cur_speed
        if not np.isfinite(e_F.sum()):
            return k, NONFINITE_POSE_ERROR, t, cur_speed
        for a in range(6):
            for b in range(6):
                s = 0.0
                for c in range(6):
                    s += M6[a, c] * Ad_HF[c, b]
                MA[a, b] = s
        pose_pid_into(pid[0], pid[1], pid[2], integral, e_F, nu_F, nu_F_d, dt, MA, tau_ff, integral_limit, lim_p, lim_r, tau)
        if not np.isfinite(tau.sum()):
            return k, NONFINITE_WRENCH, t, cur_speed
        x = _allocate_wls(B6, tau, u_min, u_max, fixed, w2, 1e-6, 1e4, 1.0)
        for j in range(nj):
            tj = -joint[0] * (q[7 + j] - q_jd[j]) - joint[1] * zeta[6 + j]
            tau_j[j] = min(max(tj, -joint[2]), joint[2])
        T[i] = t
        Q[i] = q
        _thrust(Omega, thr[0], thr[7], TH[i])
        Z[i] = zeta
        TR[i] = T_ref[k]
        for a in range(6):
            s = 0.0
            for b in range(6):
                s += Ad_HF[a, b] * nu_F_d[b]
            NU[i, a] = s
            s = 0.0
            for b in range(nr):
                s += B6[a, b] * x[b]
            AE[i, a] = s - tau[a]
        for b in range(nr):
            THC[i, b] = x[b]
        if cur[0] != 0.0:
            for a in range(3):
                v_c[a] = cur_speed * cur[7 + a]
            dev = cur[3] * (cur_speed - cur[1]) + cur[2] * cur[4] * normals[k]
            cur_speed = min(max(cur[1] + dev, cur[5]), cur[6])
        if final and k == n_steps - 1:
            return k + 1, OK, t, cur_speed
        q1, z1, O1 = q, zeta, Omega
        for _ in range(substeps):
            q1, z1, O1 = rk4_step(q1, z1, O1, THC[i], tau_j, v_c, h, *thr, *chain)
        if not np.isfinite(q1.sum() + z1.sum() + O1.sum()):
            return k + 1, DIVERGED, t, cur_speed
        q[:] = q1
        zeta[:] = z1
        Omega[:] = O1
        t = t + dt
    return n_steps, OK, t, cur_speed
