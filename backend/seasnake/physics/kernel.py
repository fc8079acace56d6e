"""Compiled evaluation of the equations of motion (thesis eq. 2.76) for the hot loop.

The same physics as ``physics.dynamics.Dynamics`` (the Pinocchio-based reference, which the
tests compare against), written as passes over the kinematic chain and compiled with numba,
because the Python around Pinocchio, not Pinocchio, costs the time (ENVIRONMENT.md: ~40 us per
naive step). The chain description comes from the Pinocchio model:

- body 0 is the free-flyer (head link), bodies 1..nj revolute joints about ``axis[k]``
  (a unit vector in the joint frame) with parent ``parent[k]`` (< k) and fixed placement
  (``E[k]``, ``r[k]``) of the joint frame in the parent joint frame at zero angle;
- every quantity of a body is expressed in its joint frame; links are carried by the
  bodies ``link_body``, their constant matrices pre-transformed into those joint frames.

Spatial vectors are [linear; angular] as in Pinocchio and Fossen.

One evaluation (``eval_into``) is three passes over the chain:

1. configuration (``q`` only, cached in the workspace): joint rotations, every body's pose in
   the BASE (body 0) frame, the joint axes as base-frame twists ``S0``, and the mass matrix by
   the composite-rigid-body algorithm done in the base frame: each link's 6x6 inertia
   (rigid + added mass) is carried once into the base frame, composites are then plain sums
   over subtrees, ``M[:6, :6] = Ic[0]``, ``M[:6, j] = Ic[j] S0[j]``,
   ``M[i, j] = S0[i] . Ic[j] S0[j]`` (i an ancestor of j); then its Cholesky factor;
2. velocities: body twists and bias accelerations (J_dot zeta) from the root outward, the net
   link wrenches (Newton-Euler of body and entrained water, damping, drag, restoring, thrust),
   carried to the base frame and summed from the leaves in: ``rhs[j] = S0[j] . F[j] + tau_j``;
3. the Cholesky solve.

Allocation-free entry points (for compiled callers such as ``sim.engine``) work on two
namedtuples of arrays made once: ``KernelChain`` (constants, ``ChainArrays.kernel()``) and
``KernelWork`` (scratch, ``make_work(chain)``), plus ``KernelThrusters`` for the shaft model:

- ``eval_into(q, zeta, thrust, tau_joint, v_c_n, restoring, ch, w, zeta_dot)``;
- ``rhs_into(q, zeta, thrust, tau_joint, v_c_n, restoring, ch, w, rhs)``: the right-hand side
  only, at any velocity, reusing M;
- ``control_terms_into(q, nu_cmd, ch, w, M6, tau_ff, B6)``;
- ``rk4_step_into(q0, zeta0, Omega0, thrust_req, tau_joint, v_c_n, h, th, ch, w, q1, zeta1, Omega1)``;
- ``plant_step_into(...)``: ``n_sub`` RK4 steps of one control period in place.

The workspace caches the configuration terms (poses, M, its factor) of the last configuration
it saw, keyed by the values of ``q``: ``control_terms_into`` at a state's ``q`` followed by
``rk4_step_into`` from that state reuses them in the first RK stage (only the velocity pass is
redone), with no flag to pass and no way to reuse stale terms. A workspace is scratch for one
thread at a time; give each thread (and each compiled loop) its own. Outputs may alias inputs
(``rk4_step_into(q, z, O, ..., q, z, O)`` steps in place).

The allocating functions of the earlier API (``eom_terms``, ``acceleration``, ``rk4_step``,
``control_terms``, with the chain as ``ChainArrays.as_tuple()``) remain, as wrappers that build
a chain and a workspace per call: for one-off calls, not for loops.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from seasnake.physics.hydro import LinkHydro, restoring_matrix
from seasnake.robot.model import RobotModel

_FAST = dict(cache=True, _nrt=False, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
"""Options of the allocation-free functions: no reference counting (numba's NRT increfs and
decrefs every array taken out of the chain and workspace tuples, atomically: that was most
of the time), no zero-division checks (a division by zero gives inf / nan, which the plant's
finiteness check reports), and the fast-math flags that let LLVM fuse and reorder sums
(contract, reassoc, nsz, arcp; not nnan / ninf: a diverging state must stay nan / inf).
Such a function cannot allocate."""

KernelChain = namedtuple(
    "KernelChain",
    [
        "parent", "E", "r", "axis", "link_body", "I_RB", "M_A", "I_link", "D_L", "G", "strip_p", "strip_w",
        "link_axis", "drag_coeff", "link_centre", "axial_coeff", "armature", "thr_link", "thr_wrench",
        "axis_id", "body_link", "serial",
    ],
)
KernelChain.__doc__ = """Constant arrays of the compiled kernel (``ChainArrays.kernel()``): those of
``ChainArrays`` less ``W_thr``, plus ``I_link`` (N, 6, 6) = I_RB + M_A, and the thrusters as
``thr_link`` (r,) int, the link each thruster sits on, and ``thr_wrench`` (r, 6), its wrench
per newton in that link's joint frame; for the fast paths ``axis_id`` (nb,) int, 0 / 1 / 2 for a
joint about that coordinate axis with E = identity (-1 otherwise), ``body_link`` (nb,) int, the
link a body carries (-1 none), ``serial`` (1,) int, 1 for a serial chain (parent[k] = k - 1) with
at most one link per body."""

KernelThrusters = namedtuple("KernelThrusters", ["alive", "u_max", "u_min", "model_id", "tau", "alpha", "beta", "ct"])
KernelThrusters.__doc__ = """Thruster constants of ``rk4_step_into``: alive (r,) bool, u_max, u_min
(r,) N, model_id 0 first-order / 1 Yoerger, tau s, alpha, beta, ct (physics.thrusters)."""

KernelWork = namedtuple(
    "KernelWork",
    [
        "qc", "flags", "Rw", "Rrel", "R0b", "p0b", "S0", "Ic", "M", "L", "dinv", "v", "c", "Fc", "fthr",
        "s6", "s33", "s3", "rhs", "y", "zc", "zr", "zj", "z3", "kD", "kz", "kO", "delta", "qs", "zs", "Os", "T",
        "Tcmd",
    ],
)
KernelWork.__doc__ = """Scratch of the compiled kernel (``make_work``). ``qc`` (nq,) is the configuration
the cached terms belong to, ``flags`` (3,) int which of them are valid: poses, M, factor. After an
evaluation at q: ``Rw`` (3,3) base rotation (BODY -> NED), ``R0b`` (nb,3,3) / ``p0b`` (nb,3)
body poses in the base frame, ``S0`` (nb,6) joint axes as base-frame twists, ``Ic`` (nb,6,6)
composite inertias (base frame), ``M`` (nv,nv), ``L`` its Cholesky factor (lower), ``v`` /
``c`` (nb,6) body twists / bias accelerations of the last velocity pass. The rest is scratch.
Read these from a compiled caller if useful; never write them."""


@dataclass(frozen=True)
class ChainArrays:
    """Constant arrays of the chain and its links, for the compiled kernel."""

    parent: np.ndarray  # (nb,) int, parent body (-1 for the free-flyer)
    E: np.ndarray  # (nb, 3, 3) joint-frame rotation in the parent frame at zero angle
    r: np.ndarray  # (nb, 3) joint-frame origin in the parent frame, m
    axis: np.ndarray  # (nb, 3) revolute axis in the joint frame (unused for body 0)
    link_body: np.ndarray  # (N,) int, body that carries each link
    I_RB: np.ndarray  # (N, 6, 6) rigid spatial inertia of each link, joint frame
    M_A: np.ndarray  # (N, 6, 6) added mass, joint frame
    D_L: np.ndarray  # (N, 6, 6) linear damping, joint frame
    G: np.ndarray  # (N, 6, 3) restoring matrix: wrench = G @ (R^T e_z), joint frame
    W_thr: np.ndarray  # (N, 6, r) wrench per newton of thrust, joint frame
    strip_p: np.ndarray  # (N, K, 3) strip points on the link axis, joint frame, m
    strip_w: np.ndarray  # (N, K) strip weights, m
    link_axis: np.ndarray  # (N, 3) link axis in the joint frame
    drag_coeff: np.ndarray  # (N,) rho C_D r
    link_centre: np.ndarray  # (N, 3) link centre in the joint frame, m
    axial_coeff: np.ndarray  # (N,) X_uu of the axial drag at the centre, kg/m
    armature: np.ndarray  # (nv,) kg m^2 added to the diagonal of M (joint motors)

    @staticmethod
    def from_model(robot: RobotModel, hydro: LinkHydro | None = None) -> "ChainArrays":
        h = hydro if hydro is not None else LinkHydro.from_spec(robot.spec)
        model = robot.model
        nb = model.njoints - 1  # pinocchio joint 0 is the universe
        parent = np.array([model.parents[j] - 1 for j in range(1, nb + 1)], dtype=np.int64)
        E = np.stack([model.jointPlacements[j].rotation for j in range(1, nb + 1)])
        r = np.stack([model.jointPlacements[j].translation for j in range(1, nb + 1)])
        axis = np.zeros((nb, 3))
        for j in range(2, nb + 1):
            short = model.joints[j].shortname()
            axis[j - 1] = {"JointModelRX": (1, 0, 0), "JointModelRY": (0, 1, 0), "JointModelRZ": (0, 0, 1)}[short]
        link_body = np.array([j - 1 for j in robot.link_joint_ids], dtype=np.int64)
        n = len(link_body)
        I_RB = np.stack([model.inertias[j].matrix() for j in robot.link_joint_ids])
        A = [X.inverse().action for X in robot.X_JL]  # joint twist -> link-centre twist
        M_A = np.stack([a.T @ m @ a for a, m in zip(A, h.M_A)])
        D_L = np.stack([a.T @ d @ a for a, d in zip(A, h.D_L)])
        G = np.stack(
            [a.T @ restoring_matrix(w, b, h.r_g, h.r_b) @ X.rotation.T for a, w, b, X in zip(A, h.W, h.B, robot.X_JL)]
        )
        W_L = np.zeros((n, 6, robot.spec.n_thrusters))
        for k, t in enumerate(robot.spec.thrusters):
            ax = np.asarray(t.axis)
            W_L[t.link - 1, :3, k] = ax
            W_L[t.link - 1, 3:, k] = np.cross(np.asarray(t.position_m), ax)
        W_thr = np.stack([a.T @ w for a, w in zip(A, W_L)])
        link_axis = np.stack([X.rotation[:, 0] for X in robot.X_JL])
        strip_p = np.stack(
            [X.translation[None, :] + sx[:, None] * X.rotation[:, 0][None, :] for X, sx in zip(robot.X_JL, h.strip_x)]
        )
        return ChainArrays(
            parent=parent, E=E, r=r, axis=axis, link_body=link_body, I_RB=I_RB, M_A=M_A, D_L=D_L, G=G,
            W_thr=W_thr, strip_p=strip_p, strip_w=np.ascontiguousarray(h.strip_w), link_axis=link_axis,
            drag_coeff=np.ascontiguousarray(h.drag_coeff, dtype=np.float64),
            link_centre=np.stack([np.asarray(X.translation, float) for X in robot.X_JL]),
            axial_coeff=np.ascontiguousarray(h.axial_coeff, dtype=np.float64),
            armature=np.asarray(model.armature, dtype=np.float64).copy(),
        )

    def as_tuple(self) -> tuple:
        """The chain as the flat arguments of the allocating API (``eom_terms`` etc.)."""
        return (
            self.parent, self.E, self.r, self.axis, self.link_body, self.I_RB, self.M_A, self.D_L, self.G,
            self.W_thr, self.strip_p, self.strip_w, self.link_axis, self.drag_coeff, self.link_centre,
            self.axial_coeff, self.armature,
        )

    def kernel(self) -> KernelChain:
        """The chain for the allocation-free entry points (contiguous copies)."""
        return _kernel_chain(*self.as_tuple())


def _thruster_links(W_thr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(thr_link (r,), thr_wrench (r, 6)) from the per-link wrench matrices (N, 6, r): each
    thruster acts on one link (a column that is zero on every link acts on none: link 0, zero
    wrench)."""
    n, _, nr = W_thr.shape
    thr_link = np.zeros(nr, dtype=np.int64)
    thr_wrench = np.zeros((nr, 6))
    for t in range(nr):
        on = [i for i in range(n) if np.any(W_thr[i, :, t] != 0.0)]
        if len(on) > 1:
            raise ValueError(f"thruster {t} acts on links {on}; the kernel takes one link per thruster")
        if on:
            thr_link[t] = on[0]
            thr_wrench[t] = W_thr[on[0], :, t]
    return thr_link, thr_wrench


