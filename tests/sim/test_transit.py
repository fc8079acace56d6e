"""Transit segment: OMPL plans around an obstacle the straight line hits; the guided robot
(full dynamics) flies the plan to the goal without touching the obstacle."""

import numpy as np
import pytest

from seasnake.physics.simulator import Plant
from seasnake.sim.transit import run_transit, thin_path
from seasnake.world.collision import TerrainCollider
from seasnake.bench.planning import box_scene
from seasnake.world.planning import pose_to_configuration


@pytest.fixture(scope="module")
def transit(robot):
    mesh, start, goal, lo, hi = box_scene()
    collider = TerrainCollider(robot, mesh)
    line = [start + t * (goal - start) for t in np.linspace(0, 1, 101)]
    assert not all(collider.is_valid(pose_to_configuration(robot, p)) for p in line)
    return run_transit(Plant.create(robot), collider, start, goal, lo, hi, margin_m=1.0, seed=2), goal


def test_transit_reaches_the_goal_without_collision(transit):
    result, goal = transit
    assert result.run.finished
    assert np.linalg.norm(result.run.p_n[-1] - goal[:3]) < 2.0  # inside the last acceptance radius
    assert not result.collided
    assert result.min_clearance_m > 0.2


def test_thin_path_keeps_ends_and_spacing():
    pts = np.column_stack([np.linspace(0, 10, 101), np.zeros(101), np.zeros(101)])
    out = thin_path(pts, 2.0)
    np.testing.assert_array_equal(out[0], pts[0])
    np.testing.assert_array_equal(out[-1], pts[-1])
    assert np.all(np.diff(out[:, 0]) >= 1.0 - 1e-12)
