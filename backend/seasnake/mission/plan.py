"""Planning: a MissionSpec and its World -> a MissionPlan, one typed plan per segment, before
anything is simulated.

Every expensive or fallible planner runs here: lawnmower and wall patterns, the pipeline
track, the coverage targets, waypoint checks against the terrain and the OMPL transit path.
A bad value is rejected naming the segment and the value; the flight (``mission.fly``) only
flies what was planned.

Transit starts. A transit is planned from where the previous segment is planned to end: the
mission's start pose, the previous transit's goal, the last waypoint of a waypoints segment
(heading along its last leg), or the last point of an inspection pattern (heading toward the
goal: the pattern's attitude is the inspection's, the transit turns first). A joystick
segment's end is known only once flown, so a transit right after one is refused. The flight
reports a warning when the robot starts a transit more than 1 m from its planned start.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from seasnake.guidance.errors import GuidanceError
from seasnake.guidance.los import LOSParams, WaypointPath
from seasnake.mission import bounds
from seasnake.mission.errors import MissionRunError
from seasnake.mission.settings import RunnerSettings
from seasnake.mission.spec import MissionSpec, Pose
from seasnake.mission.world import World
from seasnake.physics.simulator import DEFAULT_CONTROL_DT_S
from seasnake.robot.model import RobotModel
from seasnake.sim.joystick import JoystickSegment
from seasnake.world.planning import NoPathError, PlanningRequestError, TransitPath

SURVEY_HEAD_PITCH_DEG = 60.0
"""Joint 1 pitch of the seabed-survey shape: the head looks 60 deg below the level body."""

TRANSIT_BOUNDS_PAD_M = 10.0
"""The OMPL state space of a transit: the terrain's and both ends' box grown by this, m (and
never above the sea surface)."""


def shape_angles(robot: RobotModel, shape) -> np.ndarray:
    """(n_joints,) rad of a mission shape: 'straight', 'U' or 8 joint angles in deg."""
    if shape == "straight":
        return np.asarray(robot.straight(), float)
    if shape == "U":
        return np.asarray(robot.u_shape(), float)
    return np.radians(np.asarray(shape, float))


def survey_shape(robot: RobotModel) -> np.ndarray:
    """(n_joints,) rad: straight body, head pitched down by joint 1 (camera 30 deg off nadir)."""
    q = np.asarray(robot.straight(), float).copy()
    q[0] = math.radians(SURVEY_HEAD_PITCH_DEG)
    return q


def camera_model():
    """The head camera of every inspection segment (``world.coverage.CameraModel`` defaults)."""
    from seasnake.world.coverage import CameraModel

    return CameraModel()


# --------------------------------------------------------------------------------------------
# one plan per segment kind


@dataclass(frozen=True, eq=False)
class JoystickPlan:
    schedule: tuple[JoystickSegment, ...]  # commands [surge, sway, heave, yaw] in [-1, 1] over segment time
    duration_s: float


@dataclass(frozen=True, eq=False)
class WaypointsPlan:
    """path: the checked waypoint polyline; budget_s: simulated time allowed to finish it."""

    path: WaypointPath
    los: LOSParams
    budget_s: float


@dataclass(frozen=True, eq=False)
class TransitPlan:
    """start, goal: (5,) head poses [n, e, d, yaw, pitch] (NED m, rad); planned: the OMPL path;
    then flown like a waypoints segment through ``waypoints`` (the path thinned for LOS)."""

    start: np.ndarray
    goal: np.ndarray
    planned: TransitPath
    waypoints: WaypointsPlan


@dataclass(frozen=True, eq=False)
class LawnmowerPlan:
    """points: (K, 3) NED m camera track at the altitude; target: (F,) seabed face indices."""

    points: np.ndarray
    target: np.ndarray
    speed_m_s: float


@dataclass(frozen=True, eq=False)
class WallPlan:
    """points: (K, 3) NED m reference track at the stand-off; target: (F,) wall face indices;
    inward: (3,) unit normal into the wall."""

    points: np.ndarray
    target: np.ndarray
    inward: np.ndarray
    standoff_m: float
    speed_m_s: float


@dataclass(frozen=True, eq=False)
class PipelinePlan:
    """ref: the control link's reference (a UTurnReference, or its first pass); shape: (n_joints,)
    rad; centre: (K, 3) NED m pipe axis; target: (F,) upper-half tube face indices."""

    ref: Any
    shape: np.ndarray
    centre: np.ndarray
    target: np.ndarray


SegmentPlan = JoystickPlan | WaypointsPlan | TransitPlan | LawnmowerPlan | WallPlan | PipelinePlan


@dataclass(frozen=True, eq=False)
class PlannedSegment:
    index: int
    kind: str
    name: str  # "segments[2] (waypoints)": carried into every error and event
    duration_s: float  # nominal (planned) simulated time
    path_ned: np.ndarray | None  # (K, 3) reference path, for the viewer and the exports
    plan: SegmentPlan
    end_pose: np.ndarray | None  # (5,) planned head pose [n, e, d, yaw, pitch] at the end; None: known once flown


@dataclass(frozen=True, eq=False)
class MissionPlan:
    spec: MissionSpec
    segments: tuple[PlannedSegment, ...]
    # planning warnings (segment index, message), emitted as "warning" events at the segment's
    # start: a current within 20% of what the flight envelope holds (mission.envelope_check)
    warnings: tuple[tuple[int, str], ...] = ()

    @property
    def duration_s(self) -> float:
        return float(sum(s.duration_s for s in self.segments))


# --------------------------------------------------------------------------------------------
# the planners: _Ask -> (planned duration s, path_ned (K, 3) or None, plan, planned end pose (5,) or None)


@dataclass(frozen=True)
class _Ask:
    """What a segment planner is given."""

    spec: MissionSpec
    seg: Any  # the segment's spec
    index: int
    name: str
    robot: RobotModel
    world: World
    settings: RunnerSettings
    start_pose: np.ndarray | None  # (5,) planned head pose the segment starts from, None if unknown

    @property
    def seed(self) -> int:
        return int(self.spec.seed) + self.index


def _length(W: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(W, axis=0), axis=1)))


def _pose_along(points: np.ndarray) -> np.ndarray:
    """(5,) the last point of a polyline, heading along its last leg."""
    d = points[-1] - points[-2]
    return np.array([*points[-1], math.atan2(d[1], d[0]), math.atan2(-d[2], math.hypot(d[0], d[1]))])


def _pose_at_end(point: np.ndarray) -> np.ndarray:
    """(5,) a pattern's last point, heading NaN: a transit from it faces its goal."""
    return np.array([*point, math.nan, math.nan])


