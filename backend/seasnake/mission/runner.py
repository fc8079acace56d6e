"""The mission runner: MissionSpec -> plan -> flight -> Recording (+ summary), in three parts.

``run_mission(spec, ...)`` plans every segment first (``mission.plan``: patterns, tracks,
waypoint checks, OMPL transits; bad values are rejected before any simulation, naming the
segment and the value), flies the plan (``mission.fly``: the closed loops of
``seasnake.sim``, with clearance and coverage monitored), and assembles what was flown once
(``mission.assemble``: the Recording, its events and ``mission.summary``'s figures). It returns
a ``RunResult`` holding the Recording whether the run completed, was cancelled or failed.
``mission.execute.execute_run`` adds the run's files; the CLI and the server's worker use it.

Determinism: all randomness (current, sensor noise, planner) comes from the mission seed
(segment k uses seed + k), so a mission and seed give identical recordings.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from seasnake.mission.assemble import assemble
from seasnake.mission.fly import FlightContext, MissionClock, fly
from seasnake.mission.plan import MissionPlan, plan_mission, shape_angles
from seasnake.mission.recording import Recording
from seasnake.mission.settings import RunnerSettings
from seasnake.mission.spec import MissionSpec
from seasnake.mission.status import RunStatus
from seasnake.mission.world import World
from seasnake.physics.current import CurrentParams
from seasnake.physics.simulator import Plant
from seasnake.robot.model import RobotModel
from seasnake.robot.quaternion import wxyz_from_rpy
from seasnake.sim.engine import ShapeSchedule
from seasnake.sim.guard import LoopGuard


@dataclass(frozen=True)
class Progress:
    fraction: float  # 0..1 of the planned mission time
    sim_time_s: float
    eta_s: float | None  # wall-clock seconds left, None before it can be estimated
    segment: int
    n_segments: int


@dataclass(frozen=True, eq=False)
class RunResult:
    recording: Recording
    status: RunStatus  # completed | failed | cancelled
    reason: str | None
    last_good_time_s: float
    summary: dict
    plan: MissionPlan | None
    face_seen: np.ndarray | None  # (F,) per-face seen fraction of the targets, NaN elsewhere

    @property
    def ok(self) -> bool:
        return self.status == RunStatus.COMPLETED


def current_of(spec: MissionSpec) -> CurrentParams | None:
    c = spec.current
    if c.speed_m_s == 0.0 and c.std_m_s == 0.0:
        return None
    return CurrentParams(
        mean_speed_m_s=c.speed_m_s, std_m_s=c.std_m_s, time_constant_s=c.time_constant_s,
        beta_rad=math.radians(c.direction_horizontal_deg), alpha_rad=math.radians(c.direction_vertical_deg),
        max_speed_m_s=max(2.0, c.speed_m_s + 5 * c.std_m_s),
    )


def shape_schedule(spec: MissionSpec, robot: RobotModel) -> ShapeSchedule:
    """Mission time -> (n_joints,) rad; a table the engine's compiled loop reads (a plain
    callable would return to Python at every step)."""
    changes = [(c.time_s, shape_angles(robot, c.shape)) for c in spec.joint_schedule]
    return ShapeSchedule.from_changes(shape_angles(robot, spec.body_shape), changes)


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
    """Plan, fly and assemble ``spec``. world, robot: the terrain and the robot model; when one
    is not given, ``resolver`` (a ``mission.resolve.Resolver``, chosen by the caller: the CLI's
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
    clock = MissionClock()

    def poll(t_seg: float) -> bool:
        if progress is not None:
            nominal = plan.segments[clock.k].duration_s
            # inspection loops report their pattern clock (slowed by the governor): closer to
            # the share of the pattern done than the simulated time
            t_done = t_seg if clock.t_ref_s is None else clock.t_ref_s
            frac = min(0.99, (clock.done_nominal_s + min(t_done, nominal)) / total)
            el = time.perf_counter() - wall0
            eta = el * (1.0 - frac) / frac if frac > 0.01 else None
            progress(Progress(frac, clock.t0_s + t_seg, eta, clock.k, len(plan.segments)))
        return bool(cancel()) if cancel is not None else False

    guard = LoopGuard(poll=poll, every_s=settings.monitor_period_s, max_speed_m_s=settings.divergence_speed_m_s)
    shape_at = shape_schedule(spec, robot)
    ctx = FlightContext(spec, robot, plant, world, current_of(spec), settings, guard, shape_at, clock)
    pose = spec.start
    quat = wxyz_from_rpy(math.radians(pose.roll_deg), math.radians(pose.pitch_deg), math.radians(pose.yaw_deg))
    state = plant.initial_state(robot.configuration(pose.position_ned_m, quat, shape_at(0.0)))
    flight = fly(plan, ctx, state)
    rec, face_seen = assemble(ctx, plan, flight, time.perf_counter() - wall0)
    if progress is not None and flight.status == RunStatus.COMPLETED:
        progress(Progress(1.0, float(rec.t[-1]) if len(rec) else 0.0, 0.0, len(plan.segments) - 1, len(plan.segments)))
    return RunResult(rec, flight.status, flight.reason, rec.meta["last_good_time_s"], dict(rec.summary), plan, face_seen)
