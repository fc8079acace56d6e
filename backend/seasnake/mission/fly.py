"""Flying: a MissionPlan, segment by segment, through the closed loops of ``seasnake.sim``.

``fly(plan, ctx, state)`` flies every planned segment in order, each from the state the previous
one ended in (guidance, controllers, allocation, thrusters, dynamics, sensors live in the sim
wrappers ``run_joystick``, ``run_waypoints``, ``run_inspection``), and returns what was flown:
per segment the control-rate series and the monitor samples (clearance, coverage, stand-off),
plus how the flight ended. Nothing is planned here: the plan holds the paths, targets and
OMPL transits. An error inside a segment ends the flight as failed, with what was flown so far.

Continuity: a joystick, waypoints or transit segment starts from the state the previous
segment ended in. A lawnmower, wall-mapping or pipeline segment starts on its pattern (the
robot placed at the pattern's start, in the pattern's shape, at rest), as its guidance
assumes; when that is more than 1 m from where the previous segment ended, a warning event
says so (put a transit before it to fly there). At a join the thrusters restart from rest
(their shaft state is not carried over; with the first-order thruster model of the robot file
that is a 0.05 s lag).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from seasnake.errors import SeasnakeError
from seasnake.mission.plan import (
    JoystickPlan, LawnmowerPlan, MissionPlan, PipelinePlan, PlannedSegment, TransitPlan, WallPlan, WaypointsPlan,
    camera_model, survey_shape,
)
from seasnake.mission.settings import RunnerSettings
from seasnake.mission.spec import MissionSpec
from seasnake.mission.status import RunStatus
from seasnake.mission.world import World
from seasnake.physics.current import CurrentParams
from seasnake.physics.simulator import Plant, State
from seasnake.robot.model import RobotModel
from seasnake.sim.guard import STEP_FAILURES, LoopGuard

START_OFF_WARNING_M = 1.0
"""A segment that starts farther than this from where it was planned to start (or, for a
pattern, from where the robot was) gets a warning event, m."""


@dataclass(eq=False)
class MissionClock:
    """Where the flight is, for progress reports: segment k, its start in mission time (s), the
    planned time of the segments done (s), and the pattern clock an inspection loop reports
    (s, slowed by the governor; None elsewhere). Advanced by ``fly``, read by the progress poll."""

    k: int = 0
    t0_s: float = 0.0
    done_nominal_s: float = 0.0
    t_ref_s: float | None = None

    def pattern_time(self, t_ref: float) -> None:
        self.t_ref_s = t_ref


@dataclass(frozen=True, eq=False)
class FlightContext:
    spec: MissionSpec
    robot: RobotModel
    plant: Plant
    world: World
    current: CurrentParams | None
    settings: RunnerSettings
    guard: LoopGuard
    shape_at: Callable[[float], np.ndarray]  # mission time -> (n_joints,) rad
    clock: MissionClock

    def seed(self, k: int) -> int:
        return int(self.spec.seed) + k


@dataclass(eq=False)
class FlownSegment:
    """Control-rate series of one flown segment (segment-local time t (n,) s; q (n, nq);
    zeta (n, nv); nu_cmd (n, 6); thrust_cmd, thrust (n, n_thrusters) N; alloc_error (n, 6);
    cross_track, vertical_track (n,) m, NaN where not measured) and its monitor samples at
    t_mon (m,) s: standoff_error, clearance (m,) m, coverage (m,) 0..1."""

    t: np.ndarray
    q: np.ndarray
    zeta: np.ndarray
    nu_cmd: np.ndarray
    thrust_cmd: np.ndarray
    thrust: np.ndarray
    alloc_error: np.ndarray
    cross_track: np.ndarray
    vertical_track: np.ndarray
    t_mon: np.ndarray = field(default_factory=lambda: np.zeros(0))
    standoff_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    clearance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    coverage: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stop_reason: str | None = None
    end_state: State | None = None
    path_ned: np.ndarray | None = None
    figures: dict = field(default_factory=dict)
    events: list = field(default_factory=list)  # (kind, message) at the segment's start
    face_seen: np.ndarray | None = None  # (F,) per-face seen fraction of the target, mesh order (NaN off target)


@dataclass(frozen=True, eq=False)
class Flight:
    """What was flown: (planned segment, its start in mission time s, FlownSegment) in order,
    up to the one that ended the flight; status and reason of the ending."""

    segments: tuple[tuple[PlannedSegment, float, FlownSegment], ...]
    status: RunStatus
    reason: str | None


def _nan(n: int, k: int | None = None) -> np.ndarray:
    return np.full((n,) if k is None else (n, k), np.nan)


def _end_state(plant: Plant, t, q, zeta) -> State | None:
    if len(t) == 0:
        return None
    return State(0.0, np.array(q[-1]), np.array(zeta[-1]), np.zeros(plant.thrusters.n))


def _series(ctx: FlightContext, run, **kw) -> FlownSegment:
    """A FlownSegment of a sim wrapper's run (the fields every run type has), plus ``kw``."""
    n = len(run.t)
    kw.setdefault("cross_track", _nan(n))
    kw.setdefault("vertical_track", _nan(n))
    return FlownSegment(
        t=run.t, q=run.q, zeta=run.zeta, nu_cmd=run.nu_cmd, thrust_cmd=run.thrust_cmd, thrust=run.thrust,
        alloc_error=run.alloc_error, stop_reason=run.stop_reason, end_state=_end_state(ctx.plant, run.t, run.q, run.zeta),
        **kw,
    )


