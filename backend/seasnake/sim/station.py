"""Station keeping: the MIMO pose PID (thesis eq. 3.13) holding one link's pose against a
current, bounded allocation, thrusters, dynamics, with the joint PD holding the shape.

The controlled frame is a link's centre frame (link 3 by default, as the inspection loops
hold it): the error, twist and acceleration are expressed there and the wrench is mapped to
the head (BODY) frame where the allocation works. The controller is not told the current
(its feed-forward balances the robot's own motion only); the integral term takes the steady
drag, as on a vehicle without a current estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from seasnake.control.allocation import allocate_bounded
from seasnake.control.joint import JointGains, joint_pd
from seasnake.control.pose import PoseGains, PosePIDState, pose_error_body, pose_pid
from seasnake.physics.simulator import Plant
from seasnake.sim.guard import LoopGuard, guarded_step


@dataclass(frozen=True)
class StationRun:
    """Named time series at the control rate (time axis first)."""

    t: np.ndarray  # (n,) s
    q: np.ndarray  # (n, nq)
    zeta: np.ndarray  # (n, nv)
    thrust_cmd: np.ndarray  # (n, r) N, allocated
    alloc_error: np.ndarray  # (n, 6) B u - tau
    p_link_n: np.ndarray  # (n, 3) NED m, the controlled link's centre
    stop_reason: str | None = None

    def position_error_m(self, p_d_n: np.ndarray) -> np.ndarray:
        """(n,) m: distance of the controlled link's centre from ``p_d_n``."""
        return np.linalg.norm(self.p_link_n - np.asarray(p_d_n, float), axis=1)


def _quat(R: np.ndarray) -> np.ndarray:
    qq = pin.Quaternion(R)
    return np.array([qq.w, qq.x, qq.y, qq.z])


def hold_station(
    plant: Plant,
    q_d: np.ndarray,
    duration_s: float,
    v_c_n: np.ndarray | None = None,
    control_link: int = 3,
    error_limit: tuple[float, float] = (0.5, 0.3),
    guard: LoopGuard | None = None,
) -> StationRun:
    """Start at rest in the configuration ``q_d`` (nq,) and hold the pose of link
    ``control_link`` (1-based) there for ``duration_s`` in the constant current ``v_c_n``
    (3,) m/s NED. Shape held at q_d's joint angles."""
    robot = plant.robot
    spec = robot.spec
    pg, jg = PoseGains.from_spec(spec.control), JointGains.from_spec(spec.control)
    weights = np.asarray(spec.control.allocation_weights)
    tb = plant.thrusters
    q_d = np.asarray(q_d, float)
    qj_d = q_d[7:].copy()
    v_c = np.zeros(3) if v_c_n is None else np.asarray(v_c_n, float)
    data = robot.model.createData()
    fid = robot.link_frame_ids[control_link - 1]

    def link_pose(q):
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMi[1].actInv(data.oMf[fid]), data.oMf[fid].copy()

    _, X_WF_d = link_pose(q_d)
    quat_d = _quat(X_WF_d.rotation)
    state = plant.initial_state(q_d)
    pst = PosePIDState.initial()
    n = int(round(duration_s / plant.dt)) + 1
    T, Q, Z = np.zeros(n), np.zeros((n, robot.nq)), np.zeros((n, robot.nv))
    U, AE, P = np.zeros((n, tb.n)), np.zeros((n, 6)), np.zeros((n, 3))
    zero6 = np.zeros(6)
    guard_every = guard.steps(plant.dt) if guard is not None else 0
    stop_reason, last = None, n
    for i in range(n):
        if guard is not None and i % guard_every == 0:
            stop_reason = guard.check(state)
            if stop_reason is not None:
                last = i
                break
        X_HF, X_WF = link_pose(state.q)
        Ad_HF = X_HF.action
        nu_F = X_HF.inverse().action @ state.zeta[:6]
        M6, tau_ff, B6 = plant.control_terms(state.q, zero6)
        e_F = pose_error_body(X_WF.translation, _quat(X_WF.rotation), X_WF_d.translation, quat_d)
        tau, pst = pose_pid(pg, pst, e_F, nu_F, zero6, plant.dt, M6 @ Ad_HF, tau_ff, error_limit=error_limit)
        res = allocate_bounded(B6, tau, tb.max_thrust_n, tb.alive, weights, preserve_direction=True, u_min=tb.min_thrust_n)
        tau_j = joint_pd(jg, state.q[7:], state.zeta[6:], qj_d)
        T[i], Q[i], Z[i], U[i], AE[i], P[i] = state.t, state.q, state.zeta, res.thrust, res.error, X_WF.translation
        if i == n - 1:
            break
        state, stop_reason = guarded_step(plant, state, res.thrust, tau_j, v_c)
        if stop_reason is not None:
            last = i + 1
            break
    return StationRun(T[:last], Q[:last], Z[:last], U[:last], AE[:last], P[:last], stop_reason)
