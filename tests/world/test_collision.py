"""Robot-terrain clearance against analytic geometry: planes, a pipe, penetration.

The analytic robot here is built from the spec independently of the collider: body-axis
coordinates of the nose, the four joint axes and the tail end, radii from the thruster layout.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from seasnake.robot import build_model, eely500
from seasnake.world import collision
from seasnake.world.collision import (
    THRUSTER_POD_RADIUS_M,
    CollisionGeometryError,
    TerrainCollider,
    link_capsules,
    rough_wall,
)

RM = build_model(eely500())
G = RM.spec.geometry
TOL = 1e-6  # m, the plane-wall accuracy


def body_segments() -> tuple[np.ndarray, np.ndarray]:
    """Straight robot: (N, 2) body-x coordinates (m, head centre = 0) of each capsule segment's
    front and back end, and (N,) radii from the thruster layout."""
    l, lj = np.asarray(G.link_lengths_m), G.joint_module_length_m
    nose = l[0] / 2
    joints = [nose - l[: k + 1].sum() - (k + 0.5) * lj for k in range(len(l) - 1)]
    tail = nose - l.sum() - (len(l) - 1) * lj
    ends = [nose, *joints, tail]
    segs = np.array([[ends[i], ends[i + 1]] for i in range(len(l))])
    radii = np.full(len(l), G.radius_m)
    for t in RM.spec.thrusters:
        radii[t.link - 1] = max(radii[t.link - 1], np.hypot(t.position_m[1], t.position_m[2]) + THRUSTER_POD_RADIUS_M)
    return segs, radii


SEGS, RADII = body_segments()


def quat_wxyz(R: Rotation) -> np.ndarray:
    return R.as_quat()[[3, 0, 1, 2]]


def plane_mesh(point, normal, half_size=60.0, n_grid=2) -> trimesh.Trimesh:
    """A square plane patch through ``point`` with unit ``normal``: 2 triangles (n_grid = 2) or a
    regular grid of 2 (n_grid - 1)^2 triangles."""
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    u = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    s = np.linspace(-half_size, half_size, n_grid)
    a, b = np.meshgrid(s, s, indexing="ij")
    verts = np.asarray(point, float) + a.reshape(-1, 1) * u + b.reshape(-1, 1) * v
    idx = np.arange(n_grid * n_grid).reshape(n_grid, n_grid)
    i0, i1, i2, i3 = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.vstack([np.column_stack([i0, i1, i2]), np.column_stack([i0, i2, i3])])
    return trimesh.Trimesh(verts, faces, process=False)


def analytic_plane_distances(p_head, R: Rotation, plane_point, normal) -> np.ndarray:
    """(N,) distance of each capsule of the straight robot to the plane n.x = n.plane_point,
    the robot lying on the side n.x < c: min over segment ends of (c - n.x) - r."""
    normal = np.asarray(normal, float)
    c = normal @ np.asarray(plane_point, float)
    axis = R.as_matrix()[:, 0]
    ends = np.asarray(p_head) + SEGS[..., None] * axis  # (N, 2, 3)
    return (c - ends @ normal).min(axis=1) - RADII


WALL_X = 5.0  # vertical wall x = 5 (facing south), NED


@pytest.fixture(scope="module", params=[2, 61], ids=["two_triangles", "grid_7200"])
def wall(request):
    mesh = plane_mesh([WALL_X, 0.0, 20.0], [-1.0, 0.0, 0.0], n_grid=request.param)
    return TerrainCollider(RM, mesh)


def test_capsules_enclose_the_thruster_pods():
    caps = link_capsules(RM.spec)
    np.testing.assert_allclose([c.radius_m for c in caps], [0.10, 0.23, 0.23, 0.23, 0.10], atol=1e-12)
    for t in RM.spec.thrusters:
        c = caps[t.link - 1]
        x, y, z = t.position_m
        axial = max(0.0, abs(x - c.offset_m) - c.half_length_m)
        assert np.hypot(axial, np.hypot(y, z)) + THRUSTER_POD_RADIUS_M <= c.radius_m + 1e-12
    # the segments chain nose to tail: total = robot length, no gap at the joints
    assert sum(2 * c.half_length_m for c in caps) == pytest.approx(G.total_length_m, abs=1e-12)


def test_placements_follow_the_straight_body_axis():
    R = Rotation.from_euler("ZYX", [0.7, -0.3, 0.2])
    p = np.array([1.0, -2.0, 3.0])
    placements = TerrainCollider(RM, plane_mesh([50, 0, 0], [1, 0, 0])).placements(
        RM.configuration(p, quat_wxyz(R))
    )
    axis = R.as_matrix()[:, 0]
    for (centre, ax), seg in zip(placements, SEGS):
        np.testing.assert_allclose(ax, axis, atol=1e-12)
        np.testing.assert_allclose(centre, p + seg.mean() * axis, atol=1e-12)


@pytest.mark.parametrize("standoff", [0.5, 1.3, 4.0])
def test_parallel_to_a_wall_clearance_is_standoff_minus_radius(wall, standoff):
    # heading east along the wall, axis `standoff` south of it
    q = RM.configuration([WALL_X - standoff, 3.0, 20.0], quat_wxyz(Rotation.from_euler("Z", np.pi / 2)))
    c = wall.clearance(q)
    assert not c.penetrating and c.contacts == ()
    assert c.distance_m == pytest.approx(standoff - RADII.max(), abs=TOL)
    assert c.link in (1, 2, 3)  # the three thruster links tie
    assert c.point_terrain_m[0] == pytest.approx(WALL_X, abs=TOL)
    assert np.linalg.norm(c.point_robot_m - c.point_terrain_m) == pytest.approx(c.distance_m, abs=TOL)
    assert wall.is_valid(q) and wall.is_valid(q, standoff - RADII.max() - 0.01)
    assert not wall.is_valid(q, standoff - RADII.max() + 0.01)


def test_nose_toward_the_wall_includes_the_spherical_cap(wall):
    gap = 0.8  # nose end (x = l1/2 ahead of the head centre) to wall
    q = RM.configuration([WALL_X - G.link_lengths_m[0] / 2 - gap, 0.0, 20.0])
    c = wall.clearance(q)
    assert c.link == 0
    assert c.distance_m == pytest.approx(gap - G.radius_m, abs=TOL)


def test_tilted_poses_match_the_exact_capsule_plane_distance(wall):
    rng = np.random.default_rng(7)
    normal = np.array([-1.0, 0.0, 0.0])
    checked = 0
    for k in range(60):
        R = Rotation.random(random_state=k)
        p = np.array([WALL_X - rng.uniform(0.3, 7.0), rng.uniform(-20, 20), 20 + rng.uniform(-20, 20)])
        expected = analytic_plane_distances(p, R, [WALL_X, 0, 0], -normal)
        if expected.min() <= 0.01:
            continue  # this pose crosses the wall: covered by the penetration tests
        c = wall.clearance(RM.configuration(p, quat_wxyz(R)))
        assert c.distance_m == pytest.approx(expected.min(), abs=TOL)
        order = np.sort(expected)
        if order[1] - order[0] > TOL:
            assert c.link == int(np.argmin(expected))
        checked += 1
    assert checked >= 20


def test_only_the_tail_approaching_the_seabed_is_the_closest_link():
    seabed_d = 2.0
    coll = TerrainCollider(RM, plane_mesh([0, 0, seabed_d], [0, 0, -1], n_grid=21))
    joints = RM.straight()
    alpha = np.radians(45.0)
    joints[-2] = alpha  # last pitch joint: positive bends the tail down (z grows aft)
    p = np.array([0.0, 0.0, 0.0])
    c = coll.clearance(RM.configuration(p, q_joints=joints))
    # tail segment: from joint 4 (on the straight body axis) back by lj/2 + l5 at 45 deg down
    z_tail_end = (G.joint_module_length_m / 2 + G.link_lengths_m[-1]) * np.sin(alpha)
    expected_tail = seabed_d - z_tail_end - RADII[-1]
    assert expected_tail < seabed_d - RADII.max() - 0.3  # the tail really is the closest
    assert c.link == RM.spec.n_links - 1
    assert c.distance_m == pytest.approx(expected_tail, abs=TOL)


PIPE_R = 0.25
PIPE_SECTIONS = 512
PIPE_D = 10.0  # pipe axis depth, m
# Inscribed polygon: the mesh surface lies between R cos(pi/N) and R from the axis.
PIPE_TESSELLATION_M = PIPE_R * (1 - np.cos(np.pi / PIPE_SECTIONS))  # 4.7e-6 m


@pytest.fixture(scope="module")
def pipe():
    along_north = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])  # z -> x
    along_north[:3, 3] = [0.0, 0.0, PIPE_D]
    mesh = trimesh.creation.cylinder(radius=PIPE_R, height=60.0, sections=PIPE_SECTIONS, transform=along_north)
    return TerrainCollider(RM, mesh)


@pytest.mark.parametrize("height", [0.6, 2.0])
@pytest.mark.parametrize("yaw_deg", [0.0, 60.0, 90.0])
def test_pipe_below_the_robot(pipe, height, yaw_deg):
    """Robot level, ``height`` above the pipe axis, link 3's centre right above it; any yaw."""
    yaw = np.radians(yaw_deg)
    axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    s3 = SEGS[2].mean()  # body-x of link 3's centre
    p = np.array([0.0, 0.0, PIPE_D - height]) - s3 * axis
    c = pipe.clearance(RM.configuration(p, quat_wxyz(Rotation.from_euler("Z", yaw))))
    true_cylinder = height - PIPE_R - RADII.max()
    assert true_cylinder - 1e-9 <= c.distance_m <= true_cylinder + PIPE_TESSELLATION_M + 1e-9
    if yaw_deg != 0.0:
        assert c.link == 2
    assert not c.penetrating