def _monitor_posthoc(ctx: FlightContext, out: FlownSegment) -> FlownSegment:
    """Clearance every monitor_period_s of a segment whose loop does not measure it itself
    (no target surface: coverage and stand-off are NaN)."""
    if ctx.world.terrain is None or len(out.t) == 0:
        return out
    every = max(1, int(round(ctx.settings.monitor_period_s / ctx.plant.dt)))
    idx = np.arange(0, len(out.t), every)
    col = ctx.world.collider(ctx.robot)
    out.t_mon = out.t[idx]
    out.clearance = np.array([col.clearance(out.q[i]).distance_m for i in idx])
    out.coverage = _nan(len(idx))
    out.standoff_error = _nan(len(idx))
    return out


def _horizontal_error_at_rows(ctx: FlightContext, Q: np.ndarray, frame_id: int, polyline: np.ndarray, inside_only: bool = False) -> np.ndarray:
    """(n,) signed horizontal distance of a robot frame from a polyline, at the recorded rows
    only (NaN at the others, which the Recording drops): forward kinematics and the distance
    search are not worth doing at every control step. inside_only: NaN where the frame's foot
    lies at or beyond the polyline's ends."""
    from seasnake.sim.pipeline import _horizontal_offsets

    out = _nan(len(Q))
    rows = ctx.settings.record_rows(len(Q), ctx.plant.dt)
    if len(rows) == 0:
        return out
    data = ctx.robot.model.createData()
    P = np.zeros((len(rows), 3))
    for j, i in enumerate(rows):
        pin.framesForwardKinematics(ctx.robot.model, data, Q[i])
        P[j] = data.oMf[frame_id].translation
    e, u = _horizontal_offsets(P, polyline)
    if inside_only:
        e = np.where((u > 0.0) & (u < len(polyline) - 1), e, np.nan)
    out[rows] = e
    return out


def _start_warning(q_was: np.ndarray, q_start: np.ndarray, what: str) -> list:
    d = float(np.linalg.norm(q_was[:3] - q_start[:3]))
    if d > START_OFF_WARNING_M:
        return [("warning", what.format(d=d))]
    return []


_ON_PATTERN = "starts on its pattern, {d:.1f} m from where the robot was: add a transit before it to fly there"


# --------------------------------------------------------------------------------------------
# one function per plan type


def _fly_joystick(ctx: FlightContext, ps: PlannedSegment, plan: JoystickPlan, state: State, t0: float) -> FlownSegment:
    from seasnake.sim.joystick import ClosedLoopSettings, run_joystick

    settings = ClosedLoopSettings(ctx.shape_at(t0), current=ctx.current, seed=ctx.seed(ps.index))
    run = run_joystick(
        ctx.plant, plan.schedule, plan.duration_s, settings, state0=state, guard=ctx.guard,
        shape_at=ctx.shape_at.shifted(t0),
    )
    return _monitor_posthoc(ctx, _series(ctx, run))


def _fly_path(ctx: FlightContext, ps: PlannedSegment, plan: WaypointsPlan, state: State, t0: float, path_ned) -> FlownSegment:
    """A waypoint polyline with LOS guidance (waypoints and transit segments)."""
    from seasnake.sim.guided import GuidedSettings, run_waypoints

    settings = GuidedSettings(ctx.shape_at(t0), plan.los, current=ctx.current, seed=ctx.seed(ps.index))
    run = run_waypoints(
        ctx.plant, plan.path, plan.budget_s, settings, state.q, state0=state, guard=ctx.guard,
        shape_at=ctx.shape_at.shifted(t0),
    )
    out = _series(ctx, run, cross_track=run.cross_track, vertical_track=run.vertical_track, path_ned=path_ned)
    if len(run.t) and run.stop_reason is None and not run.finished:
        out.events.append(("warning", "the path was not finished within the segment's time budget"))
    return _monitor_posthoc(ctx, out)