def _kernel_chain(parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis,
                  drag_coeff, link_centre, axial_coeff, armature) -> KernelChain:
    parent = np.asarray(parent, dtype=np.int64)
    if np.any(parent[1:] >= np.arange(1, parent.size)) or parent[0] != -1:
        raise ValueError("bodies must come after their parents (parent[k] < k) with body 0 the root")
    thr_link, thr_wrench = _thruster_links(np.asarray(W_thr, float))
    E = np.asarray(E, float)
    axis = np.asarray(axis, float)
    link_body = np.asarray(link_body, np.int64)
    nb = parent.size
    axis_id = np.full(nb, -1, np.int64)
    for k in range(1, nb):
        for j in range(3):
            if np.array_equal(axis[k], np.eye(3)[j]) and np.array_equal(E[k], np.eye(3)):
                axis_id[k] = j
    body_link = np.full(nb, -1, np.int64)
    single = True
    for i, b in enumerate(link_body):
        single &= bool(body_link[b] == -1)
        body_link[b] = i
    serial = np.array([int(single and bool(np.all(parent[1:] == np.arange(nb - 1))))], np.int64)
    c = np.ascontiguousarray
    return KernelChain(
        parent=c(parent), E=c(E), r=c(r, float), axis=c(axis), link_body=c(link_body),
        I_RB=c(I_RB, float), M_A=c(M_A, float), I_link=c(np.asarray(I_RB, float) + np.asarray(M_A, float)),
        D_L=c(D_L, float), G=c(G, float), strip_p=c(strip_p, float), strip_w=c(strip_w, float),
        link_axis=c(link_axis, float), drag_coeff=c(drag_coeff, float), link_centre=c(link_centre, float),
        axial_coeff=c(axial_coeff, float), armature=c(armature, float), thr_link=thr_link, thr_wrench=thr_wrench,
        axis_id=axis_id, body_link=body_link, serial=serial,
    )


