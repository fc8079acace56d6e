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
from seasnake.sim.laws import INSPECTION, N_PARAMS, pack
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


class InspectionController:
    """The ``sim.engine`` controller of an inspection: ``inspection_law`` with the pattern's
    arrays, the sensed wall plane, the held shape's control-link frame and the governor's
    rate as parameters that ``run_inspection`` updates at sample steps (explicit state x:
    pattern clock, rates, PID integral). Trajectories other than PolylineTrajectory (without
    an attitude), BodyTrack and UTurnReference / UTurnFirstPass (with their own attitude) are
    evaluated in Python through law events, as is ``axis_ref`` where it is used (no attitude
    given and no sensed plane)."""

    columns = (("t_ref", 1),)
    law_id = INSPECTION

    def __init__(self, plant: Plant, trajectory, settings: InspectionSettings, X_HF_d: pin.SE3, t_end_s: float):
        from seasnake.guidance.trajectory import BodyTrack
        from seasnake.sim.pipeline import UTurnFirstPass, UTurnReference

        robot = plant.robot
        self.trajectory, self.settings = trajectory, settings
        att = settings.attitude_ref
        owns = lambda obj: att is not None and att == getattr(obj, "attitude", None)  # noqa: E731
        geo, pts, cum, off = np.zeros(4), np.zeros((2, 3)), np.zeros(2), np.zeros(3)
        tr = trajectory
        if isinstance(tr, PolylineTrajectory) and att is None:
            kind, geo[0], pts, cum = law.KIND_POLYLINE, tr.speed_m_s, tr.points_n, tr._cum
        elif isinstance(tr, BodyTrack) and owns(tr):
            c = tr.camera
            kind, geo[0], geo[2], pts, cum, off = law.KIND_BODY_TRACK, c.speed_m_s, tr.window_s, c.points_n, c._cum, tr.offset_F
        elif isinstance(tr, (UTurnReference, UTurnFirstPass)) and owns(tr):
            u = tr if isinstance(tr, UTurnReference) else tr.ref
            cap = math.inf if isinstance(tr, UTurnReference) else u.pass_s
            kind, pts, cum = law.KIND_UTURN, u._P, u._cum
            geo[:] = u.speed_m_s, u.turn_s, u.tangent_window_m, cap
        else:
            kind = law.KIND_PYTHON
        if att is not None:
            mode = law.MODE_ATTITUDE
        else:
            mode = law.MODE_ALONG_WALL if settings.body_along_wall else law.MODE_FACING
        link = settings.control_link
        ctrl_body = -1 if link == 1 else int(robot.link_joint_ids[link - 1]) - 1
        X_JL = pin.SE3.Identity() if link == 1 else robot.X_JL[link - 1]
        g = PoseGains.from_spec(robot.spec.control)
        lim = [2.0, *(settings.error_limit if settings.error_limit is not None else (0.0, 0.0))]
        cam = np.asarray(robot.spec.geometry.camera_position_m, float)
        self.params = pack(
            [kind, mode, int(settings.track_control_link), 0, ctrl_body, 0, 0], geo, pts, cum, off, np.full(19, np.nan),
            [0.0, 0.0 if settings.wall is None else settings.wall.standoff_m, t_end_s, 0.0, 0.0, 0.0],
            np.concatenate([np.zeros(12), cam, np.ravel(X_JL.rotation), X_JL.translation]),
            np.concatenate([g.kp, g.ki, g.kd]), lim,
        )
        assert len(self.params) == N_PARAMS
        self.flags, self.ext, self.wall, frames = (self.params[k] for k in (law.P_FLAGS, law.P_EXT, law.P_WALL, law.P_FRAMES))
        self.n_wall = self.wall[3:6]
        self.R_HF_d, self.p_HF_d, self.cam = frames[0:9].reshape(3, 3), frames[9:12], frames[12:15]
        self.x = np.array([0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        self.set_shape_frame(X_HF_d)
        self.set_wall(WallFollowState.initial())

    def set_wall(self, wf: WallFollowState) -> None:
        """The sensed plane the camera reference follows (or none)."""
        valid = self.settings.wall is not None and wf.valid
        self.flags[law.F_WALL_VALID] = float(valid)
        self.flags[law.F_NEED_AXIS] = float(self.flags[law.F_MODE] != law.MODE_ATTITUDE and not valid)
        if valid:
            self.n_wall[:] = wf.normal_n
            self.wall[0] = wf.plane_offset_m

    def set_shape_frame(self, X_HF_d: pin.SE3) -> None:
        """The control link's frame in the head for the held shape."""
        self.R_HF_d[:] = X_HF_d.rotation
        self.p_HF_d[:] = X_HF_d.translation

    @property
    def axis_ref(self) -> np.ndarray:
        return self.ext[7:10]

    def reference(self, t_ref: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p, v (3,), R (3,3)) of the pattern at t_ref, as the law reads it."""
        self.supply(t_ref)
        P, V, R = np.zeros(3), np.zeros(3), np.eye(3)
        law._reference(self.params, t_ref, P, V, R)
        return P, V, R

    def supply(self, t_ref: float) -> None:
        """The references the law cannot compute, at t_ref, into P_EXT."""
        ext = self.ext
        if self.flags[law.F_KIND] == law.KIND_PYTHON:
            p, v = self.trajectory.at(t_ref)
            ext[1:4], ext[4:7] = p, v
            ext[10:19] = np.ravel(np.eye(3) if self.settings.attitude_ref is None else self.settings.attitude_ref(t_ref))
        if self.flags[law.F_NEED_AXIS]:
            ext[7:10] = self.settings.axis_ref(t_ref)
        ext[0] = t_ref

    def on_event(self, state: State, t: float) -> None:
        event = int(self.flags[law.F_EVENT])
        self.flags[law.F_EVENT] = law.EVENT_NONE
        if event == law.EVENT_REFERENCE:
            self.supply(float(self.x[0]))
        elif event == law.EVENT_VERTICAL_AXIS:
            facing_attitude(np.array([0.0, 0.0, 1.0]))  # raises the GuidanceError of a vertical camera axis
        elif event in (law.EVENT_NONFINITE_POSE_ERROR, law.EVENT_NONFINITE_WRENCH):
            what = "pose error" if event == law.EVENT_NONFINITE_POSE_ERROR else "commanded wrench tau_c"
            raise NonFiniteError(what, f"at t = {state.t:.3f} s")

    def terms(self, state: State, chain: tuple):
        """(B6, e_F, nu_F_d, Ad_HF) of the step about to run (for the governor)."""
        if self.flags[law.F_KIND] == law.KIND_PYTHON or self.flags[law.F_NEED_AXIS]:
            self.supply(float(self.x[0]))
        e_F, nu_F, nu_F_d, Ad_HF = np.zeros(6), np.zeros(6), np.zeros(6), np.zeros((6, 6))
        _, _, B6, event = law.inspection_terms(self.params, self.x, state.q, state.zeta, chain, e_F, nu_F, nu_F_d, Ad_HF)
        if event != law.EVENT_NONE:
            self.flags[law.F_EVENT] = event
            self.on_event(state, state.t)
        return B6, e_F, nu_F_d, Ad_HF


@dataclass(frozen=True)
class _Tick:
    """A monitor that only marks its sample steps: run_inspection's work runs in on_event, in
    the loop's order (range fan, re-aim, governor, then the monitors)."""

    name: str
    period_s: float

    def sample(self, t_s: float, state: State) -> float:
        return 0.0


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

    The control steps run in ``sim.engine`` (``InspectionController``); Python works at the
    sample steps, in this order: range fan and wall-following update, camera re-aim (when the
    plane moved, AIM_GATE), the reference governor, coverage / clearance / true stand-off."""
    from seasnake.sim.engine import ShapeSchedule, simulate

    robot = plant.robot
    spec = robot.spec
    dt = plant.dt
    weights = np.asarray(spec.control.allocation_weights, float)
    u_max, u_min, alive = plant.thrusters.max_thrust_n, plant.thrusters.min_thrust_n, plant.thrusters.alive
    qd = np.asarray(settings.q_joints_d, float)
    cam_offset = np.asarray(spec.geometry.camera_position_m, float)
    rng = np.random.default_rng(settings.seed)
    sensor_every = max(1, int(round(settings.sensor_period_s / dt)))
    monitor_every = max(1, int(round(settings.monitor_period_s / dt)))
    chain = plant._args

    data = robot.model.createData()
    control_frame = None if settings.control_link == 1 else robot.link_frame_ids[settings.control_link - 1]

    def _link_in_head(q):
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMi[1].actInv(data.oMf[control_frame])

    X_HF_d = pin.SE3.Identity() if control_frame is None else _link_in_head(robot.configuration(q_joints=qd))
    t_end = trajectory.duration_s + extra_s
    ctrl = InspectionController(plant, trajectory, settings, X_HF_d, t_end)

    def head_target(wf: WallFollowState):
        """Desired head pose at t_ref = 0 for the plane wf."""
        ctrl.set_wall(wf)
        P, _, R = ctrl.reference(0.0)
        p, quat = np.zeros(3), np.zeros(4)
        w = ctrl.wall
        if not law.head_target_into(P, ctrl.axis_ref, R, int(ctrl.flags[law.F_MODE]), settings.track_control_link,
                                    bool(ctrl.flags[law.F_WALL_VALID]), ctrl.n_wall, w[0], w[1], ctrl.R_HF_d, ctrl.p_HF_d,
                                    cam_offset, p, quat):
            facing_attitude(ctrl.axis_ref)  # raises the GuidanceError naming the vertical axis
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
    p0, quat0 = head_target(wf)
    state = plant.initial_state(robot.configuration(p0, quat0, qd))
    if settings.wall is not None:
        wf, reading, _ = sense(state.q, wf)
        p0, quat0 = head_target(wf)
        state = plant.initial_state(robot.configuration(p0, quat0, qd))
    ctrl.set_wall(wf)
    shape = ShapeSchedule.fixed(qd)  # read in place by the engine: the re-aim moves it

    mon = {k: [] for k in ("t", "true", "sensed", "clear", "link", "cov")}
    ev = {"wf": wf, "reading": reading, "qd": qd, "X_HF_d": X_HF_d, "last_aim": None, "collided": False}

    def at_sample(t: float, st: State) -> None:
        i = int(round(t / dt))
        if settings.wall is not None and i % sensor_every == 0 and i > 0:
            ev["wf"], ev["reading"], p_sensor = sense(st.q, ev["wf"])
            wf = ev["wf"]
            if settings.aim_solver is not None and wf.valid and AIM_GATE.due(ev["last_aim"], wf, p_sensor, t):
                ev["qd"], ev["X_HF_d"] = aim(float(ctrl.x[0]), wf, ev["qd"], ev["X_HF_d"])
                ev["last_aim"] = (np.asarray(wf.normal_n, float).copy(), float(wf.plane_offset_m), t)
                shape.shapes[0] = ev["qd"]
                ctrl.set_shape_frame(ev["X_HF_d"])
            ctrl.set_wall(wf)
        if i % monitor_every != 0:
            return
        # reference governor: the pattern's clock runs slower where the shape cannot hold the
        # pattern speed (attainable share of the feed-forward wrench)
        B6, e_F, nu_F_d, Ad_HF = ctrl.terms(st, chain)
        if np.any(nu_F_d):
            rate = float(ctrl.x[2])
            ff_nom = law.governor_terms(st.q, B6, nu_F_d, Ad_HF, rate, chain)
            rate = min(1.0, settings.governor_margin * attainable_scale(B6, ff_nom, u_max, alive, weights, u_min=u_min))
            # and wait for the robot when it falls behind (e.g. against a current the model
            # feed-forward does not know): full speed below 0.3 m of error, 5% at 1 m
            lag = float(np.linalg.norm(e_F[:3]))
            ctrl.x[1] = max(0.05, rate * min(1.0, max(0.0, 1.0 - (lag - 0.3) / 0.7)))
        Rc, pc = camera_pose(st.q, cam_offset)
        coverage.update((Rc, pc))
        c = collider.clearance(st.q)
        ev["collided"] |= bool(c.penetrating)
        r = ev["reading"]
        mon["t"].append(t)
        mon["true"].append(collider.point_distance(pc))
        mon["sensed"].append(r.plane_distance_m if (r is not None and r.plane_valid) else np.nan)
        mon["clear"].append(c.distance_m)
        mon["link"].append(c.link)
        mon["cov"].append(coverage.coverage_fraction())
        if progress is not None:
            progress(float(ctrl.x[0]))

    # the governor can slow the pattern down to 5% of its speed (20x the nominal duration)
    n_max = int(math.ceil(t_end / dt / 0.05)) + 1
    ticks = ([_Tick("range_fan", settings.sensor_period_s)] if settings.wall is not None else []) + [_Tick("monitor", settings.monitor_period_s)]
    trace = simulate(
        plant, ctrl, (n_max - 1) * dt, state0=state, guard=guard, disturbance=settings.current, seed=rng,
        shape=shape, monitors=ticks, on_event=at_sample,
    )
    m = len(trace.t) and (len(trace.t) - 1) // monitor_every + 1
    arr = {k: np.asarray(v[:m], float) for k, v in mon.items()}
    return InspectionRun(
        t=trace.t, q=trace.q, thrust=trace.thrust, t_monitor=arr["t"], standoff_true_m=arr["true"],
        standoff_sensed_m=arr["sensed"], clearance_m=arr["clear"], closest_link=arr["link"].astype(int),
        coverage=arr["cov"], face_seen=coverage.seen_fraction(), collided=ev["collided"],
        zeta=trace.zeta, nu_cmd=trace.nu_cmd, thrust_cmd=trace.thrust_cmd, alloc_error=trace.alloc_error,
        t_ref=trace.columns["t_ref"], stop_reason=trace.stop_reason,
    )
