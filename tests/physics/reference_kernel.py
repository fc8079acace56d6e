"""Frozen copy of the compiled kernel as it was before issue 12 (allocating, M(q) as a dense
sum of J^T (I_RB + M_A) J over the links): the reference the fast kernel is tested against
(tests/physics/test_kernel.py). Not used by the package; do not change it to follow the
package, change it only if the physics itself changes (and say so in the commit)."""

import numpy as np
from numba import njit


@njit(cache=True)
def _rot_axis(axis, theta):
    """Rotation by theta about a unit axis (Rodrigues)."""
    c, s = np.cos(theta), np.sin(theta)
    x, y, z = axis[0], axis[1], axis[2]
    C = 1.0 - c
    R = np.empty((3, 3))
    R[0, 0] = c + x * x * C
    R[0, 1] = x * y * C - z * s
    R[0, 2] = x * z * C + y * s
    R[1, 0] = y * x * C + z * s
    R[1, 1] = c + y * y * C
    R[1, 2] = y * z * C - x * s
    R[2, 0] = z * x * C - y * s
    R[2, 1] = z * y * C + x * s
    R[2, 2] = c + z * z * C
    return R


@njit(cache=True)
def _quat_xyzw_to_R(qx, qy, qz, qw):
    R = np.empty((3, 3))
    R[0, 0] = 1 - 2 * (qy * qy + qz * qz)
    R[0, 1] = 2 * (qx * qy - qz * qw)
    R[0, 2] = 2 * (qx * qz + qy * qw)
    R[1, 0] = 2 * (qx * qy + qz * qw)
    R[1, 1] = 1 - 2 * (qx * qx + qz * qz)
    R[1, 2] = 2 * (qy * qz - qx * qw)
    R[2, 0] = 2 * (qx * qz - qy * qw)
    R[2, 1] = 2 * (qy * qz + qx * qw)
    R[2, 2] = 1 - 2 * (qx * qx + qy * qy)
    return R


@njit(cache=True, inline="always")
def _inv_motion_into(R, p, m, out):
    """out = Ad_X^-1 m for X = (R, p) (child frame in parent): [R^T (v + w x p); R^T w]."""
    w0, w1, w2 = m[3], m[4], m[5]
    v0 = m[0] + w1 * p[2] - w2 * p[1]
    v1 = m[1] + w2 * p[0] - w0 * p[2]
    v2 = m[2] + w0 * p[1] - w1 * p[0]
    for i in range(3):
        out[i] = R[0, i] * v0 + R[1, i] * v1 + R[2, i] * v2
        out[3 + i] = R[0, i] * w0 + R[1, i] * w1 + R[2, i] * w2


@njit(cache=True, inline="always")
def _cross_force_into(nu, mu, out):
    """out = nu x* mu = [w x mu_v; w x mu_w + v x mu_v]."""
    v0, v1, v2, w0, w1, w2 = nu[0], nu[1], nu[2], nu[3], nu[4], nu[5]
    a0, a1, a2, b0, b1, b2 = mu[0], mu[1], mu[2], mu[3], mu[4], mu[5]
    out[0] = w1 * a2 - w2 * a1
    out[1] = w2 * a0 - w0 * a2
    out[2] = w0 * a1 - w1 * a0
    out[3] = w1 * b2 - w2 * b1 + v1 * a2 - v2 * a1
    out[4] = w2 * b0 - w0 * b2 + v2 * a0 - v0 * a2
    out[5] = w0 * b1 - w1 * b0 + v0 * a1 - v1 * a0


