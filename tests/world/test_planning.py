"""Transit planning around obstacles, through the validity predicate only."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

import seasnake.world.planning as planning
from seasnake.bench.planning import box_scene
from seasnake.robot import build_model, eely500
from seasnake.world.collision import TerrainCollider
from seasnake.world.planning import (
    InvalidEndpointError,
    NoPathError,
    PlanningRequestError,
    head_quaternion,
    plan_transit,
    pose_to_configuration,
)

RM = build_model(eely500())
MARGIN = 0.3
RESOLUTION = 0.1
MESH, START, GOAL, LO, HI = box_scene()
BOX = TerrainCollider(RM, MESH)


def valid(q):
    return BOX.is_valid(q, MARGIN)


@pytest.fixture(scope="module")
def path():
    return plan_transit(START, GOAL, valid, LO, HI, seed=3, resolution_m=RESOLUTION)


def test_head_quaternion_is_zyx_with_roll_zero():
    for yaw, pitch in [(0.3, -0.4), (-2.5, 1.2), (np.pi, 0.0)]:
        expected = Rotation.from_euler("ZY", [yaw, pitch]).as_quat()[[3, 0, 1, 2]]
        got = head_quaternion(yaw, pitch)
        assert min(np.abs(got - expected).max(), np.abs(got + expected).max()) < 1e-12
    q = pose_to_configuration(RM, np.array([1.0, 2.0, 3.0, 0.3, -0.4]))
    np.testing.assert_array_equal(q, RM.configuration([1, 2, 3], head_quaternion(0.3, -0.4)))


def test_the_straight_line_hits_the_box():
    line = [START + t * (GOAL - START) for t in np.linspace(0, 1, 101)]
    assert not all(valid(pose_to_configuration(RM, p)) for p in line)


def test_path_goes_around_the_box_with_the_margin(path):
    assert path.planner == "RRTConnect"
    assert path.poses.shape[1] == 7 and len(path.poses) > 2
    np.testing.assert_allclose(path.poses[0, :3], START[:3], atol=1e-12)
    np.testing.assert_allclose(path.poses[-1, :3], GOAL[:3], atol=1e-12)
    np.testing.assert_allclose(path.poses[0, 3:], head_quaternion(*START[3:]), atol=1e-12)
    np.testing.assert_allclose(path.poses[-1, 3:], head_quaternion(*GOAL[3:]), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(path.poses[:, 3:], axis=1), 1.0, atol=1e-12)
    for pose in path.poses:
        c = BOX.clearance(RM.configuration(pose[:3], pose[3:]))
        assert c.distance_m >= MARGIN - 1e-9
    straight = np.linalg.norm(GOAL[:3] - START[:3])
    assert straight < path.length_m
    assert path.length_m == pytest.approx(np.linalg.norm(np.diff(path.poses[:, :3], axis=0), axis=1).sum())


def test_no_point_of_the_robot_moves_more_than_the_resolution(path):
    """Consecutive returned poses: every capsule end (nose to tail) moves <= resolution."""
    ends = []
    for pose in path.poses:
        pl = BOX.placements(RM.configuration(pose[:3], pose[3:]))
        ends.append(np.array([c + s * h * a for (c, a), cap in zip(pl, BOX.capsules) for s, h in ((1, cap.half_length_m), (-1, cap.half_length_m))]))
    moves = np.linalg.norm(np.diff(np.array(ends), axis=0), axis=2)
    assert moves.max() <= RESOLUTION + 1e-9
    assert moves.max() > 0.5 * RESOLUTION  # not oversampled either


def test_same_seed_same_path_other_seed_other_path(path):
    again = plan_transit(START, GOAL, valid, LO, HI, seed=3, resolution_m=RESOLUTION)
    np.testing.assert_array_equal(again.poses, path.poses)
    other = plan_transit(START, GOAL, valid, LO, HI, seed=4, resolution_m=RESOLUTION)
    assert other.poses.shape != path.poses.shape or not np.array_equal(other.poses, path.poses)


def test_an_enclosed_goal_has_no_path():
    shell = trimesh.creation.box(extents=[9.0, 4.0, 4.0])  # hollow: the robot fits inside
    coll = TerrainCollider(RM, shell)
    goal = np.array([3.0, 0.0, 0.0, 0.0, 0.0])  # head 3 m north of centre: body inside the shell
    start = np.array([-10.0, 8.0, 0.0, 0.0, 0.0])
    is_valid = lambda q: coll.is_valid(q, 0.2)  # noqa: E731
    assert is_valid(pose_to_configuration(RM, goal)) and is_valid(pose_to_configuration(RM, start))
    with pytest.raises(NoPathError, match=r"no path within 0\.3 s from start \[-10\.0, 8\.0"):
        plan_transit(start, goal, is_valid, [-15, -12, -10], [15, 12, 10], time_limit_s=0.3)


@pytest.mark.parametrize("which", ["start", "goal"])
def test_an_invalid_endpoint_is_named(which):
    inside = np.array([0.0, 0.0, 0.0, 0.0, 0.0])  # straight through the box
    start, goal = (inside, GOAL) if which == "start" else (START, inside)
    with pytest.raises(InvalidEndpointError, match=f"^{which} pose") as err:
        plan_transit(start, goal, valid, LO, HI)
    assert err.value.which == which


def test_bad_requests_raise_before_planning():
    with pytest.raises(PlanningRequestError, match="goal: .* outside the bounds"):
        plan_transit(START, np.array([30.0, 0, 0, 0, 0]), valid, LO, HI)
    with pytest.raises(PlanningRequestError, match="start: .*shape"):
        plan_transit(START[:3], GOAL, valid, LO, HI)
    with pytest.raises(PlanningRequestError, match="bounds_min"):
        plan_transit(START, GOAL, valid, HI, LO)
    with pytest.raises(PlanningRequestError, match="pitch"):
        plan_transit(START, np.array([16.0, 0, 0, 0, 2.0]), valid, LO, HI)


def test_predicate_errors_are_not_swallowed():
    def broken(q):
        if q[1] > 2.0:  # the detour around the box must sample east of e = 2 m
            raise RuntimeError("terrain service down")
        return valid(q)

    with pytest.raises(RuntimeError, match="terrain service down"):
        plan_transit(START, GOAL, broken, LO, HI)


def test_planning_does_not_import_a_collision_library():
    tree = ast.parse(Path(planning.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module or "")
            imported |= {f"{node.module}.{a.name}" for a in node.names}
    for name in imported:
        assert name.split(".")[0] not in {"fcl", "coal", "hppfcl"}, name
        assert not name.startswith("seasnake.world.collision"), name


def test_free_space_gives_the_straight_segment_and_wraps_yaw():
    goal = np.array([5.0, 0.0, 0.0, 2 * np.pi + 0.5, 0.2])
    p = plan_transit(np.zeros(5), goal, lambda q: True, [-10, -10, -10], [10, 10, 10])
    assert p.length_m == pytest.approx(5.0, abs=1e-9)
    last = p.poses[-1, 3:]
    assert min(np.abs(last - head_quaternion(0.5, 0.2)).max(), np.abs(last + head_quaternion(0.5, 0.2)).max()) < 1e-12
    # the rotation is interpolated too: yaw turns the short way (0.5 rad), not by 2 pi + 0.5
    yaw = np.unwrap([Rotation.from_quat(q[[1, 2, 3, 0]]).as_euler("ZYX")[0] for q in p.poses[:, 3:]])
    assert np.all(np.diff(yaw) >= -1e-12) and yaw[-1] - yaw[0] == pytest.approx(0.5, abs=1e-9)