def make_work(ch: KernelChain) -> KernelWork:
    """A fresh workspace for the chain ``ch`` (one per thread / compiled loop)."""
    return _new_work(ch.parent.shape[0], ch.armature.shape[0], ch.link_body.shape[0], ch.thr_link.shape[0])


@njit(cache=True)
def _new_work(nb, nv, n_links, nr):
    """All the float scratch in one buffer (views): two allocations per workspace, so the
    allocating wrappers stay cheap when called in a loop."""
    nq = nv + 1
    sizes = (
        nq, 9, nb * 9, nb * 9, nb * 3, nb * 6, nb * 36, nv * nv, nv * nv, nv, nb * 6, nb * 6, nb * 6, n_links * 6,
        48, 72, 12, nv, nv, nv, nr, nv - 6, 3, 4 * nv, 4 * nv, 4 * nr, nv, nq, nv, nr, nr, nr,
    )
    total = 0
    for n in sizes:
        total += n
    buf = np.zeros(total)
    o = 0
    qc = buf[o:o + nq]
    o += nq
    qc[:] = np.nan
    Rw = buf[o:o + 9].reshape((3, 3))
    o += 9
    Rrel = buf[o:o + nb * 9].reshape((nb, 3, 3))
    o += nb * 9
    R0b = buf[o:o + nb * 9].reshape((nb, 3, 3))
    o += nb * 9
    p0b = buf[o:o + nb * 3].reshape((nb, 3))
    o += nb * 3
    S0 = buf[o:o + nb * 6].reshape((nb, 6))
    o += nb * 6
    Ic = buf[o:o + nb * 36].reshape((nb, 6, 6))
    o += nb * 36
    M = buf[o:o + nv * nv].reshape((nv, nv))
    o += nv * nv
    L = buf[o:o + nv * nv].reshape((nv, nv))
    o += nv * nv
    dinv = buf[o:o + nv]
    o += nv
    v = buf[o:o + nb * 6].reshape((nb, 6))
    o += nb * 6
    c = buf[o:o + nb * 6].reshape((nb, 6))
    o += nb * 6
    Fc = buf[o:o + nb * 6].reshape((nb, 6))
    o += nb * 6
    fthr = buf[o:o + n_links * 6].reshape((n_links, 6))
    o += n_links * 6
    s6 = buf[o:o + 48].reshape((8, 6))
    o += 48
    s33 = buf[o:o + 72].reshape((8, 3, 3))
    o += 72
    s3 = buf[o:o + 12].reshape((4, 3))
    o += 12
    rhs = buf[o:o + nv]
    o += nv
    y = buf[o:o + nv]
    o += nv
    zc = buf[o:o + nv]
    o += nv
    zr = buf[o:o + nr]
    o += nr
    zj = buf[o:o + nv - 6]
    o += nv - 6
    z3 = buf[o:o + 3]
    o += 3
    kD = buf[o:o + 4 * nv].reshape((4, nv))
    o += 4 * nv
    kz = buf[o:o + 4 * nv].reshape((4, nv))
    o += 4 * nv
    kO = buf[o:o + 4 * nr].reshape((4, nr))
    o += 4 * nr
    delta = buf[o:o + nv]
    o += nv
    qs = buf[o:o + nq]
    o += nq
    zs = buf[o:o + nv]
    o += nv
    Os = buf[o:o + nr]
    o += nr
    T = buf[o:o + nr]
    o += nr
    Tcmd = buf[o:o + nr]
    return KernelWork(
        qc, np.zeros(3, np.int64), Rw, Rrel, R0b, p0b, S0, Ic, M, L, dinv, v, c, Fc, fthr, s6, s33, s3, rhs, y, zc,
        zr, zj, z3, kD, kz, kO, delta, qs, zs, Os, T, Tcmd,
    )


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


@njit(**_FAST)
def _strip_drag_into(nu_r, strip_p, strip_w, e, coeff, f):
    """f += quadratic cross-flow drag (thesis eq. 2.58-2.59) of one link, joint frame."""
    v0, v1, v2, w0, w1, w2 = nu_r[0], nu_r[1], nu_r[2], nu_r[3], nu_r[4], nu_r[5]
    e0, e1, e2 = e[0], e[1], e[2]
    F0 = 0.0
    F1 = 0.0
    F2 = 0.0
    N0 = 0.0
    N1 = 0.0
    N2 = 0.0
    for k in range(strip_p.shape[0]):  # sums in locals: no store in the loop, so it vectorises
        p0, p1, p2 = strip_p[k, 0], strip_p[k, 1], strip_p[k, 2]
        a0 = v0 + w1 * p2 - w2 * p1
        a1 = v1 + w2 * p0 - w0 * p2
        a2 = v2 + w0 * p1 - w1 * p0
        along = a0 * e0 + a1 * e1 + a2 * e2
        n0, n1, n2 = a0 - along * e0, a1 - along * e1, a2 - along * e2
        g = -coeff * strip_w[k] * np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        f0, f1, f2 = g * n0, g * n1, g * n2
        F0 += f0
        F1 += f1
        F2 += f2
        N0 += p1 * f2 - p2 * f1
        N1 += p2 * f0 - p0 * f2
        N2 += p0 * f1 - p1 * f0
    f[0] += F0
    f[1] += F1
    f[2] += F2
    f[3] += N0
    f[4] += N1
    f[5] += N2


@njit(**_FAST)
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


# ---------------------------------------------------------------------------------------
# Allocation-free evaluation: configuration pass (cached), velocity pass, solve.


@njit(**_FAST, inline="always")
def _rot_axis_into(axis, theta, R):
    """R = rotation by theta about a unit axis (Rodrigues)."""
    c, s = np.cos(theta), np.sin(theta)
    x, y, z = axis[0], axis[1], axis[2]
    C = 1.0 - c
    R[0, 0] = c + x * x * C
    R[0, 1] = x * y * C - z * s
    R[0, 2] = x * z * C + y * s
    R[1, 0] = y * x * C + z * s
    R[1, 1] = c + y * y * C
    R[1, 2] = y * z * C - x * s
    R[2, 0] = z * x * C - y * s
    R[2, 1] = z * y * C + x * s
    R[2, 2] = c + z * z * C


@njit(**_FAST, inline="always")
def _quat_to_R_into(qx, qy, qz, qw, R):
    R[0, 0] = 1 - 2 * (qy * qy + qz * qz)
    R[0, 1] = 2 * (qx * qy - qz * qw)
    R[0, 2] = 2 * (qx * qz + qy * qw)
    R[1, 0] = 2 * (qx * qy + qz * qw)
    R[1, 1] = 1 - 2 * (qx * qx + qz * qz)
    R[1, 2] = 2 * (qy * qz - qx * qw)
    R[2, 0] = 2 * (qx * qz - qy * qw)
    R[2, 1] = 2 * (qy * qz + qx * qw)
    R[2, 2] = 1 - 2 * (qx * qx + qy * qy)