def test_penetration_is_reported_with_contacts(wall):
    # heading north with the nose 0.1 m through the wall: only link 1 crosses it
    q = RM.configuration([WALL_X + 0.1 - G.link_lengths_m[0] / 2, 0.0, 20.0])
    c = wall.clearance(q)
    assert c.penetrating and len(c.contacts) > 0 and c.distance_m <= 0.0
    assert c.link == 0 and {k.link for k in c.contacts} == {0}
    for k in c.contacts:
        assert k.depth_m >= 0.0
        assert k.point_m[0] == pytest.approx(WALL_X, abs=1e-6)
        assert np.linalg.norm(k.normal) == pytest.approx(1.0, abs=1e-9)
    assert not wall.is_valid(q)


def test_sunk_into_a_large_seabed_the_depth_is_the_overlap():
    """Triangles far larger than the robot: the shortest escape is along the normal."""
    coll = TerrainCollider(RM, plane_mesh([0, 0, 5.0], [0, 0, -1], half_size=100.0))
    overlap = 0.05
    q = RM.configuration([0.0, 0.0, 5.0 - RADII.max() + overlap])
    c = coll.clearance(q)
    assert c.penetrating
    assert c.distance_m == pytest.approx(-overlap, abs=TOL)
    assert {k.link for k in c.contacts} == {1, 2, 3}  # links 1 and 5 (r = 0.10) stay clear
    np.testing.assert_allclose(c.contacts[0].normal, [0, 0, 1], atol=1e-9)  # robot -> terrain