@njit(cache=True, inline="always")
def _mat3_mul_into(A, B, out):
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def chain_kinematics(q, zeta, parent, E, r, axis):
    """Poses, twists, bias accelerations and Jacobians of every body (joint frames).

    Returns R (nb,3,3) body->NED, p (nb,3) NED m, v (nb,6) body twists, c (nb,6) bias
    accelerations J_dot zeta, J (nb,6,nv) body Jacobians (eq. 2.34-2.35).
    """
    nb = parent.shape[0]
    nv = zeta.shape[0]
    R = np.empty((nb, 3, 3))
    p = np.empty((nb, 3))
    v = np.zeros((nb, 6))
    c = np.zeros((nb, 6))
    J = np.zeros((nb, 6, nv))
    Jcol = np.empty(6)
    Jout = np.empty(6)
    R[0] = _quat_xyzw_to_R(q[3], q[4], q[5], q[6])
    p[0] = q[:3]
    v[0] = zeta[:6]
    for i in range(6):
        J[0, i, i] = 1.0
    Rrel = np.empty((3, 3))
    for k in range(1, nb):
        pa = parent[k]
        _mat3_mul_into(E[k], _rot_axis(axis[k], q[6 + k]), Rrel)
        _mat3_mul_into(R[pa], Rrel, R[k])
        for i in range(3):
            p[k, i] = p[pa, i] + R[pa, i, 0] * r[k, 0] + R[pa, i, 1] * r[k, 1] + R[pa, i, 2] * r[k, 2]
        qd = zeta[5 + k]
        _inv_motion_into(Rrel, r[k], v[pa], v[k])
        for i in range(3):
            v[k, 3 + i] += axis[k, i] * qd
        _inv_motion_into(Rrel, r[k], c[pa], c[k])
        # + v_k x_m (S qd), S = [0; axis]: [v x s_w; w x s_w]
        s0, s1, s2 = axis[k, 0] * qd, axis[k, 1] * qd, axis[k, 2] * qd
        vk = v[k]
        c[k, 0] += vk[1] * s2 - vk[2] * s1
        c[k, 1] += vk[2] * s0 - vk[0] * s2
        c[k, 2] += vk[0] * s1 - vk[1] * s0
        c[k, 3] += vk[4] * s2 - vk[5] * s1
        c[k, 4] += vk[5] * s0 - vk[3] * s2
        c[k, 5] += vk[3] * s1 - vk[4] * s0
        for col in range(5 + k):  # columns beyond the own joint are zero in a chain
            for i in range(6):
                Jcol[i] = J[pa, i, col]
            _inv_motion_into(Rrel, r[k], Jcol, Jout)
            for i in range(6):
                J[k, i, col] = Jout[i]
        for i in range(3):
            J[k, 3 + i, 5 + k] += axis[k, i]
    return R, p, v, c, J


@njit(cache=True)
def _strip_drag_into(nu_r, strip_p, strip_w, e, coeff, f):
    """f += quadratic cross-flow drag (thesis eq. 2.58-2.59) of one link, joint frame."""
    v0, v1, v2, w0, w1, w2 = nu_r[0], nu_r[1], nu_r[2], nu_r[3], nu_r[4], nu_r[5]
    for k in range(strip_p.shape[0]):
        p0, p1, p2 = strip_p[k, 0], strip_p[k, 1], strip_p[k, 2]
        a0 = v0 + w1 * p2 - w2 * p1
        a1 = v1 + w2 * p0 - w0 * p2
        a2 = v2 + w0 * p1 - w1 * p0
        along = a0 * e[0] + a1 * e[1] + a2 * e[2]
        n0, n1, n2 = a0 - along * e[0], a1 - along * e[1], a2 - along * e[2]
        g = -coeff * strip_w[k] * np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        f0, f1, f2 = g * n0, g * n1, g * n2
        f[0] += f0
        f[1] += f1
        f[2] += f2
        f[3] += p1 * f2 - p2 * f1
        f[4] += p2 * f0 - p0 * f2
        f[5] += p0 * f1 - p1 * f0


@njit(cache=True)
def _axial_drag_into(nu_r, c, e, coeff, f):
    """f += axial drag -X_uu |u| u e of one link (SPEC.md, profile physical), u the relative
    velocity of the link centre c along the link axis e, all in the joint frame."""
    w0, w1, w2 = nu_r[3], nu_r[4], nu_r[5]
    a0 = nu_r[0] + w1 * c[2] - w2 * c[1]
    a1 = nu_r[1] + w2 * c[0] - w0 * c[2]
    a2 = nu_r[2] + w0 * c[1] - w1 * c[0]
    u = a0 * e[0] + a1 * e[1] + a2 * e[2]
    g = -coeff * abs(u) * u
    f0, f1, f2 = g * e[0], g * e[1], g * e[2]
    f[0] += f0
    f[1] += f1
    f[2] += f2
    f[3] += c[1] * f2 - c[2] * f1
    f[4] += c[2] * f0 - c[0] * f2
    f[5] += c[0] * f1 - c[1] * f0


@njit(cache=True)
def _matvec6(A, x, out, sign):
    for i in range(6):
        s = 0.0
        for j in range(6):
            s += A[i, j] * x[j]
        out[i] += sign * s


