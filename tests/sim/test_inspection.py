"""sim.inspection helpers (the wall-following loop itself runs in tests/mission/test_examples.py)."""

import numpy as np


def test_along_wall_rotation_written_out_equals_the_cross_products():
    """The closed form in ``sim.inspection.along_wall_rotation`` is bit-identical to the
    np.cross construction it replaced (x = down x (-axis), y = down x x), and a rotation."""
    from seasnake.sim.inspection import along_wall_rotation

    down = np.array([0.0, 0.0, 1.0])
    rng = np.random.default_rng(2)
    for k in range(500):
        a = rng.normal(size=3)
        if k % 5 == 0:
            a[2] = 0.0
        x = np.cross(down, -a)
        x /= np.linalg.norm(x)
        ref = np.column_stack([x, np.cross(down, x), down])
        R = along_wall_rotation(a)
        assert np.array_equal(R, ref) and np.array_equal(np.signbit(R), np.signbit(ref))
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    # a wall to the east (axis +e): the link runs north
    np.testing.assert_allclose(along_wall_rotation(np.array([0.0, 1.0, 0.0]))[:, 0], [1.0, 0.0, 0.0])


# ------------------------------------------------------------------ the closed loop on a wall

import math  # noqa: E402

import pytest  # noqa: E402


SHAPE = np.radians([0.0, -75.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # the demo's: head yawed to a wall to starboard


def _wall_world(robot):
    """A box whose west face is a vertical wall at e = 10 m (north 0-20 m, depth 5-20 m), in
    triangles of 0.5 m edges (coverage samples each face at a few points)."""
    import trimesh

    from seasnake.world.collision import TerrainCollider
    from seasnake.world.raycast import RayCaster

    box = trimesh.creation.box(extents=(20.0, 4.0, 15.0), transform=trimesh.transformations.translation_matrix((10.0, 12.0, 12.5)))
    mesh = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(box.vertices, box.faces, 0.5))
    target = np.flatnonzero(mesh.face_normals[:, 1] < -0.99)  # the west face
    return mesh, target, RayCaster(mesh), TerrainCollider(robot, mesh)


def _fly(plant, robot, seed=0, current=None, guard=None, duration_s=12.0, aim=True):
    from seasnake.guidance.camera import CameraPoseSolver
    from seasnake.guidance.trajectory import PolylineTrajectory
    from seasnake.guidance.wall_follow import WallFollowParams
    from seasnake.sim.inspection import InspectionSettings, run_inspection
    from seasnake.world.coverage import CoverageMap

    mesh, target, caster, collider = _wall_world(robot)
    inward = np.array([0.0, 1.0, 0.0])
    # the reference 0.6 m off the stand-off: only the range fan brings the camera to 2 m
    traj = PolylineTrajectory(np.array([[5.0, 7.4, 12.0], [5.0 + 0.3 * duration_s, 7.4, 12.0]]), 0.3)
    settings = InspectionSettings(
        SHAPE, axis_ref=lambda t: inward, wall=WallFollowParams(standoff_m=2.0),
        current=current, seed=seed, aim_solver=CameraPoseSolver(robot) if aim else None,
    )
    cov = CoverageMap(mesh, target, settings.camera, caster=caster)
    return run_inspection(plant, traj, settings, caster, collider, cov, extra_s=1.0, guard=guard)


@pytest.fixture(scope="module")
def wall_run(plant, robot):
    from seasnake.physics.current import CurrentParams

    return _fly(plant, robot, seed=3, current=CurrentParams(mean_speed_m_s=0.05, std_m_s=0.02, time_constant_s=30.0))


def test_wall_following_holds_the_standoff_from_the_range_fan(wall_run):
    """The loop starts on the reference, follows the wall at the 2 m stand-off (truth, not the
    sensor), never touches it and sees the wall; the pattern clock ends at the pattern's end."""
    run = wall_run
    assert run.stop_reason is None and not run.collided
    assert run.t_ref[-1] >= 12.0 + 1.0 and run.t_ref[-2] < 13.0
    assert np.all(np.diff(run.t) > 0) and np.allclose(np.diff(run.t), 0.02)
    late = run.t_monitor > 3.0
    assert np.all(np.abs(run.standoff_true_m[late] - 2.0) < 0.15)
    # the fan ranges from the head, behind the camera: a constant offset
    assert np.ptp(run.standoff_sensed_m[late] - run.standoff_true_m[late]) < 0.1
    assert run.coverage[-1] > run.coverage[0] and np.all(np.diff(run.coverage) >= 0)
    assert np.nanmin(run.clearance_m) > 0.5


def test_same_seed_same_run_bit_for_bit(plant, robot, wall_run):
    from seasnake.physics.current import CurrentParams

    again = _fly(plant, robot, seed=3, current=CurrentParams(mean_speed_m_s=0.05, std_m_s=0.02, time_constant_s=30.0))
    for f in ("t", "q", "zeta", "thrust", "thrust_cmd", "alloc_error", "nu_cmd", "t_ref", "coverage", "standoff_true_m"):
        assert np.array_equal(getattr(again, f), getattr(wall_run, f)), f
    other = _fly(plant, robot, seed=4, current=CurrentParams(mean_speed_m_s=0.05, std_m_s=0.02, time_constant_s=30.0))
    assert not np.array_equal(other.q, wall_run.q)


def test_guard_stops_the_loop_where_it_polls(plant, robot):
    from seasnake.sim.guard import LoopGuard

    run = _fly(plant, robot, guard=LoopGuard(poll=lambda t: t >= 2.0), aim=False)
    assert run.stop_reason == "cancelled"
    # polled every 0.5 s: the poll at t = 2.0 s stops before row 100 is recorded
    assert len(run.t) == 100 and run.t[-1] == pytest.approx(1.98)
    assert len(run.t_monitor) == 4


def test_aim_gate_solves_when_the_plane_moves_or_a_second_passed():
    from seasnake.guidance.wall_follow import WallFollowState
    from seasnake.sim.inspection import AIM_GATE

    n = np.array([0.0, -1.0, 0.0])
    wf = WallFollowState(n, -10.0, 0.0)
    p = np.array([0.0, 8.0, 5.0])
    assert AIM_GATE.due(None, wf, p, 0.0)
    last = (n.copy(), -10.0, 0.0)
    assert not AIM_GATE.due(last, wf, p, 0.8)
    assert AIM_GATE.due(last, wf, p, 1.0)
    assert not AIM_GATE.due(last, WallFollowState(n, -10.009, 0.0), p, 0.2)
    assert AIM_GATE.due(last, WallFollowState(n, -10.011, 0.0), p, 0.2)
    for deg, due in ((0.45, False), (0.55, True)):
        a = math.radians(deg)
        turned = np.array([math.sin(a), -math.cos(a), 0.0])
        # turned about the sensor's foot on the wall: the distance at the sensor is unchanged
        wf2 = WallFollowState(turned, float(turned @ (p - 2.0 * n)), 0.0)
        assert AIM_GATE.due(last, wf2, p, 0.2) is due