ROUGH = TerrainCollider(RM, rough_wall(n_triangles=3000, width_m=20.0, height_m=20.0, roughness_m=0.3, seed=3))


@settings(max_examples=120, deadline=None)
@given(
    x=st.floats(-3.5, 1.0),
    e=st.floats(-4.0, 4.0),
    d=st.floats(8.0, 12.0),
    euler=st.tuples(st.floats(-np.pi, np.pi), st.floats(-1.5, 1.5), st.floats(-np.pi, np.pi)),
    joints=st.lists(st.floats(-1.3, 1.3), min_size=8, max_size=8),
    margin=st.sampled_from([0.0, 0.05, 0.3, 1.0]),
)
def test_is_valid_agrees_with_clearance_near_a_rough_wall(x, e, d, euler, joints, margin):
    q = RM.configuration([x, e, d], quat_wxyz(Rotation.from_euler("ZYX", euler)), np.array(joints))
    c = ROUGH.clearance(q)
    if c.penetrating:
        assert c.distance_m <= 0.0 and len(c.contacts) > 0
    else:
        assert c.distance_m > -TOL and c.contacts == ()
    assert c.penetrating == (not ROUGH.is_valid(q, 0.0))
    if c.distance_m > margin + TOL:
        assert ROUGH.is_valid(q, margin)
    elif c.distance_m < margin - TOL:
        assert not ROUGH.is_valid(q, margin)


