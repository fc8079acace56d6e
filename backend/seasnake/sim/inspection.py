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

from seasnake.control.allocation import attainable_scale
from seasnake.control.joint import JointGains
from seasnake.control.pose import PoseGains, quat_to_R
from seasnake.errors import NonFiniteError, SeasnakeError
from seasnake.guidance.trajectory import PolylineTrajectory
from seasnake.guidance.wall_follow import (
    WallFollowParams,
    WallFollowState,
    camera_reference,
    facing_attitude,
    wall_follow_update,
)
from seasnake.physics.current import CurrentParams
from seasnake.physics.simulator import Plant, State
from seasnake.sim import inspection_law as law
from seasnake.sim.guard import LoopGuard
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


_ZERO3 = np.zeros(3)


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


class _ReferenceSampler:
    """The pattern's references at a block of reference times, into buffers of ``size`` rows:
    P, V (size, 3) position and velocity (``trajectory.at``), R (size, 3, 3) the control link's
    rotation (``settings.attitude_ref``, identity without one). Compiled for the trajectory
    types the missions fly (inspection_law), a Python loop for any other callable."""

    def __init__(self, trajectory, attitude_ref, size: int):
        from seasnake.guidance.trajectory import BodyTrack
        from seasnake.sim.pipeline import UTurnFirstPass, UTurnReference

        self.P, self.V = np.zeros((size, 3)), np.zeros((size, 3))
        self.R = np.zeros((size, 3, 3))
        self.R[:] = np.eye(3)
        self._fill = None
        tr = trajectory
        owns = lambda obj: attitude_ref is not None and attitude_ref == getattr(obj, "attitude", None)  # noqa: E731
        if isinstance(tr, PolylineTrajectory) and attitude_ref is None:
            self._fill = lambda ts, n: law.polyline_sample(tr.points_n, tr._cum, tr.speed_m_s, ts, self.P[:n], self.V[:n])
        elif isinstance(tr, BodyTrack) and owns(tr):
            c, off = tr.camera, np.asarray(tr.offset_F, float)
            self._fill = lambda ts, n: law.body_track_sample(
                c.points_n, c._cum, c.speed_m_s, off, float(tr.window_s), ts, self.P[:n], self.V[:n], self.R[:n]
            )
        elif isinstance(tr, (UTurnReference, UTurnFirstPass)) and owns(tr):
            u = tr if isinstance(tr, UTurnReference) else tr.ref
            cap = math.inf if isinstance(tr, UTurnReference) else u.pass_s
            self._fill = lambda ts, n: law.uturn_sample(
                u._P, u._cum, float(u.speed_m_s), float(u.turn_s), float(u.tangent_window_m), cap, ts,
                self.P[:n], self.V[:n], self.R[:n],
            )
        self._traj, self._att = trajectory, attitude_ref

    def sample(self, ts: np.ndarray) -> None:
        n = len(ts)
        if self._fill is not None:
            self._fill(ts, n)
            return
        for k, t in enumerate(ts):
            self.P[k], self.V[k] = self._traj.at(float(t))
            if self._att is not None:
                self.R[k] = self._att(float(t))


@dataclass(frozen=True)
class _AimGate:
    """When to re-run the head-camera solve: the sensed plane moved by more than
    ``move_m`` at the sensor or turned by more than ``turn_rad`` since the last solve, or
    ``period_s`` passed. The solve depends on the plane normal and the shape only, so an
    unchanged plane gives (nearly) the same joints; solving at every range-fan sample cost
    ~8% of the demo mission."""

    move_m: float = 0.01
    turn_rad: float = math.radians(0.5)
    period_s: float = 1.0

    def due(self, last, wf: WallFollowState, p_sensor: np.ndarray, t: float) -> bool:
        if last is None:
            return True
        n0, off0, t0 = last
        if t - t0 >= self.period_s - 1e-9:
            return True
        n = wf.normal_n
        if float(n0 @ n) < math.cos(self.turn_rad):
            return True
        return abs((float(n @ p_sensor) - wf.plane_offset_m) - (float(n0 @ p_sensor) - off0)) > self.move_m


