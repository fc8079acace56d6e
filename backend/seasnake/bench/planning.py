"""Planning figures: OMPL transit planning time around a box (``box_scene``, also the scene of
the planner's tests)."""

from __future__ import annotations

import numpy as np
import trimesh

from seasnake.robot import RobotModel, build_model, eely500
from seasnake.robot.quaternion import head_wxyz, matrix_from_wxyz
from seasnake.world.planning import plan_transit


def box_scene():
    """The bench and test scene: a 2 m x 8 m x 8 m box (north x east x down) centred at the
    origin, a start with the head 9 m south of it and a goal 16 m north (tail clear of the box),
    both heading north, so the straight line runs through the box.

    Returns (mesh, start (5,), goal (5,), bounds_min (3,), bounds_max (3,)).
    """
    mesh = trimesh.creation.box(extents=[2.0, 8.0, 8.0])
    start = np.array([-9.0, 0.0, 0.0, 0.0, 0.0])
    goal = np.array([16.0, 0.0, 0.0, 0.0, 0.0])
    return mesh, start, goal, np.array([-18.0, -12.0, -12.0]), np.array([20.0, 12.0, 12.0])


def _box_predicate(robot: RobotModel, mesh, margin_m: float, radius_m: float = 0.25, spacing_m: float = 0.02):
    """Stand-in predicate for the bench (no collision library): the straight robot as one
    capsule of ``radius_m`` on its axis from nose to tail, sampled every ``spacing_m``, against
    the axis-aligned bounding box of ``mesh``; conservative by ``spacing_m / 2``."""
    lo, hi = mesh.bounds
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    nose = 0.5 * robot.spec.geometry.link_lengths_m[0]
    s = np.linspace(nose - robot.spec.geometry.total_length_m, nose,
                    int(np.ceil(robot.spec.geometry.total_length_m / spacing_m)) + 1)
    need = margin_m + radius_m + 0.5 * spacing_m

    def is_valid(q: np.ndarray) -> bool:
        axis = matrix_from_wxyz(head_wxyz(q))[:, 0]  # body x in NED
        points = q[:3] + s[:, None] * axis
        outside = np.maximum(np.abs(points - centre) - half, 0.0)
        return bool(np.min(np.einsum("ij,ij->i", outside, outside)) >= need * need)

    return is_valid


def bench(runs: int = 10, margin_m: float = 0.3, make_is_valid=None) -> dict[str, float]:
    """Median planning time (ms) of the box transit (``box_scene``) over ``runs`` seeds.

    make_is_valid(robot, mesh, margin_m) -> predicate; default: the numpy stand-in
    ``_box_predicate`` (this module does not import the collision library). Pass e.g.
    ``lambda rm, mesh, m: (lambda q, c=TerrainCollider(rm, mesh): c.is_valid(q, m))`` to time
    the planner with ``world.collision``.
    """
    robot = build_model(eely500())
    mesh, start, goal, lo, hi = box_scene()
    make_is_valid = _box_predicate if make_is_valid is None else make_is_valid
    is_valid = make_is_valid(robot, mesh, margin_m)
    times, lengths, counts = [], [], []
    for seed in range(runs):
        path = plan_transit(start, goal, is_valid, lo, hi, seed=seed)
        times.append(path.planning_time_s)
        lengths.append(path.length_m)
        counts.append(len(path.poses))
    return {
        "transit_box_planning_median_ms": float(np.median(times) * 1e3),
        "transit_box_planning_max_ms": float(np.max(times) * 1e3),
        "transit_box_length_median_m": float(np.median(lengths)),
        "transit_box_poses_median": float(np.median(counts)),
        "runs": float(runs),
    }