@njit(**_FAST)
def _positions_into(q, ch, w):
    """Configuration pass: Rw, Rrel, R0b, p0b, S0 of ``w`` at q."""
    parent, E, r, axis = ch.parent, ch.E, ch.r, ch.axis
    nb = parent.shape[0]
    _quat_to_R_into(q[3], q[4], q[5], q[6], w.Rw)
    R0b, p0b, S0, Rrel = w.R0b, w.p0b, w.S0, w.Rrel
    tmp = w.s33[0]
    for i in range(3):
        p0b[0, i] = 0.0
        for j in range(3):
            R0b[0, i, j] = 1.0 if i == j else 0.0
            Rrel[0, i, j] = R0b[0, i, j]
    for i in range(6):
        S0[0, i] = 0.0
    axis_id = ch.axis_id
    for k in range(1, nb):
        pa = parent[k]
        Rp = R0b[pa]
        j = axis_id[k]
        if j >= 0:
            # rotation about coordinate axis j: e_a -> c e_a + s e_b, e_b -> -s e_a + c e_b
            a = (j + 1) % 3
            b = (j + 2) % 3
            th = q[6 + k]
            cs, sn = np.cos(th), np.sin(th)
            Rr = Rrel[k]
            Rr[j, j] = 1.0
            Rr[j, a] = 0.0
            Rr[j, b] = 0.0
            Rr[a, j] = 0.0
            Rr[b, j] = 0.0
            Rr[a, a] = cs
            Rr[b, b] = cs
            Rr[b, a] = sn
            Rr[a, b] = -sn
            Rb = R0b[k]
            for i in range(3):
                ra, rb = Rp[i, a], Rp[i, b]
                Rb[i, a] = cs * ra + sn * rb
                Rb[i, b] = cs * rb - sn * ra
                Rb[i, j] = Rp[i, j]
        else:
            _rot_axis_into(axis[k], q[6 + k], tmp)
            _mat3_mul_into(E[k], tmp, Rrel[k])
            _mat3_mul_into(Rp, Rrel[k], R0b[k])
        r0, r1, r2 = r[k, 0], r[k, 1], r[k, 2]
        for i in range(3):
            p0b[k, i] = p0b[pa, i] + Rp[i, 0] * r0 + Rp[i, 1] * r1 + Rp[i, 2] * r2
        # joint axis as a base-frame twist [o x a; a] (o the joint origin)
        Rk = R0b[k]
        a0 = Rk[0, 0] * axis[k, 0] + Rk[0, 1] * axis[k, 1] + Rk[0, 2] * axis[k, 2]
        a1 = Rk[1, 0] * axis[k, 0] + Rk[1, 1] * axis[k, 1] + Rk[1, 2] * axis[k, 2]
        a2 = Rk[2, 0] * axis[k, 0] + Rk[2, 1] * axis[k, 1] + Rk[2, 2] * axis[k, 2]
        o0, o1, o2 = p0b[k, 0], p0b[k, 1], p0b[k, 2]
        S0[k, 0] = o1 * a2 - o2 * a1
        S0[k, 1] = o2 * a0 - o0 * a2
        S0[k, 2] = o0 * a1 - o1 * a0
        S0[k, 3] = a0
        S0[k, 4] = a1
        S0[k, 5] = a2


@njit(**_FAST)
def _rot_block(I, r0, c0, R, tmp, out):
    """out (3,3) = R I[r0:r0+3, c0:c0+3] R^T."""
    for i in range(3):
        for j in range(3):
            tmp[i, j] = R[i, 0] * I[r0, c0 + j] + R[i, 1] * I[r0 + 1, c0 + j] + R[i, 2] * I[r0 + 2, c0 + j]
    for i in range(3):
        for j in range(3):
            out[i, j] = tmp[i, 0] * R[j, 0] + tmp[i, 1] * R[j, 1] + tmp[i, 2] * R[j, 2]


@njit(**_FAST)
def _inertia_to_base_add(I, R, p, out, s33):
    """out (6,6) += X^T I X, X the motion transform base -> body for the body pose (R, p) in
    the base frame: the spatial inertia I (6,6, symmetric) of the body carried to the base.

    Rotate the 3x3 blocks (A B; B^T C) into base axes, then shift the origin by p:
    A' , B' - A'[p]x , C' + K + K^T - [p]x A'[p]x with K = [p]x B'."""
    A, B, C, tmp = s33[1], s33[2], s33[3], s33[4]
    N = s33[5]
    _rot_block(I, 0, 0, R, tmp, A)
    _rot_block(I, 0, 3, R, tmp, B)
    _rot_block(I, 3, 3, R, tmp, C)
    p0, p1, p2 = p[0], p[1], p[2]
    for i in range(3):  # N = A [p]x: rows A[i] x p
        N[i, 0] = A[i, 1] * p2 - A[i, 2] * p1
        N[i, 1] = A[i, 2] * p0 - A[i, 0] * p2
        N[i, 2] = A[i, 0] * p1 - A[i, 1] * p0
    for j in range(3):
        # K[:, j] = p x B[:, j]; P[:, j] = p x N[:, j]
        k0 = p1 * B[2, j] - p2 * B[1, j]
        k1 = p2 * B[0, j] - p0 * B[2, j]
        k2 = p0 * B[1, j] - p1 * B[0, j]
        C[0, j] -= p1 * N[2, j] - p2 * N[1, j]
        C[1, j] -= p2 * N[0, j] - p0 * N[2, j]
        C[2, j] -= p0 * N[1, j] - p1 * N[0, j]
        C[0, j] += k0
        C[1, j] += k1
        C[2, j] += k2
        C[j, 0] += k0
        C[j, 1] += k1
        C[j, 2] += k2
    for i in range(3):
        for j in range(3):
            out[i, j] += A[i, j]
            b = B[i, j] - N[i, j]
            out[i, 3 + j] += b
            out[3 + j, i] += b
            out[3 + i, 3 + j] += C[i, j]


@njit(**_FAST)
def _mass_column(k, F, ch, w):
    """Column 5 + k of M from F = Ic[k] S0[k] (and its mirror row)."""
    M, S0, parent = w.M, w.S0, ch.parent
    col = 5 + k
    s = S0[k]
    M[col, col] = s[0] * F[0] + s[1] * F[1] + s[2] * F[2] + s[3] * F[3] + s[4] * F[4] + s[5] * F[5] + ch.armature[col]
    j = parent[k]
    while j > 0:
        sj = S0[j]
        m = sj[0] * F[0] + sj[1] * F[1] + sj[2] * F[2] + sj[3] * F[3] + sj[4] * F[4] + sj[5] * F[5]
        M[5 + j, col] = m
        M[col, 5 + j] = m
        j = parent[j]
    for i in range(6):
        M[i, col] = F[i]
        M[col, i] = F[i]


@njit(**_FAST, inline="always")
def _inertia_times(I, s, F):
    """F (6,) = I (6,6) s (6,)."""
    for i in range(6):
        F[i] = I[i, 0] * s[0] + I[i, 1] * s[1] + I[i, 2] * s[2] + I[i, 3] * s[3] + I[i, 4] * s[4] + I[i, 5] * s[5]


