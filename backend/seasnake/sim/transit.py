"""A transit segment: plan a collision-free path with OMPL (``world.planning``, through the
collider's ``is_valid`` only), then fly it with LOS guidance and the full dynamics, and
measure the clearance actually kept (issue guidance: "transit segments use the OMPL
planner")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seasnake.guidance.los import LOSParams, WaypointPath
from seasnake.physics.simulator import Plant
from seasnake.sim.guided import GuidedRun, GuidedSettings, run_waypoints
from seasnake.sim.monitors import ClearanceMonitor
from seasnake.world.collision import TerrainCollider
from seasnake.world.planning import TransitPath, plan_transit


TRANSIT_LOS = LOSParams(lookahead_m=3.0, cruise_speed_m_s=0.3, sigma_per_s=0.05, acceptance_radius_m=1.5)
"""LOS guidance of a transit (the mission runner replaces the cruise speed by the segment's)."""

WAYPOINT_SPACING_M = 2.0
"""Arc length between the planned points kept as LOS waypoints, m."""


@dataclass(frozen=True)
class TransitRun:
    plan: TransitPath
    waypoints: np.ndarray  # (K, 3) NED m, the planned head path thinned for LOS
    run: GuidedRun
    min_clearance_m: float  # over the flown trajectory (sampled every 0.5 s)
    collided: bool


def thin_path(points: np.ndarray, spacing_m: float) -> np.ndarray:
    """(K, 3): the planned points kept every ``spacing_m`` of arc length, ends included."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    keep = [0]
    for i in range(1, len(points) - 1):
        if s[i] - s[keep[-1]] >= spacing_m:
            keep.append(i)
    keep.append(len(points) - 1)
    out = points[keep]
    # drop a last point closer than half the spacing to its predecessor (a degenerate leg)
    if len(out) > 2 and np.linalg.norm(out[-1] - out[-2]) < 0.5 * spacing_m:
        out = np.delete(out, -2, axis=0)
    return out


def run_transit(
    plant: Plant,
    collider: TerrainCollider,
    start: np.ndarray,
    goal: np.ndarray,
    bounds_min: np.ndarray,
    bounds_max: np.ndarray,
    *,
    margin_m: float = 1.0,
    los: LOSParams = TRANSIT_LOS,
    waypoint_spacing_m: float = WAYPOINT_SPACING_M,
    seed: int = 0,
    time_limit_s: float = 5.0,
    max_duration_s: float = 600.0,
) -> TransitRun:
    """start, goal: (5,) head poses [n, e, d, yaw, pitch]; the robot flies in straight shape.
    The planning margin must cover the tracking error of the guided robot."""
    robot = plant.robot
    plan = plan_transit(
        start, goal, lambda q: collider.is_valid(q, margin_m), bounds_min, bounds_max,
        robot=robot, time_limit_s=time_limit_s, seed=seed,
    )
    wps = thin_path(plan.poses[:, :3], waypoint_spacing_m)
    path = WaypointPath(wps, segment="transit")
    q0 = robot.configuration(plan.poses[0, :3], plan.poses[0, 3:], robot.straight())
    settings = GuidedSettings(robot.straight(), los, seed=seed)
    run = run_waypoints(plant, path, max_duration_s, settings, q0, monitors=(ClearanceMonitor(collider, 0.5),))
    clearance = run.monitors["clearance"].values
    return TransitRun(plan, wps, run, float(clearance[:, 0].min()), bool(clearance[:, 1].any()))