def pose_of(pose: Pose) -> np.ndarray:
    """(5,) [n, e, d, yaw, pitch] of a mission pose (roll dropped: the planners' state space has
    none, the straight robot's collision volume is symmetric about its axis)."""
    return np.array([*pose.position_ned_m, math.radians(pose.yaw_deg), math.radians(pose.pitch_deg)])


def _waypoints_plan(points: np.ndarray, los: LOSParams, name: str, settings: RunnerSettings) -> WaypointsPlan:
    path = WaypointPath(np.asarray(points, float), segment=name)
    budget = settings.waypoint_time_factor * float(np.sum(path.lengths_m)) / los.cruise_speed_m_s + 60.0
    return WaypointsPlan(path, los, budget)


def _plan_joystick(a: _Ask):
    seg = a.seg
    schedule = tuple(JoystickSegment(c.t_start_s, c.t_end_s, (c.surge, c.sway, c.heave, c.yaw)) for c in seg.schedule)
    return seg.duration_s, None, JoystickPlan(schedule, seg.duration_s), None


def _plan_waypoints(a: _Ask):
    from seasnake.guidance.patterns import check_waypoints

    seg = a.seg
    W = np.asarray(seg.points_ned_m, float)
    check_waypoints(W, a.name, a.world.inside if a.world.terrain is not None else None)
    los = LOSParams(lookahead_m=seg.lookahead_m, cruise_speed_m_s=seg.speed_m_s, sigma_per_s=seg.ilos_gain_per_s,
                    acceptance_radius_m=seg.acceptance_radius_m)
    return _length(W) / seg.speed_m_s, W, _waypoints_plan(W, los, a.name, a.settings), _pose_along(W)