@njit(cache=True, inline="always")
def _subtract_inertial_force(I, acc, nu, f, mu, tmp):
    """f -= I acc + nu x* (I nu): the inertial force of a spatial inertia I (6,6) with
    acceleration acc and twist nu (mu, tmp are (6,) scratch)."""
    _matvec6(I, acc, f, -1.0)
    for k in range(6):
        mu[k] = 0.0
    _matvec6(I, nu, mu, 1.0)
    _cross_force_into(nu, mu, tmp)
    for k in range(6):
        f[k] -= tmp[k]


@njit(cache=True)
def eom_terms(
    q, zeta, thrust, tau_joint, v_c_n,
    parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
    restoring=True,
):
    """M(q) (nv,nv) and the right-hand side (nv,) of M zeta_dot = rhs (thesis eq. 2.76),
    plus the body Jacobians (nb,6,nv) and rotations (nb,3,3) for reuse. ``restoring=False``
    leaves out gravity and buoyancy (for feed-forward of the velocity-dependent forces)."""
    R, p, v, c, J = chain_kinematics(q, zeta, parent, E, r, axis)
    nv = zeta.shape[0]
    nthr = thrust.shape[0]
    M = np.zeros((nv, nv))
    rhs = np.zeros(nv)
    for j in range(tau_joint.shape[0]):
        rhs[6 + j] += tau_joint[j]
    f = np.empty(6)
    tmp = np.empty(6)
    mu = np.zeros(6)
    nu_r = np.empty(6)
    acc = np.empty(6)
    IJ = np.empty((6, nv))
    for i in range(link_body.shape[0]):
        b = link_body[i]
        Rb = R[b]
        nu = v[b]
        cb = c[b]
        # current in the link frame, relative velocity and d/dt of the current (eq. 2.74-2.76)
        vc0 = Rb[0, 0] * v_c_n[0] + Rb[1, 0] * v_c_n[1] + Rb[2, 0] * v_c_n[2]
        vc1 = Rb[0, 1] * v_c_n[0] + Rb[1, 1] * v_c_n[1] + Rb[2, 1] * v_c_n[2]
        vc2 = Rb[0, 2] * v_c_n[0] + Rb[1, 2] * v_c_n[1] + Rb[2, 2] * v_c_n[2]
        for k in range(6):
            nu_r[k] = nu[k]
            acc[k] = cb[k]
        nu_r[0] -= vc0
        nu_r[1] -= vc1
        nu_r[2] -= vc2
        # acc = c - nu_c_dot, nu_c_dot = [-w x v_c; 0]
        acc[0] += nu[4] * vc2 - nu[5] * vc1
        acc[1] += nu[5] * vc0 - nu[3] * vc2
        acc[2] += nu[3] * vc1 - nu[4] * vc0
        for k in range(6):
            f[k] = 0.0
        Irb = I_RB[i]
        Ma = M_A[i]
        # the same Newton-Euler form twice: the body on its own motion, the entrained water
        # (Kirchhoff) on the motion relative to the current
        _subtract_inertial_force(Irb, cb, nu, f, mu, tmp)
        _subtract_inertial_force(Ma, acc, nu_r, f, mu, tmp)
        _matvec6(D_L[i], nu_r, f, -1.0)
        if drag_coeff[i] != 0.0:
            _strip_drag_into(nu_r, strip_p[i], strip_w[i], link_axis[i], drag_coeff[i], f)
        if axial_coeff[i] != 0.0:
            _axial_drag_into(nu_r, link_centre[i], link_axis[i], axial_coeff[i], f)
        Gi = G[i]
        Wi = W_thr[i]
        for k in range(6):
            s = 0.0
            if restoring:
                s = Gi[k, 0] * Rb[2, 0] + Gi[k, 1] * Rb[2, 1] + Gi[k, 2] * Rb[2, 2]
            for t in range(nthr):
                s += Wi[k, t] * thrust[t]
            f[k] += s
        Jb = J[b]
        ncol = min(6 + b, nv)  # in a chain, body b moves with the free-flyer and joints 1..b
        for a in range(ncol):
            s = 0.0
            for k in range(6):
                s += Jb[k, a] * f[k]
            rhs[a] += s
        for k in range(6):
            for a in range(ncol):
                s = 0.0
                for l in range(6):
                    s += (Irb[k, l] + Ma[k, l]) * Jb[l, a]
                IJ[k, a] = s
        for a in range(ncol):
            for bb in range(a, ncol):
                s = 0.0
                for k in range(6):
                    s += Jb[k, a] * IJ[k, bb]
                M[a, bb] += s
    for a in range(nv):
        M[a, a] += armature[a]
        for bb in range(a + 1, nv):
            M[bb, a] = M[a, bb]
    return M, rhs, J, R