def reference_clearance(col: TerrainCollider, q: np.ndarray) -> collision.Clearance:
    """The exhaustive clearance before the cull (d437b36), kept verbatim as the second
    algorithm: a collide test per capsule, then contacts or every capsule's exact distance."""
    import coal

    tfs = col._transforms(q)
    colliding = [i for i, (g, tf) in enumerate(zip(col._geoms, tfs)) if col._collides(g, tf, col._collide_request)]
    if colliding:
        return col._penetration(colliding, tfs)
    best = None
    for i, (geom, tf) in enumerate(zip(col._geoms, tfs)):
        result = coal.DistanceResult()
        d = coal.distance(geom, tf, col._bvh, col._identity, col._distance_request, result)
        if best is None or d < best[0]:
            best = (d, i, result)
    d, i, result = best
    return collision.Clearance(
        distance_m=float(d), link=i, point_robot_m=np.array(result.getNearestPoint1(), dtype=float),
        point_terrain_m=np.array(result.getNearestPoint2(), dtype=float), penetrating=False,
    )


def assert_same_clearance(got: collision.Clearance, want: collision.Clearance):
    assert (got.distance_m, got.link, got.penetrating) == (want.distance_m, want.link, want.penetrating)
    np.testing.assert_array_equal(got.point_robot_m, want.point_robot_m)
    np.testing.assert_array_equal(got.point_terrain_m, want.point_terrain_m)
    assert [(c.link, c.face, c.depth_m) for c in got.contacts] == [(c.link, c.face, c.depth_m) for c in want.contacts]


def wall_path(n: int, seed: int) -> list[np.ndarray]:
    """Configurations along the rough wall (surface near x = 0, water toward -x): heading east
    with a slow yaw and joint wave, 0.125 m apart (0.25 m/s sampled at 2 Hz), the head
    swinging from 3 m off to 0.3 m beyond the surface and back (through contact), with a jump
    to a random pose every 25 samples; then turning on the spot."""
    rng = np.random.default_rng(seed)
    qs = []
    for k in range(n):
        s = k / n
        x = -3.0 + 3.3 * np.sin(np.pi * s) ** 4
        yaw = np.pi / 2 + 0.3 * np.sin(7 * s)
        joints = 0.4 * np.sin(9 * s + np.arange(8))
        p = [x, -8.0 + 16.0 * s, 10.0 + np.sin(5 * s)]
        if k % 25 == 24:
            p, yaw, joints = [rng.uniform(-4, 0.5), rng.uniform(-8, 8), rng.uniform(6, 14)], rng.uniform(-np.pi, np.pi), rng.uniform(-1, 1, 8)
        qs.append(RM.configuration(p, quat_wxyz(Rotation.from_euler("Z", yaw)), joints))
    # then a full turn on the spot 3.2 m off the wall, bent: the head capsule's centre hardly
    # moves while its ends swing (the rotation term of the bound; without it this part fails)
    bent = 0.3 * np.sin(np.arange(8))
    qs += [RM.configuration([-3.2, 0.0, 10.0], quat_wxyz(Rotation.from_euler("Z", 0.05 * k)), bent) for k in range(126)]
    return qs


