"""Equations of motion of the underwater snake robot (thesis eq. 2.39 and 2.76).

    M(q) zeta_dot + C_RB(q, zeta) zeta + sum_i J_i^T [M_A,i nu_r,i_dot + nu_r,i x* M_A,i nu_r,i]
        + sum_i J_i^T [D_L,i nu_r,i + d_NL,i(nu_r,i)] + g(eta, q) = B(q) T + [0; tau_joint]

with d_NL,i the quadratic cross-flow strips (eq. 2.58-2.59) and, in the ``physical`` damping
profile, the axial drag X_uu |u| u at the link centre (SPEC.md).

with M(q) = M_RB(q) + sum_i J_i^T M_A,i J_i (eq. 2.40; M_RB from Pinocchio's CRBA) and
zeta = [nu; q_dot] (14,). J_i (6, 14) is the LOCAL Jacobian of link i's centre frame.

Formulation of the Coriolis terms (stated, and tested by energy conservation): the rigid-body
part C_RB zeta is Pinocchio's RNEA bias (``nonLinearEffects`` with gravity off). The added-mass
part is the same Newton-Euler form per link, with M_A,i in place of the rigid inertia: the
link's fluid momentum mu_i = M_A,i nu_r,i and the force nu_r,i x* mu_i (Kirchhoff's equations;
for a single body this is C_A(nu_r) nu_r of Fossen eq. 6.43/thesis eq. 2.44-2.45). The link
accelerations are nu_i_dot = J_i zeta_dot + a_bias,i (a_bias,i = J_i_dot zeta from Pinocchio's
forward kinematics), so the M_A,i J_i part joins M(q) and never uses a lagged acceleration.

Ocean current (eq. 2.72-2.76): nu_r,i = nu_i - [R_i^T v_c^n; 0]; the current is uniform and
held constant over one integration step, so d/dt (R_i^T v_c^n) = -omega_i x R_i^T v_c^n.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from scipy.linalg import block_diag

from seasnake.physics.hydro import LinkHydro, axial_drag, cross3, cross_force, crossflow_drag, restoring_matrix
from seasnake.robot.model import RobotModel


class Dynamics:
    """Forward dynamics of one robot. Holds the frozen model and one scratch ``pin.Data``:
    not thread-safe; make one per thread. All methods are functions of their arguments.

    Link quantities are stacked flat, link after link: a (6N,) vector holds the N link
    wrenches or twists, and the constant per-link matrices are block diagonal (6N, 6N).
    """

    def __init__(self, robot: RobotModel, hydro: LinkHydro | None = None):
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.hydro = h = hydro if hydro is not None else LinkHydro.from_spec(robot.spec)
        self.nv = robot.model.nv
        self.n_links = n = robot.spec.n_links
        self._joint_ids = robot.link_joint_ids
        self._frame_ids = robot.link_frame_ids
        # A_i maps a twist of the supporting joint frame to the link-centre frame (constant)
        self._A = block_diag(*[X.inverse().action for X in robot.X_JL])  # (6N, 6N)
        self._M_A = block_diag(*h.M_A)  # (6N, 6N)
        self._D_L = block_diag(*h.D_L)
        self._G = block_diag(*[restoring_matrix(w, b, h.r_g, h.r_b) for w, b in zip(h.W, h.B)])  # (6N, 3N)
        self._W_thr = self._unit_thrust_wrenches().transpose(0, 1, 2).reshape(6 * n, -1)  # (6N, r)
        self._drag_on = bool(np.any(h.drag_coeff))
        self._axial_on = bool(np.any(h.axial_coeff))
        self._zeros_v = np.zeros(self.nv)

    def _unit_thrust_wrenches(self) -> np.ndarray:
        """(N, 6, r): wrench on each link's centre, link frame, per newton of each thruster
        (the per-link columns of eq. 3.15)."""
        spec = self.robot.spec
        out = np.zeros((spec.n_links, 6, spec.n_thrusters))
        for k, t in enumerate(spec.thrusters):
            a = np.asarray(t.axis)
            out[t.link - 1, :3, k] = a
            out[t.link - 1, 3:, k] = np.cross(np.asarray(t.position_m), a)
        return out

    # -- kinematic quantities -----------------------------------------------------------
    def link_jacobians(self, q: np.ndarray | None = None) -> np.ndarray:
        """(6N, nv): LOCAL Jacobians of the link-centre frames, stacked (eq. 2.34-2.37).
        With ``q`` given, computes the joint Jacobians first; without, uses ``self.data``."""
        m, d = self.model, self.data
        if q is not None:
            pin.computeJointJacobians(m, d, q)
        return np.vstack([pin.getFrameJacobian(m, d, f, pin.LOCAL) for f in self._frame_ids])

    def _terms(self, q: np.ndarray, zeta: np.ndarray):
        """Rigid-body terms and link kinematics at (q, zeta)."""
        m, d = self.model, self.data
        pin.computeAllTerms(m, d, q, zeta)  # M_RB (full, with the armature), nle = C_RB zeta, J, v, a_bias
        J = self.link_jacobians()
        a_bias = self._A @ np.concatenate([d.a[j].vector for j in self._joint_ids])
        down = np.concatenate([d.oMi[j].rotation[2] for j in self._joint_ids])  # (3N,) R_i^T e_z
        return d.M, d.nle, J, a_bias, down

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """(nv, nv): M(q) = M_RB(q) + sum_i J_i^T M_A,i J_i (thesis eq. 2.40)."""
        M_RB, _, J, _, _ = self._terms(q, self._zeros_v)
        return M_RB + J.T @ self._M_A @ J

    # -- forward dynamics ---------------------------------------------------------------
    def link_wrenches(self, J, a_bias, down, zeta, v_c_n, thrust) -> np.ndarray:
        """(6N,) net hydrodynamic + hydrostatic + thrust wrench on every link, link frames,
        without the M_A J zeta_dot part, which lives in the mass matrix."""
        n = self.n_links
        nu = J @ zeta  # (6N,) link twists
        acc = a_bias
        if v_c_n is not None:
            # R_i^T v_c^n from the rows of R_i: down is row 3; rows 1, 2 via the stacked R
            R_T_vc = np.concatenate([self.data.oMi[j].rotation.T @ v_c_n for j in self._joint_ids])
            nu_r = nu.copy()
            nu_r.reshape(n, 6)[:, :3] -= R_T_vc.reshape(n, 3)
            nu_c_dot = np.zeros(6 * n)
            nu_c_dot.reshape(n, 6)[:, :3] = -cross3(nu.reshape(n, 6)[:, 3:], R_T_vc.reshape(n, 3))
            acc = a_bias - nu_c_dot
        else:
            nu_r = nu
        mu = self._M_A @ nu_r
        f = self._G @ down - self._M_A @ acc - self._D_L @ nu_r
        f -= cross_force(nu_r.reshape(n, 6), mu.reshape(n, 6)).ravel()
        if self._drag_on:
            h = self.hydro
            f += crossflow_drag(nu_r.reshape(n, 6), h.strip_x, h.strip_w, h.drag_coeff).ravel()
        if self._axial_on:
            f += axial_drag(nu_r.reshape(n, 6), self.hydro.axial_coeff).ravel()
        if thrust is not None:
            f += self._W_thr @ thrust
        return f

    def acceleration(
        self,
        q: np.ndarray,
        zeta: np.ndarray,
        thrust: np.ndarray | None = None,
        tau_joint: np.ndarray | None = None,
        v_c_n: np.ndarray | None = None,
        f_ext_gen: np.ndarray | None = None,
    ) -> np.ndarray:
        """(nv,) zeta_dot from eq. 2.76.

        q: (nq,) configuration; zeta: (nv,) [nu (BODY frame, m/s, rad/s); q_dot (rad/s)];
        thrust: (r,) N per thruster; tau_joint: (n_joints,) N m; v_c_n: (3,) m/s current in
        NED; f_ext_gen: (nv,) any further generalised force.
        """
        M_RB, nle, J, a_bias, down = self._terms(q, zeta)
        JT = J.T
        M = M_RB + JT @ self._M_A @ J
        rhs = JT @ self.link_wrenches(J, a_bias, down, zeta, v_c_n, thrust) - nle
        if tau_joint is not None:
            rhs[6:] += tau_joint
        if f_ext_gen is not None:
            rhs += f_ext_gen
        return np.linalg.solve(M, rhs)

    # -- energy -------------------------------------------------------------------------
    def kinetic_energy(self, q: np.ndarray, zeta: np.ndarray) -> float:
        """J: 1/2 zeta^T M(q) zeta, rigid body plus added mass."""
        return 0.5 * float(zeta @ self.mass_matrix(q) @ zeta)

    def potential_energy(self, q: np.ndarray) -> float:
        """J: potential of the restoring forces, sum_i (B_i z_CB,i - W_i z_CG,i) (NED, z down),
        so that -dV/dz gives weight down and buoyancy up."""
        pin.framesForwardKinematics(self.model, self.data, q)
        h = self.hydro
        V = 0.0
        for i, f in enumerate(self._frame_ids):
            X = self.data.oMf[f]
            z_g = X.translation[2] + X.rotation[2] @ h.r_g
            z_b = X.translation[2] + X.rotation[2] @ h.r_b
            V += h.B[i] * z_b - h.W[i] * z_g
        return float(V)

    def thrust_configuration(self, q: np.ndarray) -> np.ndarray:
        """(nv, r): generalised force per newton of each thruster, sum_i J_i^T W_i
        (thesis eq. 3.17-3.18). Rows 0-5 are B(q) of eq. 3.20-3.22 in the BODY frame; rows 6+
        the joint torques the thrust induces."""
        return self.link_jacobians(q).T @ self._W_thr