def _fly_waypoints(ctx, ps, plan: WaypointsPlan, state, t0) -> FlownSegment:
    return _fly_path(ctx, ps, plan, state, t0, ps.path_ned)


def _fly_transit(ctx, ps, plan: TransitPlan, state, t0) -> FlownSegment:
    out = _fly_path(ctx, ps, plan.waypoints, state, t0, ps.path_ned)
    P = plan.planned
    out.events.insert(0, ("info", f"OMPL transit path {P.length_m:.1f} m planned in {P.planning_time_s:.2f} s, "
                                  f"flown through {len(ps.path_ned)} waypoints"))
    out.events[1:1] = _start_warning(state.q, plan.start, "starts {d:.1f} m from its planned start (where the previous segment was planned to end)")
    return out


def _inspected(ctx: FlightContext, run, ps: PlannedSegment, target: np.ndarray, state: State, standoff: float | None = None,
               cross_track=None) -> FlownSegment:
    """A FlownSegment of an inspection run (monitors sampled inside the loop)."""
    out = _series(
        ctx, run, t_mon=run.t_monitor, clearance=run.clearance_m, coverage=run.coverage,
        standoff_error=(run.standoff_true_m - standoff) if standoff is not None else _nan(len(run.t_monitor)),
        path_ned=ps.path_ned, **({} if cross_track is None else {"cross_track": cross_track}),
    )
    face = np.full(len(ctx.world.mesh.faces), np.nan)
    face[target] = run.face_seen
    out.face_seen = face
    if len(run.coverage):
        out.figures["coverage"] = float(run.coverage[-1])
    if len(run.t):
        out.events[:0] = _start_warning(state.q, run.q[0], _ON_PATTERN)
    return out


def _fly_lawnmower(ctx, ps, plan: LawnmowerPlan, state, t0) -> FlownSegment:
    """A seabed survey: the camera follows the lawnmower lines at the altitude, looking down
    from the pitched head (``survey_shape`` unless the mission gives a shape), while the pose
    PID holds link 3 level along the lines (a head-down robot cannot be steered by its head's
    attitude, which LOS guidance would do)."""
    from seasnake.guidance.trajectory import BodyTrack, PolylineTrajectory
    from seasnake.sim.inspection import InspectionSettings, run_inspection
    from seasnake.sim.pipeline import DOWN
    from seasnake.world.coverage import CoverageMap

    robot = ctx.robot
    shape = survey_shape(robot) if ctx.spec.body_shape == "straight" else ctx.shape_at(t0)
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q_joints=shape))
    X_FC = data.oMf[robot.link_frame_ids[2]].actInv(data.oMf[robot.camera_frame_id])
    track = BodyTrack(PolylineTrajectory(plan.points, plan.speed_m_s, ps.name), X_FC.translation.copy())
    camera = camera_model()
    settings = InspectionSettings(
        shape, axis_ref=lambda t: DOWN, camera=camera, seed=ctx.seed(ps.index), current=ctx.current,
        attitude_ref=track.attitude, track_control_link=True, monitor_period_s=ctx.settings.monitor_period_s,
    )
    cmap = CoverageMap(ctx.world.mesh, plan.target, camera, caster=ctx.world.caster())
    run = run_inspection(
        ctx.plant, track, settings, ctx.world.caster(), ctx.world.collider(robot), cmap,
        progress=ctx.clock.pattern_time, guard=ctx.guard,
    )
    # cross-track: the camera's horizontal distance from its line
    ct = _horizontal_error_at_rows(ctx, run.q, robot.camera_frame_id, plan.points)
    return _inspected(ctx, run, ps, plan.target, state, cross_track=ct)


def _fly_wall(ctx, ps, plan: WallPlan, state, t0) -> FlownSegment:
    from seasnake.guidance.camera import CameraPoseSolver
    from seasnake.guidance.trajectory import PolylineTrajectory
    from seasnake.guidance.wall_follow import WallFollowParams
    from seasnake.sim.inspection import InspectionSettings, run_inspection
    from seasnake.world.coverage import CoverageMap
    from seasnake.world.sensors import RangeFanParams

    camera = camera_model()
    inward = plan.inward
    fan = RangeFanParams() if ctx.spec.sensor_noise else RangeFanParams(range_noise_std_m=0.0)
    settings = InspectionSettings(
        ctx.shape_at(t0), axis_ref=lambda t: inward, wall=WallFollowParams(standoff_m=plan.standoff_m),
        camera=camera, range_fan=fan, current=ctx.current, seed=ctx.seed(ps.index),
        monitor_period_s=ctx.settings.monitor_period_s, aim_solver=CameraPoseSolver(ctx.robot),
    )
    caster = ctx.world.caster()
    cmap = CoverageMap(ctx.world.mesh, plan.target, camera, caster=caster)
    run = run_inspection(
        ctx.plant, PolylineTrajectory(plan.points, plan.speed_m_s, ps.name), settings, caster,
        ctx.world.collider(ctx.robot), cmap, progress=ctx.clock.pattern_time, guard=ctx.guard,
    )
    out = _inspected(ctx, run, ps, plan.target, state, standoff=plan.standoff_m)
    if len(run.t):
        err = run.standoff_true_m - plan.standoff_m
        out.figures.update(standoff_rms_m=float(np.sqrt(np.nanmean(err**2))), standoff_max_m=float(np.nanmax(np.abs(err))))
    return out