def test_culled_clearance_equals_the_exhaustive_reference():
    """Along a path that approaches the wall, crosses it and backs off, with jumps: the culled
    query returns exactly the reference's distance, closest link, nearest points and contacts;
    so does ``cull=False``."""
    col = TerrainCollider(RM, rough_wall(n_triangles=3000, width_m=20.0, height_m=20.0, roughness_m=0.3, seed=3))
    results = []
    for q in wall_path(400, seed=1):
        want = reference_clearance(col, q)
        assert_same_clearance(col.clearance(q), want)
        assert_same_clearance(col.clearance(q, cull=False), want)
        results.append(want)
    # the path covers all the cases: free far off, near contact, penetrating; several closest links
    d = np.array([c.distance_m for c in results])
    assert (d > 1.0).sum() > 100 and ((d > 0) & (d < 0.05)).sum() > 0 and (d <= 0).sum() > 10
    assert len({c.link for c in results}) >= 3


def test_the_cull_skips_most_capsules_along_a_smooth_path(monkeypatch):
    """0.125 m between samples, heading along the wall with the nose turned 34 deg toward it
    (as the wall mission's body): fewer than 2 exact distance queries per call instead of 5, no
    collide test (the exhaustive path runs 5 of each). Parallel to the wall the three thruster
    links tie and all three are queried."""
    import coal

    col = TerrainCollider(RM, plane_mesh([WALL_X, 0.0, 20.0], [-1.0, 0.0, 0.0], n_grid=31))
    calls = {"distance": 0, "collide": 0}
    real_distance, real_collide = coal.distance, coal.collide

    def distance(*a):
        calls["distance"] += 1
        return real_distance(*a)

    def collide(*a):
        calls["collide"] += 1
        return real_collide(*a)

    monkeypatch.setattr(coal, "distance", distance)
    monkeypatch.setattr(coal, "collide", collide)
    n = 200
    for k in range(n):
        s = k / n
        yaw = np.pi / 2 - 0.6 + 0.05 * np.sin(6 * s)
        q = RM.configuration([WALL_X - 2.0 - 0.5 * np.sin(3 * s), -12 + 25 * s, 20.0], quat_wxyz(Rotation.from_euler("Z", yaw)))
        assert col.clearance(q).link == 0
    assert calls["collide"] == 0
    assert calls["distance"] < 2 * n


def test_bad_inputs_name_the_problem():
    with pytest.raises(CollisionGeometryError, match="empty"):
        TerrainCollider(RM, trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)))
    bad = plane_mesh([0, 0, 0], [0, 0, 1])
    bad.vertices[0, 0] = np.nan
    with pytest.raises(CollisionGeometryError, match="not finite"):
        TerrainCollider(RM, bad)
    coll = TerrainCollider(RM, plane_mesh([0, 0, 0], [0, 0, 1]))
    with pytest.raises(CollisionGeometryError, match="shape"):
        coll.clearance(np.zeros(7))
    with pytest.raises(CollisionGeometryError, match="margin"):
        coll.is_valid(RM.configuration([0, 0, -5]), -0.1)


def test_point_distance_to_a_plane():
    """The stand-off ground truth: distance from a point to the mesh surface."""
    import trimesh as _trimesh

    from seasnake.robot import build_model as _build, eely500 as _eely

    plane = _trimesh.Trimesh(
        vertices=[[-50, -50, 10], [50, -50, 10], [50, 50, 10], [-50, 50, 10]], faces=[[0, 1, 2], [0, 2, 3]]
    )
    c = TerrainCollider(_build(_eely()), plane)
    assert abs(c.point_distance([1.0, 2.0, 7.5]) - 2.5) < 1e-6
    assert abs(c.point_distance([60.0, 0.0, 10.0]) - 10.0) < 1e-6  # beyond the edge: to the edge