def _plan_lawnmower(a: _Ask):
    from matplotlib.path import Path as PolyPath

    from seasnake.guidance.patterns import lawnmower_seabed

    seg, world = a.seg, a.world
    if world.terrain is None:
        raise MissionRunError(f"{a.name}: a lawnmower needs a terrain (the seabed); the mission names none")
    W = lawnmower_seabed(
        seg.polygon_ne_m, seg.altitude_m, camera_model(), seg.overlap, seg.heading_deg,
        seabed_depth=world.seabed_depth, segment=a.name, inside_terrain=world.inside,
    )
    mesh = world.mesh
    inside = PolyPath(np.asarray(seg.polygon_ne_m, float)).contains_points(mesh.triangles_center[:, :2])
    up = mesh.face_normals[:, 2] < -0.5  # the seabed (facing up), not the flanks of a pipe or rock
    target = np.flatnonzero(inside & up)
    if not len(target):
        raise MissionRunError(f"{a.name}: polygon_ne_m covers no face of the seabed of {world.label or 'the terrain'} "
                              "(no upward face's centre inside it): nothing to survey")
    plan = LawnmowerPlan(W, target, seg.speed_m_s)
    return _length(W) / seg.speed_m_s, W, plan, _pose_at_end(W[-1])


def _transit_bounds(world: World, start: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = world.mesh.bounds
    pad = TRANSIT_BOUNDS_PAD_M
    bmin = np.minimum(lo - pad, np.minimum(start[:3], goal[:3]) - pad)
    bmax = np.maximum(hi + pad, np.maximum(start[:3], goal[:3]) + pad)
    bmin[2] = max(bmin[2], 0.0)
    return bmin, bmax


def _plan_transit(a: _Ask):
    from seasnake.sim.transit import TRANSIT_LOS, WAYPOINT_SPACING_M, thin_path
    from seasnake.world.planning import plan_transit

    seg, world = a.seg, a.world
    if world.terrain is None:
        raise MissionRunError(f"{a.name}: a transit plans around a terrain; the mission names none")
    goal = pose_of(seg.goal)
    if world.inside(goal[None, :3])[0]:
        raise GuidanceError(a.name, "goal.position_ned_m", seg.goal.position_ned_m, "inside the terrain")
    if a.start_pose is None:
        raise MissionRunError(f"{a.name}: follows a joystick segment, whose end is known only once flown; a transit "
                              "is planned before anything flies: start it from a waypoints segment or the start pose")
    start = a.start_pose.copy()
    if not np.isfinite(start[3]):  # after a pattern: face the goal
        d = goal[:3] - start[:3]
        start[3:] = math.atan2(d[1], d[0]), math.atan2(-d[2], max(math.hypot(d[0], d[1]), 1e-9))
        start[4] = float(np.clip(start[4], -0.5 * math.pi, 0.5 * math.pi))
    bmin, bmax = _transit_bounds(world, start, goal)
    col = world.collider(a.robot)
    try:
        planned = plan_transit(
            start, goal, lambda q: col.is_valid(q, seg.margin_m), bmin, bmax,
            robot=a.robot, time_limit_s=seg.time_limit_s, seed=a.seed,
        )
    except (NoPathError, PlanningRequestError) as exc:  # also an invalid start or goal: name the segment
        raise MissionRunError(f"{a.name}: {exc}") from exc
    wps = thin_path(planned.poses[:, :3], WAYPOINT_SPACING_M)
    if len(wps) < 2:
        wps = np.vstack([start[:3], goal[:3]])
    los = replace(TRANSIT_LOS, cruise_speed_m_s=seg.speed_m_s)
    plan = TransitPlan(start, goal, planned, _waypoints_plan(wps, los, a.name, a.settings))
    return planned.length_m / seg.speed_m_s, wps, plan, goal


def _plan_wall(a: _Ask):
    from seasnake.guidance.patterns import vertical_lawnmower_wall, wall_region_from_sidecar

    seg, world = a.seg, a.world
    side = world.sidecar
    if side is None or side.wall is None:
        raise MissionRunError(f"{a.name}: wall mapping needs the terrain's wall sidecar (face, profile); {world.label or 'the terrain'} has none")
    region = wall_region_from_sidecar(side.as_dict(), seg.margin_top_m, seg.margin_bottom_m, seg.width_m)
    W = vertical_lawnmower_wall(region, seg.standoff_m, camera_model(), seg.overlap, seg.direction, segment=a.name)
    mesh = world.mesh
    c = mesh.triangles_center
    wall = side.wall
    target = np.flatnonzero(
        wall.faces.mask(len(mesh.faces)) & (np.abs(c[:, 0] - wall.n_mid_m) <= 0.5 * seg.width_m)
        & (c[:, 2] >= side.top_depth_m + seg.margin_top_m) & (c[:, 2] <= side.seabed_depth_m - seg.margin_bottom_m)
    )
    if not len(target):
        raise MissionRunError(f"{a.name}: width_m = {seg.width_m:g} (with margin_top_m, margin_bottom_m) covers no face "
                              f"of the wall of {world.label or 'the terrain'}: nothing to map")
    plan = WallPlan(W, target, -wall.outward_normal_ned, seg.standoff_m, seg.speed_m_s)
    return _length(W) / seg.speed_m_s, W, plan, _pose_at_end(W[-1])


def _plan_pipeline(a: _Ask):
    from seasnake.guidance.patterns import pipeline_track
    from seasnake.sim.pipeline import UTurnReference, pipeline_shape, upper_half_faces

    seg, world, robot = a.seg, a.world, a.robot
    side = world.sidecar
    if side is None or side.pipe is None:
        raise MissionRunError(f"{a.name}: pipeline following needs the terrain's pipe sidecar (centreline); {world.label or 'the terrain'} has none")
    centre, diameter = side.pipe.centreline_ned_m, side.pipe.diameter_m
    shape = shape_angles(robot, a.spec.body_shape) if a.spec.body_shape != "straight" else pipeline_shape(robot)
    track = pipeline_track(centre, seg.height_above_top_m, diameter, step_m=0.5, segment=a.name, camera=camera_model())
    ref = UTurnReference(track, seg.speed_m_s)
    if not seg.two_passes:
        ref = ref.first_pass()
    plan = PipelinePlan(ref, shape, centre, upper_half_faces(world.mesh, side.as_dict()))
    return ref.duration_s, track, plan, _pose_at_end(_pipeline_head_end(robot, shape, ref))


def _pipeline_head_end(robot: RobotModel, shape: np.ndarray, ref) -> np.ndarray:
    """(3,) the head's position where the pipeline reference ends: the reference moves the
    control link (link 3), the head is carried from it by the plan's shape,
    p_WH = p_WL + R_WL (X_HL^-1).translation, R_WL the reference's attitude."""
    from seasnake.control.envelope import link_in_head

    X_LH = link_in_head(robot, np.asarray(shape, float), link=3).inverse()
    t = ref.duration_s
    return np.asarray(ref.at(t)[0], float) + np.asarray(ref.attitude(t), float) @ X_LH.translation


PLANNERS: dict[str, Callable[[_Ask], tuple]] = {
    "joystick": _plan_joystick, "waypoints": _plan_waypoints, "lawnmower": _plan_lawnmower,
    "transit": _plan_transit, "wall_mapping": _plan_wall, "pipeline": _plan_pipeline,
}


def check_plan_bounds(segments, robot: RobotModel, settings: RunnerSettings, dt: float) -> None:
    """The bounds of ``mission.bounds`` on the planned durations (the spec could only estimate
    patterns whose size the terrain gives): MissionRunError naming the segment when one lasts
    more than MAX_SEGMENT_DURATION_S, when the sum passes MAX_MISSION_DURATION_S, or when the
    run's memory estimate for this robot and record period passes MAX_RUN_MEMORY_BYTES."""
    total = 0.0
    for ps in segments:
        total += ps.duration_s
        if ps.duration_s > bounds.MAX_SEGMENT_DURATION_S:
            raise MissionRunError(f"{ps.name}: planned to take {bounds.fmt_duration(ps.duration_s)} of simulated time, "
                                  f"over the limit of {bounds.fmt_duration(bounds.MAX_SEGMENT_DURATION_S)} per segment")
        if total > bounds.MAX_MISSION_DURATION_S:
            raise MissionRunError(f"{ps.name}: the mission is planned to take {bounds.fmt_duration(total)} of simulated "
                                  f"time up to this segment, over the limit of {bounds.fmt_duration(bounds.MAX_MISSION_DURATION_S)}")
    floats = bounds.control_row_floats(robot.nq, robot.nv, robot.spec.n_thrusters, robot.n_joints)
    mem = bounds.run_memory_bytes(total, control_floats=floats, control_dt_s=dt, record_period_s=settings.record_period_s,
                                  n_segments=len(segments))
    if mem > bounds.MAX_RUN_MEMORY_BYTES:
        raise MissionRunError(f"segments: a run of {bounds.fmt_duration(total)} would hold about {mem / 2**30:.2f} GiB "
                              f"({floats} floats per {dt:g} s control step, a recording row every "
                              f"{settings.record_period_s:g} s), over the cap of {bounds.MAX_RUN_MEMORY_BYTES / 2**30:.0f} GiB")


def plan_mission(spec: MissionSpec, world: World, robot: RobotModel, *, settings: RunnerSettings = RunnerSettings()) -> MissionPlan:
    """Plan every segment; raises GuidanceError / MissionRunError naming the segment. The
    mission's current is checked against the flight envelope of each segment's shape and
    headings (``mission.envelope_check``): beyond it a MissionRunError naming the segment, the
    current and the limit; within 20% of it a warning in ``MissionPlan.warnings``. The planned
    durations are checked against the mission bounds (``check_plan_bounds``)."""
    if any(i >= robot.spec.n_thrusters for i in spec.failed_thrusters):
        raise MissionRunError(f"failed_thrusters: {spec.failed_thrusters} names a thruster beyond 0..{robot.spec.n_thrusters - 1}")
    out = []
    pose = pose_of(spec.start)
    for k, seg in enumerate(spec.segments):
        name = f"segments[{k}] ({seg.type})"
        duration, path, plan, end = PLANNERS[seg.type](_Ask(spec, seg, k, name, robot, world, settings, pose))
        out.append(PlannedSegment(k, seg.type, name, float(duration), path, plan, end))
        pose = end
    check_plan_bounds(out, robot, settings, DEFAULT_CONTROL_DT_S)
    from seasnake.mission.envelope_check import check_currents

    warnings = []
    for c in check_currents(spec, out, robot):
        if c.level == "error":
            raise MissionRunError(f"{c.segment}: {c.message}")
        if c.level == "warning":
            warnings.append((c.index, c.message))
    return MissionPlan(spec, tuple(out), tuple(warnings))
