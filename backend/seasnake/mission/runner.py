"""The mission runner: MissionSpec -> plan -> simulation -> Recording (+ summary).

``run_mission(spec, ...)`` plans every segment first (patterns, tracks, waypoint checks: bad
values are rejected before any simulation, naming the segment and the value), then flies the
segments in order with the closed loops of ``seasnake.sim`` (guidance, controllers,
allocation, thrusters, dynamics, sensors), measures clearance and coverage, and returns a
``RunResult`` holding a ``Recording`` whether the run completed, was cancelled or failed.

Continuity: a joystick, waypoints or transit segment starts from the state the previous
segment ended in. A lawnmower, wall-mapping or pipeline segment starts on its pattern (the
robot placed at the pattern's start, in the pattern's shape, at rest), as its guidance
assumes; when that is more than 1 m from where the previous segment ended, a warning event
says so (put a transit before it to fly there).
At a join the thrusters restart from rest (their shaft state is not carried over; with the
first-order thruster model of the robot file that is a 0.05 s lag).
Determinism: all randomness (current, sensor noise, planner) comes from the mission seed
(segment k uses seed + k), so a mission and seed give identical recordings.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pinocchio as pin

from seasnake.errors import SeasnakeError
from seasnake.guidance.errors import GuidanceError
from seasnake.mission import bounds
from seasnake.mission.power import EnergyBudget, battery_warning, energy_budget, power_assumptions
from seasnake.mission.recording import COLUMNS, Event, Recording
from seasnake.mission.spec import MissionSpec, Pose
from seasnake.paths import REPO_DIR
from seasnake.physics.current import CurrentParams
from seasnake.physics.simulator import DEFAULT_CONTROL_DT_S, Plant, State
from seasnake.robot.model import RobotModel
from seasnake.sim.guard import STEP_FAILURES, LoopGuard
from seasnake.world.terrain import Terrain


class MissionRunError(SeasnakeError, ValueError):
    """A mission that cannot be planned or run (missing terrain, a segment without what it
    needs); the message names the field or segment and the value."""


@dataclass(frozen=True)
class RunnerSettings:
    """record_period_s: spacing of the Recording's rows, s (a multiple of the 0.02 s control
    period). monitor_period_s: clearance and coverage sampling, s. (The power model's figures,
    propeller diameter, efficiency, hotel load and battery, come from the robot file's [power].)
    waypoint_time_factor: a waypoints segment is given factor x length / speed + 60 s.
    saturation_share: a saturation event starts when this share of the live thrusters is at
    its limit and ends when it drops below; episodes less than saturation_merge_s apart merge."""

    record_period_s: float = 0.2
    monitor_period_s: float = 0.5
    waypoint_time_factor: float = 3.0
    saturation_share: float = 0.25
    saturation_merge_s: float = 10.0  # saturation episodes closer than this are one event
    divergence_speed_m_s: float = 20.0  # a head speed beyond this ends the run as diverged


@dataclass(frozen=True)
class Progress:
    fraction: float  # 0..1 of the planned mission time
    sim_time_s: float
    eta_s: float | None  # wall-clock seconds left, None before it can be estimated
    segment: int
    n_segments: int


@dataclass(frozen=True, eq=False)
class World:
    """The terrain a mission flies over (optional for joystick-only missions) and its sidecar
    (the generator's facts: wall face, pipe centreline), with lazily built queries."""

    terrain: Terrain | None = None
    sidecar: dict | None = None
    label: str = ""
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def mesh(self):
        if self.terrain is None:
            raise MissionRunError("terrain: this segment needs a terrain, the mission names none")
        return self.terrain.mesh

    def collider(self, robot: RobotModel):
        from seasnake.world.collision import TerrainCollider

        if "collider" not in self._cache:
            self._cache["collider"] = TerrainCollider(robot, self.mesh)
        return self._cache["collider"]

    def caster(self):
        from seasnake.world.raycast import RayCaster

        if "caster" not in self._cache:
            self._cache["caster"] = RayCaster(self.mesh)
        return self._cache["caster"]

    # rays of the inside test: straight up and four tilted 30 deg from it (NED, unit)
    _UP_RAYS = np.array([[0.0, 0.0, -1.0]] + [[0.5 * c, 0.5 * s, -math.sqrt(0.75)] for c, s in ((1, 0), (-1, 0), (0, 1), (0, -1))])

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points below the terrain surface. A ray upward from a point inside
        leaves through the back of the first face it meets (faces oriented toward the water):
        ray . n > 0. Five upward rays vote (a majority of those that hit decides), so a gap in
        the surface, such as the seabed cut away under an embedded pipe, does not let a point
        under it pass as water; a point no ray hits is above everything: water."""
        P = np.atleast_2d(np.asarray(points, float))
        k = len(self._UP_RAYS)
        O = np.repeat(P, k, axis=0)
        D = np.tile(self._UP_RAYS, (len(P), 1))
        hits = self.caster().first_hits(O, D)
        hit = hits.face >= 0
        back = np.zeros(len(O), bool)
        back[hit] = np.einsum("ij,ij->i", self.mesh.face_normals[hits.face[hit]], D[hit]) > 0.0
        n_hit, n_back = hit.reshape(-1, k).sum(1), back.reshape(-1, k).sum(1)
        return 2 * n_back > n_hit

    def seabed_depth(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        """(N,) depth of the first surface below (n, e) seen from the sea surface, m."""
        P = np.column_stack([n, e, np.full(len(n), float(self.mesh.bounds[0, 2]) - 1.0)])
        hits = self.caster().first_hits(P, np.broadcast_to([0.0, 0.0, 1.0], P.shape))
        if np.any(hits.face < 0):
            i = int(np.argmax(hits.face < 0))
            raise MissionRunError(f"terrain: no seabed below (n, e) = ({n[i]:.2f}, {e[i]:.2f}) m")
        return hits.point[:, 2]


def resolve_terrain(spec: MissionSpec, base_dir: Path | None = None) -> World:
    """The World of a mission that names a terrain file, as the CLI resolves it
    (``mission.resolve.FileResolver(base_dir)``: relative paths tried against ``base_dir``, the
    mission file's folder, then the current folder and the repository; a ``<mesh>.json``
    beside the mesh is read as its sidecar). The server resolves stored terrains instead."""
    from seasnake.mission.resolve import FileResolver

    return FileResolver(base_dir).world(spec)


# --------------------------------------------------------------------------------------------
# planning


@dataclass(frozen=True, eq=False)
class PlannedSegment:
    index: int
    kind: str
    name: str  # "segments[2] (waypoints)": carried into every error and event
    duration_s: float  # nominal (planned) simulated time
    path_ned: np.ndarray | None  # (K, 3) reference path, for the viewer and the exports
    data: dict  # what the simulate function needs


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


def _shape(robot: RobotModel, shape) -> np.ndarray:
    if shape == "straight":
        return np.asarray(robot.straight(), float)
    if shape == "U":
        return np.asarray(robot.u_shape(), float)
    return np.radians(np.asarray(shape, float))


def _quat_wxyz(pose: Pose) -> np.ndarray:
    # Fossen's zyx Euler angles: positive pitch raises the nose (x toward -d in NED)
    R = pin.rpy.rpyToMatrix(math.radians(pose.roll_deg), math.radians(pose.pitch_deg), math.radians(pose.yaw_deg))
    qq = pin.Quaternion(R)
    return np.array([qq.w, qq.x, qq.y, qq.z])


def _camera(spec: MissionSpec):
    from seasnake.world.coverage import CameraModel

    return CameraModel()


def _plan_joystick(spec, seg, name, robot, world):
    return seg.duration_s, None, {}


def _plan_waypoints(spec, seg, name, robot, world):
    from seasnake.guidance.patterns import check_waypoints

    W = np.asarray(seg.points_ned_m, float)
    check_waypoints(W, name, world.inside if world.terrain is not None else None)
    L = float(np.sum(np.linalg.norm(np.diff(W, axis=0), axis=1)))
    return L / seg.speed_m_s, W, {"points": W}


def _plan_lawnmower(spec, seg, name, robot, world):
    from seasnake.guidance.patterns import lawnmower_seabed

    if world.terrain is None:
        raise MissionRunError(f"{name}: a lawnmower needs a terrain (the seabed); the mission names none")
    W = lawnmower_seabed(
        seg.polygon_ne_m, seg.altitude_m, _camera(spec), seg.overlap, seg.heading_deg,
        seabed_depth=world.seabed_depth, segment=name, inside_terrain=world.inside,
    )
    L = float(np.sum(np.linalg.norm(np.diff(W, axis=0), axis=1)))
    from matplotlib.path import Path as PolyPath

    mesh = world.mesh
    inside = PolyPath(np.asarray(seg.polygon_ne_m, float)).contains_points(mesh.triangles_center[:, :2])
    up = mesh.face_normals[:, 2] < -0.5  # the seabed (facing up), not the flanks of a pipe or rock
    return L / seg.speed_m_s, W, {"points": W, "target": np.flatnonzero(inside & up)}


def _plan_transit(spec, seg, name, robot, world):
    if world.terrain is None:
        raise MissionRunError(f"{name}: a transit plans around a terrain; the mission names none")
    g = seg.goal
    goal = np.array([*g.position_ned_m, math.radians(g.yaw_deg), math.radians(g.pitch_deg)])
    if world.inside(goal[None, :3])[0]:
        raise GuidanceError(name, "goal.position_ned_m", g.position_ned_m, "inside the terrain")
    return 0.0, np.array([g.position_ned_m]), {"goal": goal}  # duration known once planned


def _plan_wall(spec, seg, name, robot, world):
    from seasnake.guidance.patterns import vertical_lawnmower_wall, wall_region_from_sidecar

    side = world.sidecar
    if not side or "face" not in side:
        raise MissionRunError(f"{name}: wall mapping needs the terrain's wall sidecar (face, profile); {world.label or 'the terrain'} has none")
    region = wall_region_from_sidecar(side, seg.margin_top_m, seg.margin_bottom_m, seg.width_m)
    camera = _camera(spec)
    W = vertical_lawnmower_wall(region, seg.standoff_m, camera, seg.overlap, seg.direction, segment=name)
    mesh = world.mesh
    c = mesh.triangles_center
    lo_f, hi_f = side["face"]["face_index_range"]
    n_mid = 0.5 * sum(side["face"]["n_range_m"])
    top, bottom = float(side["top_depth_m"]), float(side["seabed_depth_m"])
    face = (np.arange(len(mesh.faces)) >= lo_f) & (np.arange(len(mesh.faces)) < hi_f)
    target = np.flatnonzero(
        face & (np.abs(c[:, 0] - n_mid) <= 0.5 * seg.width_m)
        & (c[:, 2] >= top + seg.margin_top_m) & (c[:, 2] <= bottom - seg.margin_bottom_m)
    )
    L = float(np.sum(np.linalg.norm(np.diff(W, axis=0), axis=1)))
    inward = -np.asarray(side["face"]["outward_normal_ned"], float)
    return L / seg.speed_m_s, W, {"points": W, "target": target, "inward": inward}


def _plan_pipeline(spec, seg, name, robot, world):
    from seasnake.guidance.patterns import pipeline_from_sidecar, pipeline_track
    from seasnake.sim.pipeline import UTurnReference, pipeline_shape, upper_half_faces

    side = world.sidecar
    if not side or "pipe" not in side:
        raise MissionRunError(f"{name}: pipeline following needs the terrain's pipe sidecar (centreline); {world.label or 'the terrain'} has none")
    centre, diameter = pipeline_from_sidecar(side)
    shape = _shape(robot, spec.body_shape) if spec.body_shape != "straight" else pipeline_shape(robot)
    track = pipeline_track(centre, seg.height_above_top_m, diameter, step_m=0.5, segment=name, camera=_camera(spec))
    ref = UTurnReference(track, seg.speed_m_s)
    duration = ref.duration_s if seg.two_passes else ref.pass_s
    return duration, track, {
        "ref": ref, "shape": shape, "centre": centre, "target": upper_half_faces(world.mesh, side),
    }


PLANNERS: dict[str, Callable] = {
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
    for k, seg in enumerate(spec.segments):
        name = f"segments[{k}] ({seg.type})"
        duration, path, data = PLANNERS[seg.type](spec, seg, name, robot, world)
        out.append(PlannedSegment(k, seg.type, name, float(duration), path, data))
    check_plan_bounds(out, robot, settings, DEFAULT_CONTROL_DT_S)
    from seasnake.mission.envelope_check import check_currents

    warnings = []
    for c in check_currents(spec, out, robot):
        if c.level == "error":
            raise MissionRunError(f"{c.segment}: {c.message}")
        if c.level == "warning":
            warnings.append((c.index, c.message))
    return MissionPlan(spec, tuple(out), tuple(warnings))


# --------------------------------------------------------------------------------------------
# simulation of one segment


@dataclass(eq=False)
class SegmentOutput:
    """Control-rate series of one segment (segment-local time) and its monitor samples."""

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
    events: list = field(default_factory=list)
    face_seen: np.ndarray | None = None  # (F,) per-face seen fraction of the target, mesh order (NaN off target)


@dataclass(frozen=True, eq=False)
class _Context:
    spec: MissionSpec
    robot: RobotModel
    plant: Plant
    world: World
    current: CurrentParams | None
    settings: RunnerSettings
    guard: LoopGuard
    shape_at: Callable[[float], np.ndarray]  # mission time -> (n_joints,) rad
    pattern_clock: Callable[[float], None]  # inspection loops report their reference time here

    def seed(self, k: int) -> int:
        return int(self.spec.seed) + k


def _nan(n: int, k: int | None = None) -> np.ndarray:
    return np.full((n,) if k is None else (n, k), np.nan)


def _end_state(plant: Plant, t, q, zeta) -> State | None:
    if len(t) == 0:
        return None
    return State(0.0, np.array(q[-1]), np.array(zeta[-1]), np.zeros(plant.thrusters.n))


def _monitor_posthoc(ctx: _Context, out: SegmentOutput) -> SegmentOutput:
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


def record_rows(n: int, plant_dt: float, settings: RunnerSettings) -> np.ndarray:
    """Indices of the control steps a segment of n steps keeps in the Recording: every
    record_period_s, and the segment's last state."""
    if n == 0:
        return np.zeros(0, int)
    idx = np.arange(0, n, max(1, int(round(settings.record_period_s / plant_dt))))
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def _horizontal_error_at_rows(ctx: _Context, Q: np.ndarray, frame_id: int, polyline: np.ndarray, inside_only: bool = False) -> np.ndarray:
    """(n,) signed horizontal distance of a robot frame from a polyline, at the recorded rows
    only (NaN at the others, which the Recording drops): forward kinematics and the distance
    search are not worth doing at every control step. inside_only: NaN where the frame's foot
    lies at or beyond the polyline's ends."""
    from seasnake.sim.pipeline import _horizontal_offsets

    out = _nan(len(Q))
    rows = record_rows(len(Q), ctx.plant.dt, ctx.settings)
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


def _from_guided(ctx: _Context, run, path_ned) -> SegmentOutput:
    n = len(run.t)
    out = SegmentOutput(
        t=run.t, q=run.q, zeta=run.zeta, nu_cmd=run.nu_cmd, thrust_cmd=run.thrust_cmd, thrust=run.thrust,
        alloc_error=run.alloc_error, cross_track=run.cross_track, vertical_track=run.vertical_track,
        stop_reason=run.stop_reason, end_state=_end_state(ctx.plant, run.t, run.q, run.zeta), path_ned=path_ned,
    )
    if n and run.stop_reason is None and not run.finished:
        out.events.append(("warning", "the path was not finished within the segment's time budget"))
    return out


def _sim_joystick(ctx: _Context, ps: PlannedSegment, state: State, t0: float) -> SegmentOutput:
    from seasnake.sim.joystick import ClosedLoopSettings, JoystickSegment, run_joystick

    seg = ctx.spec.segments[ps.index]
    schedule = tuple(JoystickSegment(c.t_start_s, c.t_end_s, (c.surge, c.sway, c.heave, c.yaw)) for c in seg.schedule)
    qd = ctx.shape_at(t0)
    settings = ClosedLoopSettings(qd, current=ctx.current, seed=ctx.seed(ps.index))
    run = run_joystick(
        ctx.plant, schedule, seg.duration_s, settings, state0=state, guard=ctx.guard,
        shape_at=lambda t: ctx.shape_at(t0 + t),
    )
    n = len(run.t)
    out = SegmentOutput(
        t=run.t, q=run.q, zeta=run.zeta, nu_cmd=run.nu_cmd, thrust_cmd=run.thrust_cmd, thrust=run.thrust,
        alloc_error=run.alloc_error, cross_track=_nan(n), vertical_track=_nan(n), stop_reason=run.stop_reason,
        end_state=_end_state(ctx.plant, run.t, run.q, run.zeta),
    )
    return _monitor_posthoc(ctx, out)


def _guided(ctx: _Context, ps: PlannedSegment, state: State, t0: float, points, speed, lookahead, sigma, radius):
    from seasnake.guidance.los import LOSParams, WaypointPath
    from seasnake.sim.guided import GuidedSettings, run_waypoints

    los = LOSParams(lookahead_m=lookahead, cruise_speed_m_s=speed, sigma_per_s=sigma, acceptance_radius_m=radius)
    path = WaypointPath(np.asarray(points, float), segment=ps.name)
    L = float(np.sum(path.lengths_m))
    budget = ctx.settings.waypoint_time_factor * L / speed + 60.0
    settings = GuidedSettings(ctx.shape_at(t0), los, current=ctx.current, seed=ctx.seed(ps.index))
    return run_waypoints(
        ctx.plant, path, budget, settings, state.q, state0=state, guard=ctx.guard,
        shape_at=lambda t: ctx.shape_at(t0 + t),
    )


def _sim_waypoints(ctx: _Context, ps: PlannedSegment, state: State, t0: float) -> SegmentOutput:
    seg = ctx.spec.segments[ps.index]
    run = _guided(ctx, ps, state, t0, ps.data["points"], seg.speed_m_s, seg.lookahead_m, seg.ilos_gain_per_s, seg.acceptance_radius_m)
    return _monitor_posthoc(ctx, _from_guided(ctx, run, ps.path_ned))


SURVEY_HEAD_PITCH_DEG = 60.0
"""Joint 1 pitch of the seabed-survey shape: the head looks 60 deg below the level body."""


def survey_shape(robot: RobotModel) -> np.ndarray:
    """(n_joints,) rad: straight body, head pitched down by joint 1 (camera 30 deg off nadir)."""
    q = np.asarray(robot.straight(), float).copy()
    q[0] = math.radians(SURVEY_HEAD_PITCH_DEG)
    return q


def _sim_lawnmower(ctx: _Context, ps: PlannedSegment, state: State, t0: float) -> SegmentOutput:
    """A seabed survey: the camera follows the lawnmower lines at the altitude, looking down
    from the pitched head (``survey_shape`` unless the mission gives a shape), while the pose
    PID holds link 3 level along the lines (a head-down robot cannot be steered by its head's
    attitude, which LOS guidance would do)."""
    from seasnake.guidance.trajectory import BodyTrack, PolylineTrajectory
    from seasnake.sim.inspection import InspectionSettings, run_inspection
    from seasnake.sim.pipeline import DOWN
    from seasnake.world.coverage import CoverageMap

    seg = ctx.spec.segments[ps.index]
    shape = survey_shape(ctx.robot) if ctx.spec.body_shape == "straight" else ctx.shape_at(t0)
    data = ctx.robot.model.createData()
    pin.framesForwardKinematics(ctx.robot.model, data, ctx.robot.configuration(q_joints=shape))
    X_FC = data.oMf[ctx.robot.link_frame_ids[2]].actInv(data.oMf[ctx.robot.camera_frame_id])
    track = BodyTrack(PolylineTrajectory(ps.data["points"], seg.speed_m_s, ps.name), X_FC.translation.copy())
    camera = _camera(ctx.spec)
    settings = InspectionSettings(
        shape, axis_ref=lambda t: DOWN, camera=camera, seed=ctx.seed(ps.index), current=ctx.current,
        attitude_ref=track.attitude, track_control_link=True, monitor_period_s=ctx.settings.monitor_period_s,
    )
    mesh = ctx.world.mesh
    cmap = CoverageMap(mesh, ps.data["target"], camera, caster=ctx.world.caster())
    run = run_inspection(
        ctx.plant, track, settings, ctx.world.caster(), ctx.world.collider(ctx.robot), cmap,
        progress=ctx.pattern_clock, guard=ctx.guard,
    )
    # cross-track: the camera's horizontal distance from its line
    ct = _horizontal_error_at_rows(ctx, run.q, ctx.robot.camera_frame_id, ps.data["points"])
    out = _from_inspection(ctx, run, ps, None, cross_track=ct)
    if len(run.t):
        out.events[:0] = _start_warning(state, run.q[0], ps.name)
    return out


def _sim_transit(ctx: _Context, ps: PlannedSegment, state: State, t0: float) -> SegmentOutput:
    from seasnake.world.planning import plan_transit
    from seasnake.sim.transit import thin_path

    seg = ctx.spec.segments[ps.index]
    R = pin.Quaternion(state.q[6], state.q[3], state.q[4], state.q[5]).toRotationMatrix()
    x = R[:, 0]
    start = np.array([*state.q[:3], math.atan2(x[1], x[0]), -math.asin(np.clip(x[2], -1, 1))])
    lo, hi = ctx.world.mesh.bounds
    pad = 10.0
    bmin = np.minimum(lo - pad, np.minimum(start[:3], ps.data["goal"][:3]) - pad)
    bmax = np.maximum(hi + pad, np.maximum(start[:3], ps.data["goal"][:3]) + pad)
    bmin[2] = max(bmin[2], 0.0)
    col = ctx.world.collider(ctx.robot)
    plan = plan_transit(
        start, ps.data["goal"], lambda q: col.is_valid(q, seg.margin_m), bmin, bmax,
        robot=ctx.robot, time_limit_s=seg.time_limit_s, seed=ctx.seed(ps.index),
    )
    wps = thin_path(plan.poses[:, :3], 2.0)
    if len(wps) < 2:
        wps = np.vstack([start[:3], ps.data["goal"][:3]])
    run = _guided(ctx, ps, state, t0, wps, seg.speed_m_s, 3.0, 0.05, 1.5)
    out = _monitor_posthoc(ctx, _from_guided(ctx, run, wps))
    out.events.insert(0, ("info", f"OMPL transit path {plan.length_m:.1f} m planned in {plan.planning_time_s:.2f} s, flown through {len(wps)} waypoints"))
    return out


def _from_inspection(ctx: _Context, run, ps: PlannedSegment, standoff: float | None, cross_track=None) -> SegmentOutput:
    n = len(run.t)
    out = SegmentOutput(
        t=run.t, q=run.q, zeta=run.zeta, nu_cmd=run.nu_cmd, thrust_cmd=run.thrust_cmd, thrust=run.thrust,
        alloc_error=run.alloc_error, cross_track=_nan(n) if cross_track is None else cross_track, vertical_track=_nan(n),
        t_mon=run.t_monitor, clearance=run.clearance_m, coverage=run.coverage,
        standoff_error=(run.standoff_true_m - standoff) if standoff is not None else _nan(len(run.t_monitor)),
        stop_reason=run.stop_reason, end_state=_end_state(ctx.plant, run.t, run.q, run.zeta), path_ned=ps.path_ned,
    )
    face = np.full(len(ctx.world.mesh.faces), np.nan)
    face[ps.data["target"]] = run.face_seen
    out.face_seen = face
    if len(run.coverage):
        out.figures["coverage"] = float(run.coverage[-1])
    return out


def _start_warning(state: State, q_start: np.ndarray, name: str) -> list:
    d = float(np.linalg.norm(state.q[:3] - q_start[:3]))
    if d > 1.0:
        return [("warning", f"starts on its pattern, {d:.1f} m from where the robot was: add a transit before it to fly there")]
    return []


def _sim_wall(ctx: _Context, ps: PlannedSegment, state: State, t0: float) -> SegmentOutput:
    from seasnake.guidance.camera import CameraPoseSolver
    from seasnake.guidance.trajectory import PolylineTrajectory
    from seasnake.guidance.wall_follow import WallFollowParams
    from seasnake.sim.inspection import InspectionSettings, run_inspection
    from seasnake.world.coverage import CoverageMap
    from seasnake.world.sensors import RangeFanParams

    seg = ctx.spec.segments[ps.index]
    camera = _camera(ctx.spec)
    inward = ps.data["inward"]
    fan = RangeFanParams() if ctx.spec.sensor_noise else RangeFanParams(range_noise_std_m=0.0)
    settings = InspectionSettings(
        ctx.shape_at(t0), axis_ref=lambda t: inward, wall=WallFollowParams(standoff_m=seg.standoff_m),
        camera=camera, range_fan=fan, current=ctx.current, seed=ctx.seed(ps.index),
        monitor_period_s=ctx.settings.monitor_period_s, aim_solver=CameraPoseSolver(ctx.robot),
    )
    caster = ctx.world.caster()
    cmap = CoverageMap(ctx.world.mesh, ps.data["target"], camera, caster=caster)
    run = run_inspection(
        ctx.plant, PolylineTrajectory(ps.data["points"], seg.speed_m_s, ps.name), settings, caster,
        ctx.world.collider(ctx.robot), cmap, progress=ctx.pattern_clock, guard=ctx.guard,
    )
    out = _from_inspection(ctx, run, ps, seg.standoff_m)
    if len(run.t):
        out.events[:0] = _start_warning(state, run.q[0], ps.name)
        err = run.standoff_true_m - seg.standoff_m
        out.figures.update(standoff_rms_m=float(np.sqrt(np.nanmean(err**2))), standoff_max_m=float(np.nanmax(np.abs(err))))
    return out


def _sim_pipeline(ctx: _Context, ps: PlannedSegment, state: State, t0: float) -> SegmentOutput:
    from seasnake.sim.inspection import InspectionSettings, run_inspection
    from seasnake.sim.pipeline import DOWN, _figures, camera_geometry
    from seasnake.world.coverage import CoverageMap

    seg = ctx.spec.segments[ps.index]
    ref = ps.data["ref"]
    if not seg.two_passes:
        ref = _OnePass(ref)
    camera = _camera(ctx.spec)
    caster = ctx.world.caster()
    settings = InspectionSettings(
        # governor at 0.5 rather than the wall's 0.7: the feed-forward does not know the current,
        # and with 0.7 a 0.05 m/s cross current saturates the thrusters on the way back (lateral
        # RMS 0.12 m, peak 0.78 m, measured) where 0.5 leaves the headroom to hold 0.03 m RMS
        ps.data["shape"], axis_ref=lambda t: DOWN, camera=camera, seed=ctx.seed(ps.index), current=ctx.current,
        governor_margin=0.5, attitude_ref=ref.attitude, track_control_link=True,
        monitor_period_s=ctx.settings.monitor_period_s,
    )
    cmap = CoverageMap(ctx.world.mesh, ps.data["target"], camera, caster=caster)
    run = run_inspection(
        ctx.plant, ref, settings, caster, ctx.world.collider(ctx.robot), cmap, progress=ctx.pattern_clock, guard=ctx.guard
    )
    # cross-track: link 3's horizontal offset from the pipe axis (the lateral error), while it
    # is over the pipe (its foot strictly inside the centreline); NaN in the overrun and turn
    lat = _horizontal_error_at_rows(ctx, run.q, ctx.robot.link_frame_ids[2], ps.data["centre"], inside_only=True)
    out = _from_inspection(ctx, run, ps, None, cross_track=lat)
    if len(run.t):
        out.events[:0] = _start_warning(state, run.q[0], ps.name)
        if run.stop_reason is None:
            f = _figures(ctx.robot, run, ps.data["centre"], camera_geometry(ctx.robot, ps.data["shape"]), 0.5, 0.0)
            out.figures.update(
                lateral_rms_m=f.lateral_rms_m, lateral_max_m=f.lateral_max_m, coverage_pass1=f.coverage_pass1,
                mean_speed_m_s=f.mean_speed_m_s,
            )
    return out


@dataclass(frozen=True)
class _OnePass:
    """The first pass of a UTurnReference only (``two_passes: false``)."""

    ref: Any

    @property
    def duration_s(self) -> float:
        return self.ref.pass_s

    def at(self, t):
        return self.ref.at(min(t, self.ref.pass_s))

    def attitude(self, t):
        return self.ref.attitude(min(t, self.ref.pass_s - 1e-9))


SIMULATORS: dict[str, Callable] = {
    "joystick": _sim_joystick, "waypoints": _sim_waypoints, "lawnmower": _sim_lawnmower,
    "transit": _sim_transit, "wall_mapping": _sim_wall, "pipeline": _sim_pipeline,
}


# --------------------------------------------------------------------------------------------
# the run


@dataclass(frozen=True, eq=False)
class RunResult:
    recording: Recording
    status: str  # completed | failed | cancelled
    reason: str | None
    last_good_time_s: float
    summary: dict
    plan: MissionPlan | None
    face_seen: np.ndarray | None  # (F,) per-face seen fraction of the targets, NaN elsewhere

    @property
    def ok(self) -> bool:
        return self.status == "completed"


def _current(spec: MissionSpec) -> CurrentParams | None:
    c = spec.current
    if c.speed_m_s == 0.0 and c.std_m_s == 0.0:
        return None
    return CurrentParams(
        mean_speed_m_s=c.speed_m_s, std_m_s=c.std_m_s, time_constant_s=c.time_constant_s,
        beta_rad=math.radians(c.direction_horizontal_deg), alpha_rad=math.radians(c.direction_vertical_deg),
        max_speed_m_s=max(2.0, c.speed_m_s + 5 * c.std_m_s),
    )


def _shape_schedule(spec: MissionSpec, robot: RobotModel) -> Callable[[float], np.ndarray]:
    base = _shape(robot, spec.body_shape)
    changes = sorted(((c.time_s, _shape(robot, c.shape)) for c in spec.joint_schedule), key=lambda x: x[0])
    times = np.array([t for t, _ in changes])

    def at(t: float) -> np.ndarray:
        k = int(np.searchsorted(times, t, side="right")) - 1
        return base if k < 0 else changes[k][1]

    return at


def load_robot_for(spec: MissionSpec, base_dir: Path | None = None) -> RobotModel:
    """The mission's robot as the CLI resolves it (``mission.resolve.FileResolver``: the
    bundled EELY500 by default, a bundled robot's name, or a robot file relative to
    ``base_dir``) with the mission's damping profile, when it names one, in place of the
    robot file's."""
    from seasnake.mission.resolve import FileResolver

    return FileResolver(base_dir).robot(spec)


def run_mission(
    spec: MissionSpec,
    *,
    world: World | None = None,
    base_dir: Path | None = None,
    robot: RobotModel | None = None,
    resolver=None,
    progress: Callable[[Progress], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    settings: RunnerSettings = RunnerSettings(),
) -> RunResult:
    """Plan and simulate ``spec``. world, robot: the terrain and the robot model; when one is
    not given, ``resolver`` (a ``mission.resolve.Resolver``, chosen by the caller: the CLI's
    files or the server's store) makes it from ``spec``; without one, the CLI's
    ``FileResolver(base_dir)`` (files relative to ``base_dir``). progress: called about every
    0.5 s of simulated time.
    cancel: polled as often; True stops the run (status "cancelled", the data kept).
    Planning errors (GuidanceError, MissionRunError, TerrainError) are raised before any
    simulation; errors during the simulation end the run as "failed" with the reason."""
    wall0 = time.perf_counter()
    if (robot is None or world is None) and resolver is None:
        from seasnake.mission.resolve import FileResolver

        resolver = FileResolver(base_dir)
    robot = resolver.robot(spec) if robot is None else robot
    world = resolver.world(spec) if world is None else world
    plan = plan_mission(spec, world, robot, settings=settings)
    total = max(plan.duration_s, 1e-6)
    plant = Plant.create(robot, tuple(spec.failed_thrusters))
    seg_now = {"k": 0, "t0": 0.0, "done_nominal": 0.0}

    def poll(t_seg: float) -> bool:
        if progress is not None:
            k = seg_now["k"]
            nominal = plan.segments[k].duration_s
            # inspection loops report their pattern clock (slowed by the governor): closer to
            # the share of the pattern done than the simulated time
            t_done = seg_now.get("t_ref", t_seg)
            frac = min(0.99, (seg_now["done_nominal"] + min(t_done, nominal)) / total)
            el = time.perf_counter() - wall0
            eta = el * (1.0 - frac) / frac if frac > 0.01 else None
            progress(Progress(frac, seg_now["t0"] + t_seg, eta, k, len(plan.segments)))
        return bool(cancel()) if cancel is not None else False

    guard = LoopGuard(poll=poll, every_s=settings.monitor_period_s, max_speed_m_s=settings.divergence_speed_m_s)
    ctx = _Context(spec, robot, plant, world, _current(spec), settings, guard, _shape_schedule(spec, robot),
                   lambda t_ref: seg_now.__setitem__("t_ref", t_ref))
    pose = spec.start
    q0 = robot.configuration(pose.position_ned_m, _quat_wxyz(pose), ctx.shape_at(0.0))
    state = plant.initial_state(q0)
    outputs: list[tuple[PlannedSegment, float, SegmentOutput]] = []
    status, reason = "completed", None
    t0 = 0.0
    for ps in plan.segments:
        seg_now.update(k=ps.index, t0=t0)
        seg_now.pop("t_ref", None)
        try:
            out = SIMULATORS[ps.kind](ctx, ps, state, t0)
        except (SeasnakeError, *STEP_FAILURES) as exc:
            status, reason = "failed", f"{ps.name}: {exc}"
            break
        outputs.append((ps, t0, out))
        if out.stop_reason is not None:
            status = "cancelled" if out.stop_reason == "cancelled" else "failed"
            reason = out.stop_reason if status == "cancelled" else f"{ps.name}: {out.stop_reason}"
            break
        if out.end_state is not None:
            state = out.end_state
            t0 += float(out.t[-1]) + plant.dt
        seg_now["done_nominal"] += ps.duration_s
    rec, face_seen = _assemble(ctx, plan, outputs, status, reason, time.perf_counter() - wall0)
    if progress is not None and status == "completed":
        progress(Progress(1.0, float(rec.t[-1]) if len(rec) else 0.0, 0.0, len(plan.segments) - 1, len(plan.segments)))
    return RunResult(rec, status, reason, rec.meta["last_good_time_s"], dict(rec.summary), plan, face_seen)


# --------------------------------------------------------------------------------------------
# recording and summary


def _hold(t_mon: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Sample-and-hold of monitor samples onto times t (NaN before the first)."""
    if len(t_mon) == 0:
        return np.full(len(t), np.nan)
    k = np.searchsorted(t_mon, t + 1e-9, side="right") - 1
    out = np.where(k >= 0, values[np.clip(k, 0, None)], np.nan)
    return out


def _episodes(t: np.ndarray, flag: np.ndarray, value: np.ndarray, merge_s: float) -> list[tuple[float, float, float]]:
    """[(start, end, max value)] of the runs of True in ``flag`` at times t, runs less than
    ``merge_s`` apart merged into one (a controller riding its limits gives one event, not
    hundreds)."""
    out: list[list[float]] = []
    j = 0
    n = len(flag)
    while j < n:
        if not flag[j]:
            j += 1
            continue
        k = j
        while k + 1 < n and flag[k + 1]:
            k += 1
        peak = float(np.max(value[j : k + 1]))
        if out and t[j] - out[-1][1] < merge_s:
            out[-1][1], out[-1][2] = float(t[k]), max(out[-1][2], peak)
        else:
            out.append([float(t[j]), float(t[k]), peak])
        j = k + 1
    return [tuple(e) for e in out]


def _assemble(ctx: _Context, plan: MissionPlan, outputs, status, reason, wall_s) -> tuple[Recording, np.ndarray | None]:
    dt = ctx.plant.dt
    every = max(1, int(round(ctx.settings.record_period_s / dt)))
    cols: dict[str, list] = {c.name: [] for c in COLUMNS}
    events: list[Event] = []
    face_seen = None
    for ps, t0, out in outputs:
        events.append(Event(t0, "segment_start", f"{ps.name} starts", ps.index))
        for k, msg in plan.warnings:
            if k == ps.index:
                events.append(Event(t0, "warning", f"{ps.name}: {msg}", ps.index))
        for kind, msg in out.events:
            events.append(Event(t0, kind, f"{ps.name}: {msg}", ps.index))
        if len(out.t) == 0:
            continue
        idx = record_rows(len(out.t), dt, ctx.settings)
        t = out.t[idx]
        q = out.q[idx]
        cols["t"].append(t0 + t)
        cols["segment"].append(np.full(len(idx), float(ps.index)))
        cols["p_n"].append(q[:, :3])
        cols["quat_nb"].append(q[:, [6, 3, 4, 5]])
        cols["q_joints"].append(q[:, 7:])
        cols["nu_lin"].append(out.zeta[idx, :3])
        cols["nu_ang"].append(out.zeta[idx, 3:6])
        cols["q_joints_dot"].append(out.zeta[idx, 6:])
        cols["nu_cmd_lin"].append(out.nu_cmd[idx, :3])
        cols["nu_cmd_ang"].append(out.nu_cmd[idx, 3:6])
        cols["thrust_cmd"].append(out.thrust_cmd[idx])
        cols["thrust"].append(out.thrust[idx])
        cols["alloc_error_force"].append(out.alloc_error[idx, :3])
        cols["alloc_error_moment"].append(out.alloc_error[idx, 3:])
        cols["cross_track"].append(out.cross_track[idx])
        cols["vertical_track"].append(out.vertical_track[idx])
        cols["standoff_error"].append(_hold(out.t_mon, out.standoff_error, t))
        cols["clearance"].append(_hold(out.t_mon, out.clearance, t))
        cols["coverage"].append(_hold(out.t_mon, out.coverage, t))
        # events from the series: collisions and saturation (starts of runs of True)
        for kind, flag, what in (
            ("collision", out.clearance < 0.0, "collision with the terrain"),
        ):
            for j in np.flatnonzero(np.diff(np.concatenate([[False], flag])) == 1):
                events.append(Event(float(t0 + out.t_mon[j]), kind, f"{ps.name}: {what} (clearance {out.clearance[j]:.2f} m)", ps.index))
        tb = ctx.plant.thrusters
        cmd = out.thrust_cmd[idx]
        share = ((cmd >= 0.99 * tb.max_thrust_n) | (cmd <= 0.99 * tb.min_thrust_n))[:, tb.alive].mean(axis=1)
        for a, b, peak in _episodes(t, share >= ctx.settings.saturation_share, share, ctx.settings.saturation_merge_s):
            events.append(Event(float(t0 + a), "saturation", f"{ps.name}: up to {peak:.0%} of the live thrusters at their limit for {b - a:.1f} s", ps.index))
        if out.face_seen is not None:
            face_seen = out.face_seen if face_seen is None else np.fmax(face_seen, out.face_seen)
        events.append(Event(float(t0 + out.t[-1]), "segment_end", f"{ps.name} ends", ps.index))
    data = {}
    for c in COLUMNS:
        parts = cols[c.name]
        if parts:
            data[c.name] = np.concatenate(parts).astype(float)
        else:
            data[c.name] = np.zeros((0,) if not c.components else (0, c.width))
    if status != "completed":
        events.append(Event(float(data["t"][-1]) if len(data["t"]) else 0.0, "cancelled" if status == "cancelled" else "failed", reason or status))
    budget = _energy_budget(ctx, data["t"], data["thrust"])
    battery = battery_warning(budget, ctx.robot.spec.power)
    if battery is not None:
        events.append(Event(budget.battery_empty_s, "warning", battery))
    events.sort(key=lambda e: (e.t_s, e.kind != "segment_start"))
    last_good = float(data["t"][-1]) if len(data["t"]) else 0.0
    spec = ctx.spec
    meta = {
        "mission": spec.name, "seed": spec.seed, "status": status, "reason": reason, "last_good_time_s": last_good,
        "robot": ctx.robot.spec.name if hasattr(ctx.robot.spec, "name") else "EELY500",
        "terrain": ctx.world.label or spec.terrain, "failed_thrusters": list(spec.failed_thrusters),
        "control_period_s": dt, "record_period_s": every * dt,
        "segments": [{"index": ps.index, "type": ps.kind, "name": ps.name, "planned_duration_s": ps.duration_s} for ps in plan.segments],
        "paths_ned": [None if out.path_ned is None else np.asarray(out.path_ned).tolist() for _, _, out in outputs],
    }
    rec = Recording(data, COLUMNS, tuple(events), meta, {})
    summary = summarise(rec, outputs, ctx, status, reason, wall_s, budget)
    return Recording(data, COLUMNS, tuple(events), meta, summary), face_seen


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else None


def _max_abs(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if len(x) else None


def _energy_budget(ctx: _Context, t: np.ndarray, thrust: np.ndarray) -> EnergyBudget:
    """The power model of the robot file over the recorded rows (seasnake.mission.power)."""
    return energy_budget(t, thrust, ctx.robot.spec.power, ctx.robot.spec.environment.water_density_kg_m3)


def summarise(
    rec: Recording, outputs, ctx: _Context, status: str, reason: str | None, wall_s: float, budget: EnergyBudget | None = None
) -> dict:
    """The run's figures (SI units in the key names). Energy (seasnake.mission.power, over the
    recorded rows): energy_J is the ideal actuator-disk (propulsive) energy, a lower bound;
    electrical_energy_J adds the thruster efficiency and the hotel load of the robot file, whose
    figures are listed in power_assumptions. budget: that model's result when already computed."""
    t = rec.t
    p = rec["p_n"]
    dt_rec = np.diff(t) if len(t) > 1 else np.zeros(0)
    thrust = rec["thrust"]
    if budget is None:
        budget = _energy_budget(ctx, t, thrust)
    # trapezoidal integrals over the recorded rows (segment joins included)
    imp = np.abs(thrust).sum(axis=1)
    impulse = float(np.sum(0.5 * (imp[1:] + imp[:-1]) * dt_rec)) if len(t) > 1 else 0.0
    clear = rec["clearance"]
    collisions = sum(1 for e in rec.events if e.kind == "collision")
    segs = []
    for ps, t0, out in outputs:
        s = {"index": ps.index, "type": ps.kind, "duration_s": float(out.t[-1]) if len(out.t) else 0.0}
        s.update(out.figures)
        if np.any(np.isfinite(out.cross_track)):
            s["cross_track_rms_m"], s["cross_track_max_m"] = _rms(out.cross_track), _max_abs(out.cross_track)
        if len(out.clearance):
            s["min_clearance_m"] = float(np.nanmin(out.clearance))
        segs.append(s)
    cov = [s["coverage"] for s in segs if "coverage" in s]
    standoff = np.concatenate([out.standoff_error for _, _, out in outputs]) if outputs else np.zeros(0)
    warnings = [e.message for e in rec.events if e.kind == "warning"]
    sim_s = float(t[-1]) if len(t) else 0.0
    return {
        "mission": ctx.spec.name,
        "status": status,
        "reason": reason,
        "duration_s": sim_s,
        "distance_m": float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0,
        "energy_J": budget.propulsive_energy_j,  # ideal propulsive (actuator-disk) energy
        "propulsive_power_mean_W": budget.propulsive_power_mean_w,
        "electrical_energy_J": budget.electrical_energy_j,  # propulsive / efficiency + hotel
        "electrical_power_mean_W": budget.electrical_power_mean_w,
        "hotel_energy_J": budget.hotel_energy_j,
        "power_assumptions": power_assumptions(ctx.robot.spec.power, ctx.robot.spec.environment.water_density_kg_m3),
        "thrust_impulse_Ns": impulse,
        "coverage": float(min(cov)) if cov else None,  # the lowest of the segments' target coverages
        "min_clearance_m": float(np.nanmin(clear)) if np.any(np.isfinite(clear)) else None,
        "cross_track_rms_m": _rms(rec["cross_track"]),
        "cross_track_max_m": _max_abs(rec["cross_track"]),
        "standoff_rms_m": _rms(standoff),
        "standoff_max_m": _max_abs(standoff),
        "collisions": collisions,
        "saturation_events": sum(1 for e in rec.events if e.kind == "saturation"),
        "warnings": warnings,
        "segments": segs,
        "wall_time_s": wall_s,
        "real_time_factor": sim_s / wall_s if wall_s > 0 else None,
    }