@njit(**_FAST)
def _mass_into(ch, w):
    """M (nv,nv) of ``w`` by the composite-rigid-body algorithm in the base frame (needs the
    configuration pass). Every link's inertia is carried to the base frame once; composites
    are then plain sums: M[:6, :6] = Ic[0], M[:6, 5+k] = Ic[k] S0[k], M[5+j, 5+k] =
    S0[j] . Ic[k] S0[k] for j an ancestor of k. A serial chain keeps one running composite
    (only Ic[0] is then filled); a tree sums every body's."""
    parent, link_body, I_link, armature = ch.parent, ch.link_body, ch.I_link, ch.armature
    nb = parent.shape[0]
    nv = armature.shape[0]
    Ic, M = w.Ic, w.M
    F = w.s6[0]
    if ch.serial[0] == 1:
        C = Ic[0]
        for i in range(6):
            for j in range(6):
                C[i, j] = 0.0
        for k in range(nb - 1, 0, -1):
            li = ch.body_link[k]
            if li >= 0:
                _inertia_to_base_add(I_link[li], w.R0b[k], w.p0b[k], C, w.s33)
            _inertia_times(C, w.S0[k], F)
            _mass_column(k, F, ch, w)
        li = ch.body_link[0]
        if li >= 0:
            for i in range(6):
                for j in range(6):
                    C[i, j] += I_link[li, i, j]
    else:
        for b in range(nb):
            for i in range(6):
                for j in range(6):
                    Ic[b, i, j] = 0.0
        for i in range(link_body.shape[0]):
            b = link_body[i]
            if b == 0:
                for k in range(6):
                    for l in range(6):
                        Ic[0, k, l] += I_link[i, k, l]
            else:
                _inertia_to_base_add(I_link[i], w.R0b[b], w.p0b[b], Ic[b], w.s33)
        for k in range(nb - 1, 0, -1):
            pa = parent[k]
            for i in range(6):
                for j in range(6):
                    Ic[pa, i, j] += Ic[k, i, j]
        for a in range(nv):
            for b in range(nv):
                M[a, b] = 0.0
        for k in range(1, nb):
            _inertia_times(Ic[k], w.S0[k], F)
            _mass_column(k, F, ch, w)
    for i in range(6):
        for j in range(6):
            M[i, j] = Ic[0, i, j]
        M[i, i] += armature[i]


@njit(**_FAST)
def _factor_into(w):
    """L (lower) and 1/diag of the Cholesky factor of w.M (SPD)."""
    M, L, dinv = w.M, w.L, w.dinv
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        d = np.sqrt(s)
        L[j, j] = d
        dinv[j] = 1.0 / d
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s * dinv[j]


