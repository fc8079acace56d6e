"""Compiled (numba) forms of the control laws, for the engine's one compiled loop.

Each function is the line-by-line counterpart of a Python reference, which stays the
specification and the tests' yardstick (agreement to ~1e-12):

- ``speed_pid_nb``   <-> ``control.speed.speed_pid``      (thesis eq. 3.10, acceleration form)
- ``path_control_nb`` <-> ``control.path.path_control``   (surge + attitude, Fossen 2021 ch. 12)
- ``pose_pid_nb``    <-> ``control.pose.pose_pid``        (thesis eq. 3.13)
- ``joint_pd_nb``    <-> ``control.joint.joint_pd``       (thesis eq. 3.14)
- ``allocate_nb``    <-> ``allocation.allocate_bounded`` (direction-preserving) / clipped
                          ``allocate_pinv`` (eq. 3.23)

Controller states are plain float arrays updated in place (their layout is in each
docstring); products that the references compute with numpy's ``@`` go through the same BLAS
(``np.dot``), so the compiled loop reproduces the Python loops' results bit for bit.
Quaternions are (w, x, y, z) as in ``control.pose``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from seasnake.control.allocation import _allocate_wls


@njit(cache=True, inline="always")
def _mat6_vec(M, a, out):
    """out (6,) = M (6,6) @ a (6,), through BLAS as numpy's ``@`` (bit-identical results:
    a hand-written sum rounds differently, and the closed loop amplifies the difference)."""
    out[:] = np.dot(M, a)


@njit(cache=True)
def R_to_quat_nb(R, out):
    """out (4,) <- (w, x, y, z) of a rotation matrix, Eigen's algorithm (as pin.Quaternion(R))."""
    t = R[0, 0] + (R[1, 1] + R[2, 2])  # summed as Eigen sums a trace (bit-identical to pin.Quaternion)
    if t > 0.0:
        t = np.sqrt(t + 1.0)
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
    t = np.sqrt(R[i, i] - R[j, j] - R[k, k] + 1.0)
    out[1 + i] = 0.5 * t
    t = 0.5 / t
    out[0] = (R[k, j] - R[j, k]) * t
    out[1 + j] = (R[j, i] + R[i, j]) * t
    out[1 + k] = (R[k, i] + R[i, k]) * t


@njit(cache=True)
def attitude_error_nb(qw, qx, qy, qz, quat_d, out):
    """out (3,) <- BODY attitude error 2 sign(w) vec(q_d^* (x) q) (``pose_error_body``[3:])."""
    aw, ax, ay, az = quat_d[0], -quat_d[1], -quat_d[2], -quat_d[3]
    ew = aw * qw - ax * qx - ay * qy - az * qz
    ex = aw * qx + ax * qw + ay * qz - az * qy
    ey = aw * qy - ax * qz + ay * qw + az * qx
    ez = aw * qz + ax * qy - ay * qx + az * qw
    sign = 1.0 if ew >= 0 else -1.0
    out[0] = 2.0 * sign * ex
    out[1] = 2.0 * sign * ey
    out[2] = 2.0 * sign * ez


@njit(cache=True)
def speed_pid_nb(kp, ki, kd, x, nu_cmd, nu, dt, M6, tau_ff, use_ff, tau_out):
    """tau_out (6,) BODY wrench of eq. 3.10 (``speed_pid``). x (13,) state, updated in place:
    [integral of e (6); previous measured nu (6); 1 if there is a previous nu else 0]."""
    a = np.empty(6)
    for k in range(6):
        e = nu_cmd[k] - nu[k]
        x[k] = x[k] + e * dt
        nu_dot = 0.0 if x[12] == 0.0 else (nu[k] - x[6 + k]) / dt
        a[k] = kp[k] * e + ki[k] * x[k] - kd[k] * nu_dot
    _mat6_vec(M6, a, tau_out)
    if use_ff:
        for k in range(6):
            tau_out[k] = tau_out[k] + tau_ff[k]
    for k in range(6):
        x[6 + k] = nu[k]
    x[12] = 1.0


