"""Planning: typed plans per segment kind, with what each flight needs computed up front."""

import numpy as np
import pytest

from seasnake.mission.plan import PipelinePlan, WaypointsPlan, plan_mission
from seasnake.mission.spec import load_mission
from seasnake.mission.world import resolve_terrain
from seasnake.paths import MISSIONS_DIR, REPO_DIR
from seasnake.sim.pipeline import UTurnFirstPass, UTurnReference


@pytest.fixture(scope="module")
def pipeline():
    spec = load_mission(MISSIONS_DIR / "pipeline_inspection.yaml")
    return spec, resolve_terrain(spec, REPO_DIR)


def test_a_one_pass_pipeline_plans_the_first_pass_only(robot, pipeline):
    spec, world = pipeline
    two = plan_mission(spec, world, robot).segments[0]
    seg = spec.segments[0].model_copy(update={"two_passes": False})
    one = plan_mission(spec.model_copy(update={"segments": [seg]}), world, robot).segments[0]
    assert isinstance(two.plan, PipelinePlan) and isinstance(two.plan.ref, UTurnReference)
    assert isinstance(one.plan.ref, UTurnFirstPass)
    assert one.duration_s == pytest.approx(two.plan.ref.pass_s) and two.duration_s == pytest.approx(two.plan.ref.duration_s)
    assert len(one.plan.target) == len(two.plan.target) > 0  # the upper half of the tube
    # the HEAD where the pass stops (one pass) or at its start again (two): the reference moves
    # link 3, the head is carried from it by the plan's shape (a transit after starts there)
    for ps in (one, two):
        p_L = ps.plan.ref.at(ps.duration_s)[0]
        head = _head_from_link3(robot, ps.plan.shape, ps.plan.ref.attitude(ps.duration_s), p_L)
        assert ps.end_pose[:3] == pytest.approx(head, abs=1e-9)
        assert np.linalg.norm(ps.end_pose[:3] - p_L) > 1.0  # not the control link's point
    assert two.plan.ref.at(two.duration_s)[0] == pytest.approx(two.plan.ref.at(0.0)[0])


def _head_from_link3(robot, shape, R_WL, p_WL):
    """The head frame's position when link 3 sits at (R_WL, p_WL), by forward kinematics."""
    import pinocchio as pin

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q_joints=np.asarray(shape, float)))
    X_WH0, X_WL0 = data.oMf[robot.link_frame_ids[0]], data.oMf[robot.link_frame_ids[2]]
    X_WH = pin.SE3(np.asarray(R_WL, float), np.asarray(p_WL, float)) * X_WL0.actInv(X_WH0)
    return X_WH.translation


def test_a_waypoints_plan_holds_its_checked_path_and_budget(robot):
    from seasnake.mission.spec import parse_mission
    from seasnake.mission.world import World

    spec = parse_mission({"version": 1, "segments": [
        {"type": "waypoints", "points_ned_m": [[0, 0, 10], [30, 0, 10], [30, 40, 10]], "speed_m_s": 0.5}]})
    ps = plan_mission(spec, World(), robot).segments[0]
    assert isinstance(ps.plan, WaypointsPlan)
    assert ps.duration_s == pytest.approx(70.0 / 0.5)
    assert ps.plan.budget_s == pytest.approx(3.0 * 70.0 / 0.5 + 60.0)
    assert ps.end_pose.tolist() == pytest.approx([30, 40, 10, 1.5707963, 0.0])  # heading along the last leg


@pytest.mark.parametrize("name, field, update", [
    ("seabed_lawnmower.yaml", "polygon_ne_m", {"polygon_ne_m": [[400.0, 400.0], [430.0, 400.0], [430.0, 420.0], [400.0, 420.0]]}),
    ("demo_wall_mapping.yaml", "width_m", {"width_m": 0.001}),
])
def test_a_pattern_whose_target_has_no_faces_fails_at_planning_naming_the_field(robot, name, field, update, monkeypatch):
    import seasnake.guidance.patterns as patterns
    from seasnake.mission.errors import MissionRunError

    # a polygon off the terrain fails in the pattern already ("no seabed below"): the lawnmower's
    # lines are stubbed so that the target check is what is reached
    monkeypatch.setattr(patterns, "lawnmower_seabed", lambda *a, **k: np.array([[400.0, 400.0, 10.0], [430.0, 400.0, 10.0]]))

    spec = load_mission(MISSIONS_DIR / name)
    i = next(k for k, s in enumerate(spec.segments) if field in type(s).model_fields)
    segs = list(spec.segments)
    segs[i] = segs[i].model_copy(update=update)
    with pytest.raises(MissionRunError, match=rf"segments\[{i}\].*{field}.*covers no face"):
        plan_mission(spec.model_copy(update={"segments": segs}), resolve_terrain(spec, REPO_DIR), robot)


def test_the_world_keeps_one_collider_per_robot(robot, pipeline):
    from seasnake.robot import build_model, eely500

    _, world = pipeline
    other = build_model(eely500())
    col = world.collider(robot)
    assert world.collider(robot) is col  # cached
    assert world.collider(other) is not col and world.collider(other) is world.collider(other)
