"""Closed-loop inspection: a time-parametrised camera reference (wall lines, pipeline track),
wall following from the range sensor, MIMO pose PID on the head, allocation, thrusters,
dynamics; with the camera coverage of the target surface, the clearance to the terrain and
the true stand-off measured along the way (issue guidance, mission checks 2 and 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin

from seasnake.control.allocation import allocate_bounded, attainable_scale
from seasnake.control.joint import JointGains, joint_pd
from seasnake.control.pose import PoseGains, PosePIDState, pose_error_body, pose_pid, quat_to_R
from seasnake.errors import SeasnakeError
from seasnake.guidance.trajectory import PolylineTrajectory
from seasnake.guidance.wall_follow import (
    WallFollowParams,
    WallFollowState,
    camera_reference,
    facing_attitude,
    wall_follow_update,
)
from seasnake.physics.current import CurrentParams, CurrentState, current_step, current_velocity_ned
from seasnake.physics.simulator import Plant
from seasnake.sim.guard import LoopGuard, guarded_step
from seasnake.world.collision import TerrainCollider
from seasnake.world.coverage import CameraModel, CoverageMap
from seasnake.world.raycast import RayCaster
from seasnake.world.sensors import RangeFanParams, range_fan_measure


class InspectionError(SeasnakeError, ValueError):
    """Inconsistent inspection settings; the message names the field."""


@dataclass(frozen=True)
class InspectionSettings:
    q_joints_d: np.ndarray  # (n_joints,) rad, the shape the joint PD holds
    axis_ref: Callable[[float], np.ndarray]  # t -> (3,) reference camera axis (NED unit vector)
    wall: WallFollowParams | None = None  # None: follow the reference without the range sensor
    camera: CameraModel = field(default_factory=CameraModel)
    range_fan: RangeFanParams = field(default_factory=RangeFanParams)
    current: CurrentParams | None = None
    seed: int = 0
    sensor_period_s: float = 0.2
    monitor_period_s: float = 0.5  # coverage, clearance and true stand-off
    control_link: int = 3  # 1-based link whose pose the controller holds (1 = the head)
    aim_solver: object | None = None  # guidance.camera.CameraPoseSolver: re-aim the head by the joints
    error_limit: tuple[float, float] = (0.5, 0.3)  # m, rad: pose errors the PID acts on
    governor_margin: float = 0.7  # reference slowed to this share of the attainable speed
    body_along_wall: bool = True  # attitude: control link along the wall, head from the shape
    # optional, for tracks of a body point (pipeline): t -> (3, 3) rotation of the control link
    # (NED), used instead of the axis_ref-derived attitude; and the trajectory then positions
    # the control link's centre rather than the camera (needs wall=None)
    attitude_ref: Callable[[float], np.ndarray] | None = None
    track_control_link: bool = False

    def __post_init__(self):
        if self.track_control_link and self.wall is not None:
            raise InspectionError("InspectionSettings.track_control_link: needs wall=None (wall following moves the camera)")


@dataclass(frozen=True)
class InspectionRun:
    t: np.ndarray  # (n,) s, every control step
    q: np.ndarray  # (n, nq)
    thrust: np.ndarray  # (n, r) N
    t_monitor: np.ndarray  # (m,) s
    standoff_true_m: np.ndarray  # (m,) distance from the camera to the terrain surface (truth)
    standoff_sensed_m: np.ndarray  # (m,) the range-fan plane distance (NaN: none)
    clearance_m: np.ndarray  # (m,) minimum robot-terrain distance
    closest_link: np.ndarray  # (m,) int
    coverage: np.ndarray  # (m,) fraction of the target area seen so far
    face_seen: np.ndarray  # (n_target,) per-face seen fraction at the end (heat map)
    collided: bool
    zeta: np.ndarray | None = None  # (n, nv) body and joint velocities
    nu_cmd: np.ndarray | None = None  # (n, 6) reference twist of the head (head frame)
    thrust_cmd: np.ndarray | None = None  # (n, r) N, allocated
    alloc_error: np.ndarray | None = None  # (n, 6) B u - tau
    t_ref: np.ndarray | None = None  # (n,) s, the pattern clock (slowed by the governor)
    stop_reason: str | None = None  # set when a guard stopped the loop (cancelled, diverged)


def _quat(R: np.ndarray) -> np.ndarray:
    """(4,) w, x, y, z of a rotation matrix."""
    qq = pin.Quaternion(R)
    return np.array([qq.w, qq.x, qq.y, qq.z])


def along_wall_rotation(axis_n: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a link running along a wall: x the horizontal tangent (down x the
    wall-facing axis), z down. For a wall to the east (axis +e) x points north."""
    # down x (-axis) and down x x written out (np.cross costs ~15 us on 3-vectors): the same
    # products as np.cross, signed zeros included, and the same norm, so bit-identical results
    b0, b1, b2 = -float(axis_n[0]), -float(axis_n[1]), -float(axis_n[2])
    x = np.array([0.0 * b2 - 1.0 * b1, 1.0 * b0 - 0.0 * b2, 0.0 * b1 - 0.0 * b0])
    x /= np.linalg.norm(x)
    x0, x1, x2 = x
    return np.array([[x0, 0.0 * x2 - 1.0 * x1, 0.0], [x1, 1.0 * x0 - 0.0 * x2, 0.0], [x2, 0.0 * x1 - 0.0 * x0, 1.0]])