@njit(cache=True)
def cholesky_solve(M, rhs):
    """x with M x = rhs for a symmetric positive definite M (small, dense)."""
    n = M.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        L[j, j] = np.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = rhs[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def acceleration(
    q, zeta, thrust, tau_joint, v_c_n,
    parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
):
    """(nv,) zeta_dot of eq. 2.76 (Cholesky solve of M zeta_dot = rhs; M is SPD)."""
    M, rhs, _, _ = eom_terms(
        q, zeta, thrust, tau_joint, v_c_n,
        parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
    )
    return cholesky_solve(M, rhs)


# ---------------------------------------------------------------------------------------
# Integration: RK4 in the chart (p, R) = (p0 + dp, R0 exp(dphi)) of R^3 x SO(3) x R^nj
# (Runge-Kutta-Munthe-Kaas). dp_dot = R v (NED), dphi_dot = Jr^-1(dphi) omega, joints plain.
# Fourth order on the group; the quaternion is renormalised at every chart evaluation.


@njit(cache=True)
def _quat_mul_exp(q0, phi, out):
    """out[3:7] = q0 (x) exp(phi) for quaternions stored x, y, z, w (Hamilton product)."""
    th = np.sqrt(phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
    if th < 1e-12:
        s = 0.5
        cw = 1.0
    else:
        s = np.sin(0.5 * th) / th
        cw = np.cos(0.5 * th)
    bx, by, bz, bw = s * phi[0], s * phi[1], s * phi[2], cw
    ax, ay, az, aw = q0[3], q0[4], q0[5], q0[6]
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    w = aw * bw - ax * bx - ay * by - az * bz
    n = np.sqrt(x * x + y * y + z * z + w * w)
    out[3] = x / n
    out[4] = y / n
    out[5] = z / n
    out[6] = w / n


@njit(cache=True)
def chart_point(q0, delta, out):
    """out (nq,) = q0 (+) delta, delta (nv,) = [dp (NED, m); dphi (rad); d joints (rad)]."""
    for i in range(3):
        out[i] = q0[i] + delta[i]
    _quat_mul_exp(q0, delta[3:6], out)
    for j in range(7, q0.shape[0]):
        out[j] = q0[j] + delta[j - 1]


@njit(cache=True)
def _chart_rate(q, delta, zeta, out):
    """out (nv,) = d delta / dt for body velocity zeta at chart point delta (q = q0 (+) delta)."""
    R = _quat_xyzw_to_R(q[3], q[4], q[5], q[6])
    for i in range(3):
        out[i] = R[i, 0] * zeta[0] + R[i, 1] * zeta[1] + R[i, 2] * zeta[2]
    p0, p1, p2 = delta[3], delta[4], delta[5]
    w0, w1, w2 = zeta[3], zeta[4], zeta[5]
    th2 = p0 * p0 + p1 * p1 + p2 * p2
    # Jr^-1(phi) w = w + 1/2 phi x w + k phi x (phi x w)
    if th2 < 1e-10:
        k = 1.0 / 12.0
    else:
        th = np.sqrt(th2)
        k = 1.0 / th2 - (1.0 + np.cos(th)) / (2.0 * th * np.sin(th))
    c0 = p1 * w2 - p2 * w1
    c1 = p2 * w0 - p0 * w2
    c2 = p0 * w1 - p1 * w0
    d0 = p1 * c2 - p2 * c1
    d1 = p2 * c0 - p0 * c2
    d2 = p0 * c1 - p1 * c0
    out[3] = w0 + 0.5 * c0 + k * d0
    out[4] = w1 + 0.5 * c1 + k * d1
    out[5] = w2 + 0.5 * c2 + k * d2
    for j in range(6, zeta.shape[0]):
        out[j] = zeta[j]


@njit(cache=True)
def _shaft_rate(Omega, thrust_cmd, alive, model_id, tau, alpha, beta, ct, out):
    """Thruster shaft acceleration (see physics.thrusters): model 0 first-order, 1 Yoerger."""
    for k in range(Omega.shape[0]):
        if not alive[k]:
            out[k] = 0.0
        elif model_id == 1:
            u = alpha * thrust_cmd[k] / (beta * ct)
            out[k] = beta * u - alpha * Omega[k] * abs(Omega[k])
        else:
            target = np.sign(thrust_cmd[k]) * np.sqrt(abs(thrust_cmd[k]) / ct)
            out[k] = (target - Omega[k]) / tau


@njit(cache=True)
def _thrust(Omega, alive, ct, out):
    for k in range(Omega.shape[0]):
        out[k] = ct * Omega[k] * abs(Omega[k]) if alive[k] else 0.0


@njit(cache=True)
def rk4_step(
    q0, zeta0, Omega0, thrust_req, tau_joint, v_c_n, h,
    alive, u_max, u_min, model_id, tau_thr, alpha, beta, ct,
    parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
):
    """One RKMK4 step of h seconds with the thrust request and joint torques held (ZOH).
    The request is saturated to [u_min, u_max] and zeroed for dead thrusters here.
    Returns (q1 (nq,), zeta1 (nv,), Omega1 (r,))."""
    nv = zeta0.shape[0]
    nr = Omega0.shape[0]
    thrust_cmd = np.empty(nr)
    for k in range(nr):
        thrust_cmd[k] = min(max(thrust_req[k], u_min[k]), u_max[k]) if alive[k] else 0.0
    kD = np.zeros((4, nv))
    kz = np.zeros((4, nv))
    kO = np.zeros((4, nr))
    delta = np.zeros(nv)
    q = q0.copy()
    z = zeta0.copy()
    Om = Omega0.copy()
    T = np.empty(nr)
    coef = (0.0, 0.5, 0.5, 1.0)
    for st in range(4):
        if st > 0:
            c = coef[st] * h
            for i in range(nv):
                delta[i] = c * kD[st - 1, i]
                z[i] = zeta0[i] + c * kz[st - 1, i]
            for i in range(nr):
                Om[i] = Omega0[i] + c * kO[st - 1, i]
            chart_point(q0, delta, q)
        _thrust(Om, alive, ct, T)
        kz[st] = acceleration(
            q, z, T, tau_joint, v_c_n,
            parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
        )
        _chart_rate(q, delta, z, kD[st])
        _shaft_rate(Om, thrust_cmd, alive, model_id, tau_thr, alpha, beta, ct, kO[st])
    s = h / 6.0
    for i in range(nv):
        delta[i] = s * (kD[0, i] + 2.0 * kD[1, i] + 2.0 * kD[2, i] + kD[3, i])
        z[i] = zeta0[i] + s * (kz[0, i] + 2.0 * kz[1, i] + 2.0 * kz[2, i] + kz[3, i])
    for i in range(nr):
        Om[i] = Omega0[i] + s * (kO[0, i] + 2.0 * kO[1, i] + 2.0 * kO[2, i] + kO[3, i])
    q1 = np.empty_like(q0)
    chart_point(q0, delta, q1)
    return q1, z, Om


@njit(cache=True)
def control_terms(
    q, nu_cmd,
    parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
):
    """What a model-based controller needs at configuration q, joints locked:
    M6 (6,6) inertia about the BODY frame (rigid + added mass: base block of M(q)),
    tau_ff (6,) the BODY wrench that balances the velocity-dependent forces (Coriolis and
    damping, no current) at body velocity nu_cmd, and B6 (6,r) the thrust configuration."""
    nv = q.shape[0] - 1
    nr = W_thr.shape[2]
    nj = nv - 6
    z = np.zeros(nv)
    z[:6] = nu_cmd
    zero_t = np.zeros(nr)
    zero_j = np.zeros(nj)
    zero_c = np.zeros(3)
    M, rhs1, J, _ = eom_terms(
        q, z, zero_t, zero_j, zero_c,
        parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
        False,
    )
    B6 = np.zeros((6, nr))
    for i in range(link_body.shape[0]):
        Jb = J[link_body[i]]
        Wi = W_thr[i]
        for a in range(6):
            for t in range(nr):
                s = 0.0
                for k in range(6):
                    s += Jb[k, a] * Wi[k, t]
                B6[a, t] += s
    tau_ff = np.empty(6)
    for a in range(6):
        tau_ff[a] = -rhs1[a]
    return M[:6, :6].copy(), tau_ff, B6