AIM_GATE = _AimGate()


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
    can stop the loop early (the result then ends at the stop, ``stop_reason`` set).

    The control steps run compiled (``inspection_law.run_chunk``) between events, which stay
    in Python: range-fan samples (wall following, camera re-aim), monitor samples (coverage,
    clearance, true stand-off, the reference governor), guard polls."""
    robot = plant.robot
    spec = robot.spec
    dt = plant.dt
    pg = PoseGains.from_spec(spec.control)
    jg = JointGains.from_spec(spec.control)
    weights = np.asarray(spec.control.allocation_weights, float)
    u_max, u_min, alive = plant.thrusters.max_thrust_n, plant.thrusters.min_thrust_n, plant.thrusters.alive
    qd = np.asarray(settings.q_joints_d, float)
    cam_offset = np.asarray(spec.geometry.camera_position_m, float)
    rng = np.random.default_rng(settings.seed)
    sensor_every = max(1, int(round(settings.sensor_period_s / dt)))
    monitor_every = max(1, int(round(settings.monitor_period_s / dt)))
    chain, thr = plant._args, plant._thr_args
    pid = np.stack([pg.kp, pg.ki, pg.kd]).astype(float)
    alloc = (np.asarray(u_min, float), np.asarray(u_max, float), ~np.asarray(alive, bool), np.square(weights))
    joint = np.array([jg.kp, jg.kd, jg.tau_max], float)
    lim_p, lim_r = (math.inf, math.inf) if settings.error_limit is None else map(float, settings.error_limit)
    cur = np.zeros(10)
    if settings.current is not None:
        c = settings.current
        phi = math.exp(-dt / c.time_constant_s)
        a, b = c.alpha_rad, c.beta_rad
        cur[:] = [1.0, c.mean_speed_m_s, c.std_m_s, phi, math.sqrt(1.0 - phi * phi), c.min_speed_m_s, c.max_speed_m_s,
                  math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b)]
    cur_speed = float(cur[1])
    v_c = np.zeros(3)
    no_normals = np.zeros(0)

    data = robot.model.createData()
    control_frame = None if settings.control_link == 1 else robot.link_frame_ids[settings.control_link - 1]
    ctrl_body = -1 if control_frame is None else int(robot.link_joint_ids[settings.control_link - 1]) - 1
    X_JL = pin.SE3.Identity() if control_frame is None else robot.X_JL[settings.control_link - 1]
    R_JL, p_JL = np.array(X_JL.rotation), np.array(X_JL.translation)

    def _link_in_head(q):
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMi[1].actInv(data.oMf[control_frame])

    X_HF_d = pin.SE3.Identity() if control_frame is None else _link_in_head(robot.configuration(q_joints=qd))
    if settings.attitude_ref is not None:
        mode = law.MODE_ATTITUDE
    else:
        mode = law.MODE_ALONG_WALL if settings.body_along_wall else law.MODE_FACING
    chunk_max = monitor_every
    ref = _ReferenceSampler(trajectory, settings.attitude_ref, chunk_max)
    A = np.zeros((chunk_max, 3))

    def sample(ts: np.ndarray, wf: WallFollowState) -> None:
        ref.sample(ts)
        # the reference axis only where it is used: no attitude given, no sensed plane
        if mode != law.MODE_ATTITUDE and (settings.wall is None or not wf.valid):
            for k, t in enumerate(ts):
                A[k] = settings.axis_ref(float(t))

    def wall_args(wf: WallFollowState) -> tuple:
        X = X_HF_d
        if settings.wall is None or not wf.valid:
            return False, _ZERO3, 0.0, 0.0, np.array(X.rotation), np.array(X.translation)
        n = np.asarray(wf.normal_n, float)
        return True, n, float(wf.plane_offset_m), float(settings.wall.standoff_m), np.array(X.rotation), np.array(X.translation)

    def head_target(t: float, wf: WallFollowState):
        sample(np.array([t]), wf)
        valid, n, off, d, R_HF_d, p_HF_d = wall_args(wf)
        p, quat = np.zeros(3), np.zeros(4)
        if not law.head_target_into(ref.P[0], A[0], ref.R[0], mode, settings.track_control_link, valid, n, off, d,
                                    R_HF_d, p_HF_d, cam_offset, p, quat):
            facing_attitude(A[0])  # raises the GuidanceError naming the vertical axis
        return p, quat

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

    def sense(q, wf):
        R, p = camera_pose(q, np.zeros(3))
        reading = range_fan_measure(settings.range_fan, caster, (R, p), rng)
        return wall_follow_update(settings.wall, wf, reading, p, sensor_every * dt), reading, p

    # start on the reference, in shape, at rest
    wf = WallFollowState.initial()
    reading = None
    p0, quat0 = head_target(0.0, wf)
    state = plant.initial_state(robot.configuration(p0, quat0, qd))
    if settings.wall is not None:
        wf, reading, _ = sense(state.q, wf)
        p0, quat0 = head_target(0.0, wf)
        state = plant.initial_state(robot.configuration(p0, quat0, qd))
    q, zeta, Omega, t = state.q.copy(), state.zeta.copy(), state.Omega.copy(), state.t
    integral = np.zeros(6)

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
    t_end = trajectory.duration_s + extra_s
    last_aim = None
    e_F, nu_F, nu_F_d, Ad_HF = np.zeros(6), np.zeros(6), np.zeros(6), np.zeros((6, 6))
    ts = np.zeros(chunk_max + 1)
    rate_v = np.zeros(chunk_max)
    i = 0  # the step about to run; rows 0 .. i-1 are recorded
    while i < n_max:
        if i >= len(T):
            size = min(n_max, 2 * len(T))
            T, Q, TH = grow(T, size), grow(Q, size), grow(TH, size)
            Z, NU, THC, AE, TR = grow(Z, size), grow(NU, size), grow(THC, size), grow(AE, size), grow(TR, size)
            mon = {k: grow(v, (size - 1) // monitor_every + 1) for k, v in mon.items()}
        if guard is not None and i % guard_every == 0:
            stop_reason = guard.check(State(t, q, zeta, Omega))
            if stop_reason is not None:
                break
        if settings.wall is not None and i % sensor_every == 0 and i > 0:
            wf, reading, p_sensor = sense(q, wf)
            if settings.aim_solver is not None and wf.valid and AIM_GATE.due(last_aim, wf, p_sensor, t):
                qd, X_HF_d = aim(t_ref, wf, qd, X_HF_d)
                last_aim = (np.asarray(wf.normal_n, float).copy(), float(wf.plane_offset_m), t)
        valid, n_wall, off, standoff, R_HF_d, p_HF_d = wall_args(wf)
        # the steps up to the next event
        stops = [n_max, len(T), (i // monitor_every + 1) * monitor_every]
        if settings.wall is not None:
            stops.append((i // sensor_every + 1) * sensor_every)
        if guard is not None:
            stops.append((i // guard_every + 1) * guard_every)
        L = min(stops) - i
        rate_first = rate
        if i % monitor_every == 0:
            sample(np.array([t_ref]), wf)
            if np.any(ref.V[0]):
                _, _, B6, _ = law.control_point(
                    q, zeta, ref.P[0], ref.V[0], A[0], ref.R[0], rate, mode, settings.track_control_link, valid, n_wall,
                    off, standoff, R_HF_d, p_HF_d, cam_offset, ctrl_body, R_JL, p_JL, chain, e_F, nu_F, nu_F_d, Ad_HF,
                )
                ff_nom = law.governor_terms(q, B6, nu_F_d, Ad_HF, rate, chain)
                rate = min(1.0, settings.governor_margin * attainable_scale(B6, ff_nom, u_max, alive, weights, u_min=u_min))
                # and wait for the robot when it falls behind (e.g. against a current the model
                # feed-forward does not know): full speed below 0.3 m of error, 5% at 1 m
                lag = float(np.linalg.norm(e_F[:3]))
                rate = max(0.05, rate * min(1.0, max(0.0, 1.0 - (lag - 0.3) / 0.7)))
            k = i // monitor_every
            Rc, pc = camera_pose(q, cam_offset)
            coverage.update((Rc, pc))
            c = collider.clearance(q)
            collided |= bool(c.penetrating)
            mon["t"][k], mon["true"][k] = t, collider.point_distance(pc)
            mon["sensed"][k] = reading.plane_distance_m if (reading is not None and reading.plane_valid) else np.nan
            mon["clear"][k], mon["link"][k], mon["cov"][k] = c.distance_m, c.link, coverage.coverage_fraction()
            if progress is not None:
                progress(t_ref)
        # the pattern clock over the chunk: the chunk ends where it reaches the pattern's end
        ts[0] = t_ref
        final = False
        for k in range(L):
            if ts[k] >= t_end:
                L, final = k + 1, True
                break
            ts[k + 1] = ts[k] + dt * rate
        sample(ts[:L], wf)
        rate_v[:L] = rate
        rate_v[0] = rate_first
        normals = rng.standard_normal(L) if settings.current is not None else no_normals
        done, status, t, cur_speed = law.run_chunk(
            L, final, i, q, zeta, Omega, t, integral, v_c, cur_speed,
            ref.P, ref.V, A, ref.R, ts, rate_v, rate,
            mode, settings.track_control_link, valid, n_wall, off, standoff, R_HF_d, p_HF_d, cam_offset,
            ctrl_body, R_JL, p_JL, chain, thr,
            pid, 2.0, lim_p, lim_r, alloc, joint, qd, dt, plant.substeps,
            cur, normals, T, Q, TH, Z, NU, THC, AE, TR,
        )
        i += done
        if status in (law.NONFINITE_POSE_ERROR, law.NONFINITE_WRENCH):
            raise NonFiniteError("pose error" if status == law.NONFINITE_POSE_ERROR else "commanded wrench tau_c", f"at t = {t:.3f} s")
        if status == law.VERTICAL_AXIS:
            facing_attitude(np.array([0.0, 0.0, 1.0]))  # raises the GuidanceError of a vertical camera axis
        if status == law.DIVERGED:
            stop_reason = f"diverged: {NonFiniteError('state', f'integration diverged at t = {t + dt:.3f} s')}"
            break
        if final:
            break
        t_ref = ts[done]
    n = i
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