@njit(cache=True)
def path_control_nb(g, x, u_d, quat_d, quat, nu, v_r, dt, M6, tau_ff, tau_out):
    """tau_out (6,) of ``path_control``. g: [kp_u, ki_u, kp_att, ki_att, kd_att, kv_lateral,
    integral_limit]; x (4,) state in place: [int (u_d - u) dt (m); int e_att dt (3, rad s)];
    quat, quat_d (4,) w x y z; nu (6,) BODY; v_r (3,) BODY velocity through the water, m/s."""
    lim = g[6]
    e_att = np.empty(3)
    attitude_error_nb(quat[0], quat[1], quat[2], quat[3], quat_d, e_att)
    e_u = u_d - nu[0]
    x[0] = min(max(x[0] + e_u * dt, -lim), lim)
    a = np.empty(6)
    a[0] = g[0] * e_u + g[1] * x[0]
    a[1] = -g[5] * v_r[1]
    a[2] = -g[5] * v_r[2]
    for k in range(3):
        x[1 + k] = min(max(x[1 + k] + e_att[k] * dt, -lim), lim)
        a[3 + k] = -(g[2] * e_att[k] + g[4] * nu[3 + k] + g[3] * x[1 + k])
    _mat6_vec(M6, a, tau_out)
    for k in range(6):
        tau_out[k] = tau_out[k] + tau_ff[k]


@njit(cache=True)
def pose_pid_nb(kp, ki, kd, lim, x, e_b, nu, nu_d, dt, a_out):
    """a_out (6,) = -(K_p e + K_d (nu - nu_d) + K_i int e) of eq. 3.13 (``pose_pid`` before the
    inertia). lim: [integral_limit, position error cap (m), attitude error cap (rad); cap on
    if > 0]; e_b (6,) is capped in place; x (6,) integral in place. The caller maps a_out
    through its inertia (the control frame need not be the BODY frame)."""
    if lim[1] > 0.0:
        for o, L in ((0, lim[1]), (3, lim[2])):
            n = np.sqrt(e_b[o] * e_b[o] + e_b[o + 1] * e_b[o + 1] + e_b[o + 2] * e_b[o + 2])
            if n > L:
                for k in range(3):
                    e_b[o + k] *= L / n
    for k in range(6):
        x[k] = min(max(x[k] + e_b[k] * dt, -lim[0]), lim[0])
        a_out[k] = -(kp[k] * e_b[k] + kd[k] * (nu[k] - nu_d[k]) + ki[k] * x[k])


@njit(cache=True)
def joint_pd_nb(kp, kd, tau_max, q_j, q_j_dot, q_j_d, tau_out):
    """tau_out (n_joints,) N m of eq. 3.14 with q_d_dot = 0, saturated at tau_max."""
    for j in range(q_j.shape[0]):
        tau = -kp * (q_j[j] - q_j_d[j]) - kd * q_j_dot[j]
        tau_out[j] = min(max(tau, -tau_max), tau_max)


@njit(cache=True)
def allocate_nb(mode, B6, tau, u_min, u_max, alive, w2, u_out, err_out):
    """u_out (r,) N and err_out (6,) = B u - tau. mode 0: ``allocate_bounded`` with
    preserve_direction (eps 1e-6, direction weight 1e4); mode 1: pseudo-inverse over the live
    thrusters, clipped to the limits."""
    r = B6.shape[1]
    if mode == 0:
        fixed = np.empty(r, np.bool_)
        for k in range(r):
            fixed[k] = not alive[k]
        xs = _allocate_wls(B6, tau, u_min, u_max, fixed, w2, 1e-6, 1e4, 1.0)
        for k in range(r):
            u_out[k] = xs[k]
    else:
        n_alive = 0
        for k in range(r):
            if alive[k]:
                n_alive += 1
        Bl = np.empty((6, n_alive))
        c = 0
        for k in range(r):
            if alive[k]:
                Bl[:, c] = B6[:, k]
                c += 1
        ul = np.linalg.pinv(Bl) @ tau
        c = 0
        for k in range(r):
            if alive[k]:
                u_out[k] = min(max(ul[c], u_min[k]), u_max[k])
                c += 1
            else:
                u_out[k] = min(max(0.0, u_min[k]), u_max[k])
    err_out[:] = np.dot(B6, u_out) - tau