def camera_pose(q: np.ndarray, cam_offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_WC (3,3), p_WC (3,)) of the head camera (identity rotation in the head frame)."""
    R = quat_to_R(q[[6, 3, 4, 5]])
    return R, q[:3] + R @ cam_offset


def run_inspection(
    plant: Plant,
    trajectory: PolylineTrajectory,
    settings: InspectionSettings,
    caster: RayCaster,
    collider: TerrainCollider,
    coverage: CoverageMap,
    extra_s: float = 5.0,
    progress: Callable[[float], None] | None = None,
    guard: LoopGuard | None = None,
) -> InspectionRun:
    """Fly the camera reference ``trajectory`` (camera positions) and measure the inspection.
    ``progress(t_ref)`` is called at each monitor sample with the pattern clock; a ``guard``
    can stop the loop early (the result then ends at the stop, ``stop_reason`` set)."""
    robot = plant.robot
    spec = robot.spec
    dt = plant.dt
    pg = PoseGains.from_spec(spec.control)
    jg = JointGains.from_spec(spec.control)
    weights = np.asarray(spec.control.allocation_weights)
    u_max, u_min, alive = plant.thrusters.max_thrust_n, plant.thrusters.min_thrust_n, plant.thrusters.alive
    qd = np.asarray(settings.q_joints_d, float)
    cam_offset = np.asarray(spec.geometry.camera_position_m, float)
    rng = np.random.default_rng(settings.seed)
    cur = CurrentState.initial(settings.current) if settings.current is not None else None
    v_c = np.zeros(3)
    sensor_every = max(1, int(round(settings.sensor_period_s / dt)))
    monitor_every = max(1, int(round(settings.monitor_period_s / dt)))

    data = robot.model.createData()
    control_frame = None if settings.control_link == 1 else robot.link_frame_ids[settings.control_link - 1]

    def _link_in_head(q):
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMi[1].actInv(data.oMf[control_frame])

    X_HF_d = pin.SE3.Identity() if control_frame is None else _link_in_head(robot.configuration(q_joints=qd))

    def head_target(t: float, wf: WallFollowState):
        p_ref, v_ref = trajectory.at(t)
        axis_ref = settings.axis_ref(t)
        if settings.wall is not None:
            p_cam, axis = camera_reference(settings.wall, wf, p_ref, axis_ref)
        else:
            p_cam, axis = p_ref, axis_ref
        if settings.attitude_ref is not None:
            R_H = np.asarray(settings.attitude_ref(t), float) @ X_HF_d.rotation.T
            quat = _quat(R_H)
        elif settings.body_along_wall:
            # the control link runs along the wall (horizontal tangent), the head follows from the
            # shape: a slender body is cheap to move along its axis, costly broadside
            R_H = along_wall_rotation(axis) @ X_HF_d.rotation.T
            quat = _quat(R_H)
        else:
            quat = facing_attitude(axis)
        offset = X_HF_d.translation if settings.track_control_link else cam_offset
        return p_cam - quat_to_R(quat) @ offset, quat, v_ref

    def aim(t: float, wf: WallFollowState, q_j: np.ndarray, X_HF: pin.SE3):
        """Head-camera pose optimisation (guidance.camera): joint angles that turn the camera
        onto the measured wall normal with the control link held along the wall; the joint PD
        then tracks them and B(q) follows the new shape."""
        from seasnake.guidance.camera import CameraTarget

        p_ref, _ = trajectory.at(t)
        p_cam, axis = camera_reference(settings.wall, wf, p_ref, settings.axis_ref(t))
        down = np.array([0.0, 0.0, 1.0])
        R_F = along_wall_rotation(axis)
        p_cam_F = X_HF.actInv(cam_offset)
        X_W_ref = pin.SE3(R_F, p_cam - R_F @ p_cam_F)
        res = settings.aim_solver.solve(
            CameraTarget(p_cam, axis, down_W=down), X_W_ref, q_j, q_ref=np.asarray(settings.q_joints_d, float), method="dls"
        )
        q_new = np.asarray(res.q_j, float)
        return q_new, _link_in_head(robot.configuration(q_joints=q_new))

    def sense(q, wf, t):
        R, p = camera_pose(q, np.zeros(3))
        reading = range_fan_measure(settings.range_fan, caster, (R, p), rng)
        return wall_follow_update(settings.wall, wf, reading, p, sensor_every * dt), reading

    # start on the reference, in shape, at rest
    wf = WallFollowState.initial()
    reading = None
    p0, quat0, _ = head_target(0.0, wf)
    state = plant.initial_state(robot.configuration(p0, quat0, qd))
    if settings.wall is not None:
        wf, reading = sense(state.q, wf, 0.0)
        p0, quat0, _ = head_target(0.0, wf)
        state = plant.initial_state(robot.configuration(p0, quat0, qd))
    pst = PosePIDState.initial()

    # the governor can slow the pattern down to 5% of its speed (20x the nominal duration):
    # arrays start at twice the nominal length and double when full; trimmed at the end
    n_max = int(math.ceil((trajectory.duration_s + extra_s) / dt / 0.05)) + 1
    n = min(n_max, 2 * int(math.ceil((trajectory.duration_s + extra_s) / dt)) + 1)
    m = (n - 1) // monitor_every + 1
    T, Q, TH = np.zeros(n), np.zeros((n, robot.nq)), np.zeros((n, plant.thrusters.n))
    Z, NU, THC, AE, TR = np.zeros((n, robot.nv)), np.zeros((n, 6)), np.zeros((n, plant.thrusters.n)), np.zeros((n, 6)), np.zeros(n)
    guard_every = guard.steps(dt) if guard is not None else 0
    stop_reason = None
    mon = {k: np.full(m, np.nan) for k in ("t", "true", "sensed", "clear", "link", "cov")}

    def grow(a: np.ndarray, size: int) -> np.ndarray:
        out = np.full((size,) + a.shape[1:], np.nan if a.dtype.kind == "f" else 0, dtype=a.dtype)
        out[: len(a)] = a
        return out

    collided = False
    # reference governor: the pattern's clock t_ref runs slower where the shape cannot hold
    # the pattern speed (attainable share of the feed-forward wrench, re-evaluated each monitor)
    t_ref, rate = 0.0, 1.0
    n = 0  # rows recorded
    for i in range(n_max):
        if i >= len(T):
            size = min(n_max, 2 * len(T))
            T, Q, TH = grow(T, size), grow(Q, size), grow(TH, size)
            Z, NU, THC, AE, TR = grow(Z, size), grow(NU, size), grow(THC, size), grow(AE, size), grow(TR, size)
            mon = {k: grow(v, (size - 1) // monitor_every + 1) for k, v in mon.items()}
        t = state.t
        if guard is not None and i % guard_every == 0:
            stop_reason = guard.check(state)
            if stop_reason is not None:
                break
        if settings.wall is not None and i % sensor_every == 0 and i > 0:
            wf, reading = sense(state.q, wf, t)
            if settings.aim_solver is not None and wf.valid:
                qd, X_HF_d = aim(t_ref, wf, qd, X_HF_d)
        p_d, quat_d, v_ref = head_target(t_ref, wf)
        v_ref = v_ref * rate
        # hold the control link: the desired head pose carried rigidly to it with the desired
        # shape; error, twist and acceleration expressed there, the wrench mapped to the head
        X_WH = pin.XYZQUATToSE3(state.q[:7])
        X_WH_d = pin.SE3(quat_to_R(quat_d), p_d)
        X_HF = X_HF_d if control_frame is None else _link_in_head(state.q)
        X_WF, X_WF_d = X_WH * X_HF, X_WH_d * X_HF_d
        Ad_FH = X_HF.inverse().action  # head twist -> control-frame twist
        Ad_HF = X_HF.action
        nu_F = Ad_FH @ state.zeta[:6]
        nu_F_d = np.concatenate([X_WF_d.rotation.T @ v_ref, np.zeros(3)])
        M6, tau_ff, B6 = plant.control_terms(state.q, Ad_HF @ nu_F_d)
        e_F = pose_error_body(X_WF.translation, _quat(X_WF.rotation), X_WF_d.translation, _quat(X_WF_d.rotation))
        if i % monitor_every == 0 and np.any(v_ref):
            nominal = Ad_HF @ (nu_F_d / rate)
            _, ff_nom, _ = plant.control_terms(state.q, nominal)
            rate = min(1.0, settings.governor_margin * attainable_scale(B6, ff_nom, u_max, alive, weights, u_min=u_min))
            # and wait for the robot when it falls behind (e.g. against a current the model
            # feed-forward does not know): full speed below 0.3 m of error, 5% at 1 m
            lag = float(np.linalg.norm(e_F[:3]))
            rate = max(0.05, rate * min(1.0, max(0.0, 1.0 - (lag - 0.3) / 0.7)))
        tau, pst = pose_pid(pg, pst, e_F, nu_F, nu_F_d, dt, M6 @ Ad_HF, tau_ff, error_limit=settings.error_limit)
        res = allocate_bounded(B6, tau, u_max, alive, weights, preserve_direction=True, u_min=u_min)
        u = res.thrust
        tau_j = joint_pd(jg, state.q[7:], state.zeta[6:], qd)
        T[i], Q[i], TH[i] = t, state.q, plant.thrust(state)
        Z[i], NU[i], THC[i], AE[i], TR[i] = state.zeta, Ad_HF @ nu_F_d, u, res.error, t_ref
        if i % monitor_every == 0:
            k = i // monitor_every
            Rc, pc = camera_pose(state.q, cam_offset)
            coverage.update((Rc, pc))
            c = collider.clearance(state.q)
            collided |= bool(c.penetrating)
            mon["t"][k], mon["true"][k] = t, collider.point_distance(pc)
            mon["sensed"][k] = reading.plane_distance_m if (reading is not None and reading.plane_valid) else np.nan
            mon["clear"][k], mon["link"][k], mon["cov"][k] = c.distance_m, c.link, coverage.coverage_fraction()
            if progress is not None:
                progress(t_ref)
        if cur is not None:
            v_c = current_velocity_ned(settings.current, cur.speed_m_s)
            cur = current_step(settings.current, cur, dt, rng)
        n = i + 1
        if t_ref >= trajectory.duration_s + extra_s:
            break
        state, stop_reason = guarded_step(plant, state, u, tau_j, v_c)
        if stop_reason is not None:
            break
        t_ref += dt * rate
    T, Q, TH = T[:n], Q[:n], TH[:n]
    Z, NU, THC, AE, TR = Z[:n], NU[:n], THC[:n], AE[:n], TR[:n]
    m = (n - 1) // monitor_every + 1
    mon = {k: v[:m] for k, v in mon.items()}
    return InspectionRun(
        t=T, q=Q, thrust=TH, t_monitor=mon["t"], standoff_true_m=mon["true"], standoff_sensed_m=mon["sensed"],
        clearance_m=mon["clear"], closest_link=mon["link"].astype(int), coverage=mon["cov"],
        face_seen=coverage.seen_fraction(), collided=collided,
        zeta=Z, nu_cmd=NU, thrust_cmd=THC, alloc_error=AE, t_ref=TR, stop_reason=stop_reason,
    )