@njit(**_FAST)
def _solve_into(w, b, x):
    """x = M^-1 b with the factor in ``w`` (x may be b)."""
    L, dinv, y = w.L, w.dinv, w.y
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s * dinv[i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s * dinv[i]


@njit(**_FAST)
def _same_q(q, w):
    qc = w.qc
    for i in range(q.shape[0]):
        if q[i] != qc[i]:
            return False
    return True


@njit(**_FAST)
def ensure_configuration(q, ch, w, level):
    """Make the configuration terms of ``w`` those of q, up to ``level``: 1 poses, 2 and M,
    3 and its Cholesky factor. Recomputes only what the cache (keyed by q's values) lacks."""
    f = w.flags
    if not (f[0] == 1 and _same_q(q, w)):
        _positions_into(q, ch, w)
        for i in range(q.shape[0]):
            w.qc[i] = q[i]
        f[0] = 1
        f[1] = 0
        f[2] = 0
    if level >= 2 and f[1] == 0:
        _mass_into(ch, w)
        f[1] = 1
    if level >= 3 and f[2] == 0:
        _factor_into(w)
        f[2] = 1


@njit(**_FAST)
def _velocities_into(zeta, ch, w):
    """Body twists v and bias accelerations c (J_dot zeta) of ``w`` (joint frames)."""
    parent, r, axis = ch.parent, ch.r, ch.axis
    nb = parent.shape[0]
    v, c, Rrel = w.v, w.c, w.Rrel
    for i in range(6):
        v[0, i] = zeta[i]
        c[0, i] = 0.0
    for k in range(1, nb):
        pa = parent[k]
        qd = zeta[5 + k]
        _inv_motion_into(Rrel[k], r[k], v[pa], v[k])
        for i in range(3):
            v[k, 3 + i] += axis[k, i] * qd
        _inv_motion_into(Rrel[k], r[k], c[pa], c[k])
        # + v_k x_m (S qd), S = [0; axis]: [v x s_w; w x s_w]
        s0, s1, s2 = axis[k, 0] * qd, axis[k, 1] * qd, axis[k, 2] * qd
        vk = v[k]
        c[k, 0] += vk[1] * s2 - vk[2] * s1
        c[k, 1] += vk[2] * s0 - vk[0] * s2
        c[k, 2] += vk[0] * s1 - vk[1] * s0
        c[k, 3] += vk[4] * s2 - vk[5] * s1
        c[k, 4] += vk[5] * s0 - vk[3] * s2
        c[k, 5] += vk[3] * s1 - vk[4] * s0


@njit(**_FAST, inline="always")
def _force_to_base_add(R, p, f, out):
    """out += the wrench f (6,) of a body with pose (R, p) in the base frame, in the base frame:
    [R f_v; R f_w + p x R f_v]."""
    f0 = R[0, 0] * f[0] + R[0, 1] * f[1] + R[0, 2] * f[2]
    f1 = R[1, 0] * f[0] + R[1, 1] * f[1] + R[1, 2] * f[2]
    f2 = R[2, 0] * f[0] + R[2, 1] * f[1] + R[2, 2] * f[2]
    out[0] += f0
    out[1] += f1
    out[2] += f2
    out[3] += R[0, 0] * f[3] + R[0, 1] * f[4] + R[0, 2] * f[5] + p[1] * f2 - p[2] * f1
    out[4] += R[1, 0] * f[3] + R[1, 1] * f[4] + R[1, 2] * f[5] + p[2] * f0 - p[0] * f2
    out[5] += R[2, 0] * f[3] + R[2, 1] * f[4] + R[2, 2] * f[5] + p[0] * f1 - p[1] * f0


@njit(**_FAST)
def _rhs_core(zeta, thrust, tau_joint, v_c_n, restoring, ch, w, rhs):
    """rhs (nv,) of M zeta_dot = rhs at the configuration of ``w`` (poses must be valid)."""
    _velocities_into(zeta, ch, w)
    parent, link_body = ch.parent, ch.link_body
    nb = parent.shape[0]
    Rw, R0b, p0b, S0, v, c, Fc, fthr = w.Rw, w.R0b, w.p0b, w.S0, w.v, w.c, w.Fc, w.fthr
    n_links = link_body.shape[0]
    for i in range(n_links):
        for k in range(6):
            fthr[i, k] = 0.0
    for t in range(thrust.shape[0]):
        T = thrust[t]
        if T != 0.0:
            li = ch.thr_link[t]
            for k in range(6):
                fthr[li, k] += ch.thr_wrench[t, k] * T
    for b in range(nb):
        for k in range(6):
            Fc[b, k] = 0.0
    # down (R^T e_z) and current in the base frame
    d0 = w.s3[0]
    vcb0 = w.s3[1]
    for i in range(3):
        d0[i] = Rw[2, i]
        vcb0[i] = Rw[0, i] * v_c_n[0] + Rw[1, i] * v_c_n[1] + Rw[2, i] * v_c_n[2]
    f, mu, tmp, nu_r, acc = w.s6[0], w.s6[1], w.s6[2], w.s6[3], w.s6[4]
    still = v_c_n[0] == 0.0 and v_c_n[1] == 0.0 and v_c_n[2] == 0.0
    for i in range(n_links):
        b = link_body[i]
        Rb = R0b[b]
        nu = v[b]
        cb = c[b]
        # current in the link frame, relative velocity and d/dt of the current (eq. 2.74-2.76)
        vc0 = Rb[0, 0] * vcb0[0] + Rb[1, 0] * vcb0[1] + Rb[2, 0] * vcb0[2]
        vc1 = Rb[0, 1] * vcb0[0] + Rb[1, 1] * vcb0[1] + Rb[2, 1] * vcb0[2]
        vc2 = Rb[0, 2] * vcb0[0] + Rb[1, 2] * vcb0[1] + Rb[2, 2] * vcb0[2]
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
        Dl = ch.D_L[i]
        if still:
            # no current: nu_r = nu and acc = c, so body and water share one Newton-Euler form
            # with I_RB + M_A
            Il = ch.I_link[i]
            for k in range(6):
                s_c = 0.0
                s_v = 0.0
                s_d = 0.0
                for l in range(6):
                    s_c += Il[k, l] * cb[l]
                    s_v += Il[k, l] * nu[l]
                    s_d += Dl[k, l] * nu[l]
                f[k] = fthr[i, k] - s_c - s_d
                mu[k] = s_v
            _cross_force_into(nu, mu, acc)
            for k in range(6):
                f[k] -= acc[k]
        else:
            Irb = ch.I_RB[i]
            Ma = ch.M_A[i]
            # the same Newton-Euler form twice: the body on its own motion, the entrained water
            # (Kirchhoff) on the motion relative to the current; then linear damping
            for k in range(6):
                s_rc = 0.0
                s_rv = 0.0
                s_ac = 0.0
                s_av = 0.0
                s_d = 0.0
                for l in range(6):
                    s_rc += Irb[k, l] * cb[l]
                    s_rv += Irb[k, l] * nu[l]
                    s_ac += Ma[k, l] * acc[l]
                    s_av += Ma[k, l] * nu_r[l]
                    s_d += Dl[k, l] * nu_r[l]
                f[k] = fthr[i, k] - s_rc - s_ac - s_d
                mu[k] = s_rv
                tmp[k] = s_av
            _cross_force_into(nu, mu, acc)  # acc is free now: reuse as scratch
            for k in range(6):
                f[k] -= acc[k]
            _cross_force_into(nu_r, tmp, acc)
            for k in range(6):
                f[k] -= acc[k]
        if ch.drag_coeff[i] != 0.0:
            _strip_drag_into(nu_r, ch.strip_p[i], ch.strip_w[i], ch.link_axis[i], ch.drag_coeff[i], f)
        if ch.axial_coeff[i] != 0.0:
            _axial_drag_into(nu_r, ch.link_centre[i], ch.link_axis[i], ch.axial_coeff[i], f)
        if restoring:
            Gi = ch.G[i]
            db0 = Rb[0, 0] * d0[0] + Rb[1, 0] * d0[1] + Rb[2, 0] * d0[2]
            db1 = Rb[0, 1] * d0[0] + Rb[1, 1] * d0[1] + Rb[2, 1] * d0[2]
            db2 = Rb[0, 2] * d0[0] + Rb[1, 2] * d0[1] + Rb[2, 2] * d0[2]
            for k in range(6):
                f[k] += Gi[k, 0] * db0 + Gi[k, 1] * db1 + Gi[k, 2] * db2
        if b == 0:
            for k in range(6):
                Fc[0, k] += f[k]
        else:
            _force_to_base_add(Rb, p0b[b], f, Fc[b])
    for k in range(nb - 1, 0, -1):
        Fk = Fc[k]
        s = S0[k]
        rhs[5 + k] = (s[0] * Fk[0] + s[1] * Fk[1] + s[2] * Fk[2] + s[3] * Fk[3] + s[4] * Fk[4] + s[5] * Fk[5]
                      + tau_joint[k - 1])
        pa = parent[k]
        for i in range(6):
            Fc[pa, i] += Fk[i]
    for i in range(6):
        rhs[i] = Fc[0, i]


@njit(**_FAST)
def rhs_into(q, zeta, thrust, tau_joint, v_c_n, restoring, ch, w, rhs):
    """rhs (nv,) of M(q) zeta_dot = rhs (thesis eq. 2.76) at (q, zeta): thrust (r,) N,
    tau_joint (nj,) N m, v_c_n (3,) m/s current in NED; ``restoring=False`` leaves out
    gravity and buoyancy. Reuses the configuration terms cached in ``w`` when q matches, so
    evaluating several velocities at one q costs one configuration pass."""
    ensure_configuration(q, ch, w, 1)
    _rhs_core(zeta, thrust, tau_joint, v_c_n, restoring, ch, w, rhs)


@njit(**_FAST)
def eval_into(q, zeta, thrust, tau_joint, v_c_n, restoring, ch, w, zeta_dot):
    """zeta_dot (nv,) of eq. 2.76 at (q, zeta), no allocation. After the call ``w.M`` is M(q)
    and ``w.rhs`` the right-hand side (zeta_dot may be w.rhs)."""
    ensure_configuration(q, ch, w, 3)
    _rhs_core(zeta, thrust, tau_joint, v_c_n, restoring, ch, w, w.rhs)
    _solve_into(w, w.rhs, zeta_dot)


@njit(**_FAST)
def acceleration_into(q, zeta, thrust, tau_joint, v_c_n, ch, w, zeta_dot):
    """zeta_dot (nv,) of eq. 2.76 with restoring forces: ``eval_into(..., True, ...)``."""
    eval_into(q, zeta, thrust, tau_joint, v_c_n, True, ch, w, zeta_dot)


@njit(**_FAST)
def control_terms_into(q, nu_cmd, ch, w, M6, tau_ff, B6):
    """What a model-based controller needs at configuration q, joints locked, no allocation:
    M6 (6,6) inertia about the BODY frame (rigid + added mass: base block of M(q)), tau_ff (6,)
    the BODY wrench that balances the velocity-dependent forces (Coriolis and damping, no
    current, no restoring) at body velocity nu_cmd (6,), B6 (6,r) the thrust configuration.

    Leaves M(q) (``w.M``) and the poses cached in ``w``: an ``rk4_step_into`` from q then skips
    them in its first stage (and factors M once)."""
    ensure_configuration(q, ch, w, 2)
    for i in range(6):
        for j in range(6):
            M6[i, j] = w.M[i, j]
    zc = w.zc
    for i in range(zc.shape[0]):
        zc[i] = nu_cmd[i] if i < 6 else 0.0
    _rhs_core(zc, w.zr, w.zj, w.z3, False, ch, w, w.y)
    for i in range(6):
        tau_ff[i] = -w.y[i]
    u = w.s6[5]
    for t in range(B6.shape[1]):
        b = ch.link_body[ch.thr_link[t]]
        for k in range(6):
            u[k] = 0.0
        _force_to_base_add(w.R0b[b], w.p0b[b], ch.thr_wrench[t], u)
        for k in range(6):
            B6[k, t] = u[k]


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


# ---------------------------------------------------------------------------------------
# Integration: RK4 in the chart (p, R) = (p0 + dp, R0 exp(dphi)) of R^3 x SO(3) x R^nj
# (Runge-Kutta-Munthe-Kaas). dp_dot = R v (NED), dphi_dot = Jr^-1(dphi) omega, joints plain.
# Fourth order on the group; the quaternion is renormalised at every chart evaluation.


@njit(**_FAST)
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


@njit(**_FAST)
def chart_point(q0, delta, out):
    """out (nq,) = q0 (+) delta, delta (nv,) = [dp (NED, m); dphi (rad); d joints (rad)]."""
    for i in range(3):
        out[i] = q0[i] + delta[i]
    _quat_mul_exp(q0, delta[3:6], out)
    for j in range(7, q0.shape[0]):
        out[j] = q0[j] + delta[j - 1]


@njit(**_FAST)
def _shaft_input_into(thrust_cmd, alive, model_id, alpha, beta, ct, out):
    """The part of the shaft acceleration held over a step (it depends on the held command only):
    model 0 the set-point speed sign(T) sqrt(|T| / C_t), model 1 beta u with
    u = alpha T / (beta C_t); 0 for dead thrusters. ``out`` may be ``thrust_cmd``."""
    for k in range(thrust_cmd.shape[0]):
        if not alive[k]:
            out[k] = 0.0
        elif model_id == 1:
            u = alpha * thrust_cmd[k] / (beta * ct)
            out[k] = beta * u
        else:
            out[k] = np.sign(thrust_cmd[k]) * np.sqrt(abs(thrust_cmd[k]) / ct)


@njit(**_FAST)
def _shaft_rate_held(Omega, x, alive, model_id, tau, alpha, out):
    """Shaft acceleration (r,) rad/s^2 from the held part x of ``_shaft_input_into``."""
    for k in range(Omega.shape[0]):
        if not alive[k]:
            out[k] = 0.0
        elif model_id == 1:
            out[k] = x[k] - alpha * Omega[k] * abs(Omega[k])
        else:
            out[k] = (x[k] - Omega[k]) / tau


@njit(cache=True)
def _shaft_rate(Omega, thrust_cmd, alive, model_id, tau, alpha, beta, ct, out):
    """Thruster shaft acceleration (r,) rad/s^2 (see physics.thrusters): model 0 first-order,
    1 Yoerger; the held part and the rate as the RK4 step forms them (for tests and one-off calls)."""
    x = np.empty(thrust_cmd.shape[0])
    _shaft_input_into(thrust_cmd, alive, model_id, alpha, beta, ct, x)
    _shaft_rate_held(Omega, x, alive, model_id, tau, alpha, out)


@njit(**_FAST)
def _thrust(Omega, alive, ct, out):
    for k in range(Omega.shape[0]):
        out[k] = ct * Omega[k] * abs(Omega[k]) if alive[k] else 0.0


@njit(**_FAST)
def _chart_rate_R(R, delta, zeta, out):
    """out (nv,) = d delta / dt for body velocity zeta at chart point delta, with R (3, 3) the
    rotation of the stage point q = q0 (+) delta."""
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
def _chart_rate(q, delta, zeta, out):
    """out (nv,) = d delta / dt for body velocity zeta at chart point delta (q = q0 (+) delta):
    ``_chart_rate_R`` with the rotation formed from q (for tests and one-off calls)."""
    _chart_rate_R(_quat_xyzw_to_R(q[3], q[4], q[5], q[6]), delta, zeta, out)


@njit(**_FAST)
def rk4_step_into(q0, zeta0, Omega0, thrust_req, tau_joint, v_c_n, h, th, ch, w, q1, zeta1, Omega1):
    """One RKMK4 step of h seconds with the thrust request (r,) N and joint torques (nj,) N m
    held (ZOH), current v_c_n (3,) m/s NED: writes q1 (nq,), zeta1 (nv,), Omega1 (r,), which
    may be q0, zeta0, Omega0 (in place). The request is saturated to [u_min, u_max] and zeroed
    for dead thrusters here (``th``: KernelThrusters). No allocation. The first stage reuses
    the configuration terms cached in ``w`` when they are q0's (after ``control_terms_into``
    at q0, say)."""
    nv = zeta0.shape[0]
    nr = Omega0.shape[0]
    alive = th.alive
    Tcmd, kD, kz, kO, delta, q, z, Om, T = w.Tcmd, w.kD, w.kz, w.kO, w.delta, w.qs, w.zs, w.Os, w.T
    for k in range(nr):
        Tcmd[k] = min(max(thrust_req[k], th.u_min[k]), th.u_max[k]) if alive[k] else 0.0
    _shaft_input_into(Tcmd, alive, th.model_id, th.alpha, th.beta, th.ct, Tcmd)  # once per step, not per stage
    for st in range(4):
        if st == 0:
            for i in range(nv):
                delta[i] = 0.0
                z[i] = zeta0[i]
            for i in range(nr):
                Om[i] = Omega0[i]
            for i in range(q0.shape[0]):
                q[i] = q0[i]
        else:
            c = 0.5 * h if st < 3 else h
            for i in range(nv):
                delta[i] = c * kD[st - 1, i]
                z[i] = zeta0[i] + c * kz[st - 1, i]
            for i in range(nr):
                Om[i] = Omega0[i] + c * kO[st - 1, i]
            chart_point(q0, delta, q)
        _thrust(Om, alive, th.ct, T)
        eval_into(q, z, T, tau_joint, v_c_n, True, ch, w, kz[st])
        _chart_rate_R(w.Rw, delta, z, kD[st])
        _shaft_rate_held(Om, Tcmd, alive, th.model_id, th.tau, th.alpha, kO[st])
    s = h / 6.0
    for i in range(nv):
        delta[i] = s * (kD[0, i] + 2.0 * kD[1, i] + 2.0 * kD[2, i] + kD[3, i])
        zeta1[i] = zeta0[i] + s * (kz[0, i] + 2.0 * kz[1, i] + 2.0 * kz[2, i] + kz[3, i])
    for i in range(nr):
        Omega1[i] = Omega0[i] + s * (kO[0, i] + 2.0 * kO[1, i] + 2.0 * kO[2, i] + kO[3, i])
    chart_point(q0, delta, q1)


@njit(**_FAST)
def plant_step_into(q, zeta, Omega, thrust_req, tau_joint, v_c_n, dt, n_sub, th, ch, w, q_out, zeta_out, Omega_out):
    """One control period dt: ``n_sub`` RKMK4 steps of dt / n_sub with the commands held,
    from (q, zeta, Omega) into (q_out, zeta_out, Omega_out) (which may be the inputs).
    Returns whether the result is finite."""
    for i in range(q.shape[0]):
        q_out[i] = q[i]
    for i in range(zeta.shape[0]):
        zeta_out[i] = zeta[i]
    for i in range(Omega.shape[0]):
        Omega_out[i] = Omega[i]
    h = dt / n_sub
    for _ in range(n_sub):
        rk4_step_into(q_out, zeta_out, Omega_out, thrust_req, tau_joint, v_c_n, h, th, ch, w, q_out, zeta_out, Omega_out)
    s = 0.0
    for i in range(q_out.shape[0]):
        s += q_out[i]
    for i in range(zeta_out.shape[0]):
        s += zeta_out[i]
    for i in range(Omega_out.shape[0]):
        s += Omega_out[i]
    return np.isfinite(s)


# ---------------------------------------------------------------------------------------
# The allocating API of before (chain as ``ChainArrays.as_tuple()``): wrappers that build a
# chain and a workspace per call.


@njit(cache=True)
def _legacy_chain(parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis,
                  drag_coeff, link_centre, axial_coeff, armature):
    n, _, nr = W_thr.shape
    thr_link = np.zeros(nr, np.int64)
    thr_wrench = np.zeros((nr, 6))
    for t in range(nr):
        for i in range(n):
            nz = False
            for k in range(6):
                if W_thr[i, k, t] != 0.0:
                    nz = True
            if nz:
                thr_link[t] = i
                for k in range(6):
                    thr_wrench[t, k] = W_thr[i, k, t]
    nb = parent.shape[0]
    axis_id = np.full(nb, -1, np.int64)
    body_link = np.full(nb, -1, np.int64)
    serial = np.ones(1, np.int64)
    for k in range(1, nb):
        if parent[k] != k - 1:
            serial[0] = 0
        eye = True
        for i in range(3):
            for j in range(3):
                if E[k, i, j] != (1.0 if i == j else 0.0):
                    eye = False
        for j in range(3):
            if eye and axis[k, j] == 1.0 and axis[k, (j + 1) % 3] == 0.0 and axis[k, (j + 2) % 3] == 0.0:
                axis_id[k] = j
    for i in range(link_body.shape[0]):
        if body_link[link_body[i]] != -1:
            serial[0] = 0
        body_link[link_body[i]] = i
    return KernelChain(
        parent, E, r, axis, link_body, I_RB, M_A, I_RB + M_A, D_L, G, strip_p, strip_w, link_axis, drag_coeff,
        link_centre, axial_coeff, armature, thr_link, thr_wrench, axis_id, body_link, serial,
    )


@njit(cache=True)
def eom_terms(
    q, zeta, thrust, tau_joint, v_c_n,
    parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
    restoring=True,
):
    """M(q) (nv,nv) and the right-hand side (nv,) of M zeta_dot = rhs (thesis eq. 2.76),
    plus the body Jacobians (nb,6,nv) and rotations (nb,3,3, body -> NED). ``restoring=False``
    leaves out gravity and buoyancy (for feed-forward of the velocity-dependent forces).
    Allocating; loops use ``rhs_into`` / ``eval_into``."""
    ch = _legacy_chain(parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis,
                       drag_coeff, link_centre, axial_coeff, armature)
    w = _new_work(parent.shape[0], zeta.shape[0], link_body.shape[0], thrust.shape[0])
    ensure_configuration(q, ch, w, 2)
    rhs = np.empty(zeta.shape[0])
    _rhs_core(zeta, thrust, tau_joint, v_c_n, restoring, ch, w, rhs)
    R, _, _, _, J = chain_kinematics(q, zeta, parent, E, r, axis)
    return w.M.copy(), rhs, J, R


@njit(cache=True)
def acceleration(
    q, zeta, thrust, tau_joint, v_c_n,
    parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
):
    """(nv,) zeta_dot of eq. 2.76 (Cholesky solve of M zeta_dot = rhs; M is SPD). Allocating;
    loops use ``acceleration_into``."""
    ch = _legacy_chain(parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis,
                       drag_coeff, link_centre, axial_coeff, armature)
    w = _new_work(parent.shape[0], zeta.shape[0], link_body.shape[0], thrust.shape[0])
    out = np.empty(zeta.shape[0])
    eval_into(q, zeta, thrust, tau_joint, v_c_n, True, ch, w, out)
    return out


@njit(cache=True)
def rk4_step(
    q0, zeta0, Omega0, thrust_req, tau_joint, v_c_n, h,
    alive, u_max, u_min, model_id, tau_thr, alpha, beta, ct,
    parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
):
    """One RKMK4 step of h seconds with the thrust request and joint torques held (ZOH).
    The request is saturated to [u_min, u_max] and zeroed for dead thrusters here.
    Returns (q1 (nq,), zeta1 (nv,), Omega1 (r,)). Allocating; loops use ``rk4_step_into``."""
    ch = _legacy_chain(parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis,
                       drag_coeff, link_centre, axial_coeff, armature)
    w = _new_work(parent.shape[0], zeta0.shape[0], link_body.shape[0], Omega0.shape[0])
    th = KernelThrusters(alive, u_max, u_min, model_id, tau_thr, alpha, beta, ct)
    q1 = np.empty_like(q0)
    z1 = np.empty_like(zeta0)
    O1 = np.empty_like(Omega0)
    rk4_step_into(q0, zeta0, Omega0, thrust_req, tau_joint, v_c_n, h, th, ch, w, q1, z1, O1)
    return q1, z1, O1


@njit(cache=True)
def control_terms(
    q, nu_cmd,
    parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis, drag_coeff, link_centre, axial_coeff, armature,
):
    """(M6 (6,6), tau_ff (6,), B6 (6,r)) at q: see ``control_terms_into``. Allocating."""
    ch = _legacy_chain(parent, E, r, axis, link_body, I_RB, M_A, D_L, G, W_thr, strip_p, strip_w, link_axis,
                       drag_coeff, link_centre, axial_coeff, armature)
    nr = W_thr.shape[2]
    w = _new_work(parent.shape[0], q.shape[0] - 1, link_body.shape[0], nr)
    M6 = np.empty((6, 6))
    tau_ff = np.empty(6)
    B6 = np.empty((6, nr))
    control_terms_into(q, nu_cmd, ch, w, M6, tau_ff, B6)
    return M6, tau_ff, B6


class CompiledDynamics:
    """Facade over the compiled kernel with the same calling convention as ``Dynamics``.
    Holds one workspace: not thread-safe, make one per thread."""

    def __init__(self, robot: RobotModel, hydro: LinkHydro | None = None):
        self.robot = robot
        self.chain = ChainArrays.from_model(robot, hydro)
        self._args = self.chain.as_tuple()
        self._ch = self.chain.kernel()
        self._w = make_work(self._ch)
        self.nv = robot.model.nv
        self._zero_thrust = np.zeros(robot.spec.n_thrusters)
        self._zero_tau = np.zeros(robot.spec.n_joints)
        self._zero_vc = np.zeros(3)

    def acceleration(self, q, zeta, thrust=None, tau_joint=None, v_c_n=None) -> np.ndarray:
        out = np.empty(self.nv)
        eval_into(
            np.asarray(q, float), np.asarray(zeta, float),
            self._zero_thrust if thrust is None else np.asarray(thrust, float),
            self._zero_tau if tau_joint is None else np.asarray(tau_joint, float),
            self._zero_vc if v_c_n is None else np.asarray(v_c_n, float),
            True, self._ch, self._w, out,
        )
        return out

    def terms(self, q, zeta, thrust=None, tau_joint=None, v_c_n=None):
        """(M, rhs, J, R) at the state: see ``eom_terms``."""
        return eom_terms(
            q, zeta,
            self._zero_thrust if thrust is None else thrust,
            self._zero_tau if tau_joint is None else tau_joint,
            self._zero_vc if v_c_n is None else v_c_n,
            *self._args,
        )

    def mass_matrix(self, q) -> np.ndarray:
        ensure_configuration(np.asarray(q, float), self._ch, self._w, 2)
        return self._w.M.copy()

    def thrust_configuration(self, q) -> np.ndarray:
        """(nv, r): generalised force per newton of each thruster (eq. 3.17-3.18)."""
        _, _, J, _ = self.terms(q, np.zeros(self.nv))
        ch = self.chain
        out = np.zeros((self.nv, ch.W_thr.shape[2]))
        for i, b in enumerate(ch.link_body):
            out += J[b].T @ ch.W_thr[i]
        return out