def _fly_pipeline(ctx, ps, plan: PipelinePlan, state, t0) -> FlownSegment:
    from seasnake.sim.inspection import InspectionSettings, run_inspection
    from seasnake.sim.pipeline import DOWN, _figures, camera_geometry
    from seasnake.world.coverage import CoverageMap

    camera = camera_model()
    caster = ctx.world.caster()
    settings = InspectionSettings(
        # governor at 0.5 rather than the wall's 0.7: the feed-forward does not know the current,
        # and with 0.7 a 0.05 m/s cross current saturates the thrusters on the way back (lateral
        # RMS 0.12 m, peak 0.78 m, measured) where 0.5 leaves the headroom to hold 0.03 m RMS
        plan.shape, axis_ref=lambda t: DOWN, camera=camera, seed=ctx.seed(ps.index), current=ctx.current,
        governor_margin=0.5, attitude_ref=plan.ref.attitude, track_control_link=True,
        monitor_period_s=ctx.settings.monitor_period_s,
    )
    cmap = CoverageMap(ctx.world.mesh, plan.target, camera, caster=caster)
    run = run_inspection(
        ctx.plant, plan.ref, settings, caster, ctx.world.collider(ctx.robot), cmap, progress=ctx.clock.pattern_time,
        guard=ctx.guard,
    )
    # cross-track: link 3's horizontal offset from the pipe axis (the lateral error), while it
    # is over the pipe (its foot strictly inside the centreline); NaN in the overrun and turn.
    # The one lateral figure of the segment (cross_track_rms_m / _max_m, from these rows): the
    # pass figures below come from sim.pipeline, whose own lateral figures are not used.
    lat = _horizontal_error_at_rows(ctx, run.q, ctx.robot.link_frame_ids[2], plan.centre, inside_only=True)
    out = _inspected(ctx, run, ps, plan.target, state, cross_track=lat)
    if len(run.t) and run.stop_reason is None:
        f = _figures(ctx.robot, run, plan.centre, camera_geometry(ctx.robot, plan.shape), 0.5, 0.0)
        out.figures.update(coverage_pass1=f.coverage_pass1, mean_speed_m_s=f.mean_speed_m_s)
    return out


FLYERS: dict[type, Callable] = {
    JoystickPlan: _fly_joystick, WaypointsPlan: _fly_waypoints, TransitPlan: _fly_transit,
    LawnmowerPlan: _fly_lawnmower, WallPlan: _fly_wall, PipelinePlan: _fly_pipeline,
}


def fly(plan: MissionPlan, ctx: FlightContext, state: State) -> Flight:
    """Fly every segment of ``plan`` from ``state`` (mission time 0), in order, until one ends
    the flight: a guard stop (cancelled: status cancelled; diverged, non-finite: failed) or an
    error in a segment (failed, the reason naming the segment)."""
    flown: list[tuple[PlannedSegment, float, FlownSegment]] = []
    status, reason = RunStatus.COMPLETED, None
    t0 = 0.0
    clock = ctx.clock
    for ps in plan.segments:
        clock.k, clock.t0_s, clock.t_ref_s = ps.index, t0, None
        try:
            out = FLYERS[type(ps.plan)](ctx, ps, ps.plan, state, t0)
        except (SeasnakeError, *STEP_FAILURES) as exc:
            status, reason = RunStatus.FAILED, f"{ps.name}: {exc}"
            break
        flown.append((ps, t0, out))
        if out.stop_reason is not None:
            status = RunStatus.CANCELLED if out.stop_reason == "cancelled" else RunStatus.FAILED
            reason = out.stop_reason if status == RunStatus.CANCELLED else f"{ps.name}: {out.stop_reason}"
            break
        if out.end_state is not None:
            state = out.end_state
            t0 += float(out.t[-1]) + ctx.plant.dt
        clock.done_nominal_s += ps.duration_s
    return Flight(tuple(flown), status, reason)
