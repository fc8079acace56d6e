"""Scene helpers against analytic geometry: frames, click rays, decimation bounds, the robot's
link placements from forward kinematics, thrust arrows, the camera frustum, the GLB writer and
the mission document drawn in the viewer."""

from __future__ import annotations

import io
import json
import math
import struct

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from seasnake.mission.recording import COLUMNS, Recording
from seasnake.mission.spec import parse_mission
from seasnake.robot import build_model, eely500
from seasnake.server import scene as S
from seasnake.world.collision import rough_wall
from seasnake.world.raycast import RayCaster

RM = build_model(eely500())
G = RM.spec.geometry

finite = st.floats(-1e3, 1e3, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)


# ------------------------------------------------------------------------------ frames


@given(vec3)
def test_ned_viewer_round_trip(p):
    assert np.allclose(S.viewer_to_ned(S.ned_to_viewer(p)), p, atol=1e-12)


def test_viewer_frame_is_right_handed_z_up():
    n, e, d = np.eye(3)
    assert np.isclose(np.linalg.det(S.R_VN), 1.0)
    assert np.allclose(S.ned_to_viewer(d), [0, 0, -1])  # down is -z: the viewer's z is up
    assert np.allclose(S.ned_to_viewer(S.UP_NED), [0, 0, 1])
    assert np.allclose(S.ned_to_viewer(n), [1, 0, 0])
    # a rotation keeps cross products: (R n) x (R e) = R (n x e) = R d
    assert np.allclose(np.cross(S.ned_to_viewer(n), S.ned_to_viewer(e)), S.ned_to_viewer(d))
    # the /ned node's quaternion is that rotation
    assert np.allclose(S.matrix_from_wxyz(np.array(S.NED_NODE_WXYZ)), S.R_VN)


def test_click_ray_through_a_known_ned_point_hits_it():
    mesh = rough_wall(2_000, width_m=20.0, height_m=10.0, roughness_m=0.2, seed=1)
    caster = RayCaster(mesh)
    rng = np.random.default_rng(4)
    for face in rng.choice(len(mesh.faces), 10, replace=False):
        target = mesh.triangles[face].mean(axis=0)  # NED point on the surface
        # a browser camera 15 m in front of the wall (south, -north), above and to the side,
        # in the viewer frame: the ray the client would send through that point
        eye_v = S.ned_to_viewer(np.array([-15.0, 3.0, -4.0]))
        direction_v = S.ned_to_viewer(target) - eye_v
        o, d = S.ray_viewer_to_ned(eye_v, 7.3 * direction_v)
        assert np.isclose(np.linalg.norm(d), 1.0)
        hits = caster.first_hits(o[None], d[None])
        assert hits.face[0] >= 0
        assert np.linalg.norm(hits.point[0] - target) < 1e-6


def test_click_ray_rejects_zero_direction():
    with pytest.raises(S.SceneError, match="direction"):
        S.ray_viewer_to_ned((0, 0, 0), (0, 0, 0))


@given(st.tuples(finite, finite, finite, finite).filter(lambda q: np.linalg.norm(q) > 1e-3))
@settings(max_examples=50)
def test_quaternion_matrix_round_trip(q):
    q = np.array(q) / np.linalg.norm(q)
    back = S.wxyz_from_matrix(S.matrix_from_wxyz(q))
    assert back[0] >= 0
    assert np.allclose(back, q, atol=1e-9) or np.allclose(back, -q, atol=1e-9)  # q and -q: one rotation


def test_configuration_reorders_the_quaternion_once():
    q = S.configuration([1, 2, 3], [2.0, 0.0, 0.0, 2.0], np.arange(8) * 0.1)
    s = 1 / math.sqrt(2)
    assert np.allclose(q[:3], [1, 2, 3])
    assert np.allclose(q[3:7], [0, 0, s, s])  # Pinocchio's x y z w
    assert np.allclose(q, RM.configuration([1, 2, 3], [s, 0, 0, s], np.arange(8) * 0.1))


# -------------------------------------------------------------------------- decimation


def test_decimation_caps_faces_and_keeps_bounds_within_one_cell():
    mesh = rough_wall(120_000, width_m=60.0, height_m=30.0, roughness_m=0.05, seed=2)
    cap = 20_000
    dm = S.decimate(mesh.vertices, mesh.faces, cap)
    assert dm.decimated and dm.cell_m > 0
    assert cap / 8 < len(dm.faces) <= cap
    lo, hi = mesh.bounds
    reach = math.sqrt(3) * dm.cell_m
    # cluster means stay inside the original box; the original box is covered up to a cell
    assert np.all(dm.vertices >= lo - 1e-9) and np.all(dm.vertices <= hi + 1e-9)
    assert np.all(dm.vertices.min(axis=0) <= lo + reach)
    assert np.all(dm.vertices.max(axis=0) >= hi - reach)
    # every original vertex has a display vertex within one cell diagonal
    dist, _ = cKDTree(dm.vertices).query(mesh.vertices)
    assert dist.max() <= reach + 1e-9
    # faces are valid, distinct and not collapsed; each names an original face
    assert dm.faces.min() >= 0 and dm.faces.max() < len(dm.vertices)
    assert len(np.unique(np.sort(dm.faces, axis=1), axis=0)) == len(dm.faces)
    assert np.all(dm.faces[:, 0] != dm.faces[:, 1]) and np.all(dm.faces[:, 1] != dm.faces[:, 2])
    assert dm.source_face.shape == (len(dm.faces),) and dm.source_face.max() < len(mesh.faces)
    # the display surface keeps the wall's 60 m x 30 m extent (clustering smooths the
    # sub-cell roughness away, so compare with the plane, not with the rough mesh's area)
    tri = dm.vertices[dm.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    assert abs(area - 60.0 * 30.0) < 0.05 * 60.0 * 30.0


def test_small_mesh_is_not_decimated():
    mesh = rough_wall(1_000)
    dm = S.decimate(mesh.vertices, mesh.faces, 200_000)
    assert not dm.decimated
    assert np.array_equal(dm.faces, mesh.faces) and np.array_equal(dm.source_face, np.arange(len(mesh.faces)))


def test_coverage_colours_follow_the_target_faces():
    mesh = rough_wall(2_000)
    dm = S.decimate(mesh.vertices, mesh.faces, 10_000)
    values = np.full(len(mesh.faces), np.nan)
    values[:100] = 1.0  # fully seen targets
    c = S.coverage_vertex_colors(dm, values)
    seen = np.unique(mesh.faces[:100])
    assert np.all(c[seen] == S.COVERAGE_COLORMAP[-1][1])
    others = np.setdiff1d(np.arange(len(dm.vertices)), np.unique(mesh.faces[:100]))
    assert not np.any(np.all(c[others] == S.COVERAGE_COLORMAP[-1][1], axis=1))


def test_glb_round_trip_through_trimesh():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3]])
    col = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 20, 30]], np.uint8)
    data = S.glb_bytes(v, f, col)
    assert len(data) % 4 == 0 and data[:4] == b"glTF"
    m = trimesh.load(io.BytesIO(data), file_type="glb", force="mesh", process=False)
    assert np.allclose(m.vertices, v) and np.array_equal(m.faces, f)
    assert m.visual.material.doubleSided  # terrain is an open surface, seen from both sides
    # trimesh drops COLOR_0 next to a material, so read it per the glTF 2.0 layout
    (json_len,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20 : 20 + json_len])
    binary = data[20 + json_len + 8 :]
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["COLOR_0"]]
    view = doc["bufferViews"][acc["bufferView"]]
    assert acc["componentType"] == 5121 and acc["normalized"] and acc["type"] == "VEC4"
    rgba = np.frombuffer(binary, np.uint8, acc["count"] * 4, view["byteOffset"]).reshape(-1, 4)
    assert np.array_equal(rgba[:, :3], col) and np.all(rgba[:, 3] == 255)


def test_glb_unlit_material_is_declared():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    data = S.glb_bytes(v, np.array([[0, 1, 2]]), unlit=True)
    (json_len,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20 : 20 + json_len])
    assert doc["extensionsUsed"] == ["KHR_materials_unlit"]
    assert "KHR_materials_unlit" in doc["materials"][0]["extensions"]


def test_baked_shading_follows_lamberts_law():
    # a flat square facing the light, and one edge-on to it, both white
    light = np.array([0.0, 0.0, -1.0])
    sq = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    white = np.full((4, 3), 200, np.uint8)
    lit = S.shaded_colors(sq, faces, white, light=light, ambient=0.4)
    assert np.all(lit == 200)  # |n . l| = 1 on either side
    edge_on = S.shaded_colors(sq[:, [0, 2, 1]], faces, white, light=light, ambient=0.4)
    assert np.all(edge_on == 80)  # ambient only
    tilted = S.shaded_colors(sq * [1, 1, 0] + np.c_[0 * sq[:, 0], 0 * sq[:, 0], sq[:, 1]], faces, white, light=light, ambient=0.4)
    assert np.allclose(tilted, np.round(200 * (0.4 + 0.6 / math.sqrt(2))), atol=1)  # 45 deg


# ---------------------------------------------------------------------- robot geometry

YAW90 = np.array([math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)])  # head points east


def straight_pose(p=(5.0, -2.0, 12.0), quat=YAW90):
    q = S.configuration(np.array(p), quat, RM.straight())
    return S.robot_pose(RM, RM.model.createData(), q)


def test_straight_robot_link_centres_from_the_link_lengths():
    p = np.array([5.0, -2.0, 12.0])
    pose = straight_pose(p)
    east = np.array([0.0, 1.0, 0.0])
    l, lj = np.asarray(G.link_lengths_m), G.joint_module_length_m
    # centre of link i behind the head centre: l1/2 + sum_{k<i} (lj + l_k) ... - l_i/2
    behind = np.array([l[0] / 2 + sum(lj + l[k] for k in range(1, i + 1)) - l[i] / 2 if i else 0.0 for i in range(len(l))])
    assert np.allclose(pose.link_positions, p - behind[:, None] * east, atol=1e-12)
    assert np.allclose(pose.link_R[:, :, 0], east, atol=1e-12)
    # joint axes in the middle of each joint module
    ends_front = p[1] - behind[1:] + l[1:] / 2
    assert np.allclose(pose.joint_positions[:, 1], ends_front + lj / 2)
    # the camera 0.2 m ahead of the head centre, looking east
    assert np.allclose(pose.camera_position, p + np.asarray(G.camera_position_m)[0] * east)
    assert np.allclose(pose.camera_R[:, 0], east)


def test_link_cylinders_span_the_robot():
    p = np.array([0.0, 0.0, 10.0])
    pose = straight_pose(p)
    v, _ = S.cylinder_mesh()
    world = S.link_instances(pose).vertices(v).reshape(-1, 3)
    along = world[:, 1] - p[1]  # east coordinate from the head centre
    l = np.asarray(G.link_lengths_m)
    assert np.isclose(along.max(), l[0] / 2)
    assert np.isclose(along.min(), l[0] / 2 - G.total_length_m)
    radial = np.hypot(world[:, 0] - p[0], world[:, 2] - p[2])
    assert np.isclose(radial.max(), G.radius_m)


def test_thrusters_follow_the_spec_layout():
    pose = straight_pose()
    R = S.matrix_from_wxyz(YAW90)  # every link of the straight robot has the head's attitude
    for k, t in enumerate(RM.spec.thrusters):
        centre = pose.link_positions[t.link - 1]
        assert np.allclose(pose.thruster_positions[k], centre + R @ np.asarray(t.position_m), atol=1e-12)
        assert np.allclose(pose.thruster_axes[k], R @ np.asarray(t.axis) / np.linalg.norm(t.axis), atol=1e-12)


@given(st.lists(st.floats(-85, 85, allow_nan=False), min_size=12, max_size=12))
@settings(max_examples=25, deadline=None)
def test_thrust_arrows_end_at_position_plus_scaled_thrust(thrust):
    pose = straight_pose(quat=np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2]))
    T = np.array(thrust)
    k = 0.01
    inst = S.thrust_arrow_instances(pose, T, k)
    av, _ = S.arrow_mesh()
    tip_local = av[np.argmax(av[:, 0])]  # (1, 0, 0)
    tips = inst.vertices(tip_local[None, :])[:, 0, :]
    assert np.allclose(tips, S.thrust_arrow_tips(pose, T, k), atol=1e-9)
    assert np.allclose(inst.scales[:, 0], np.abs(T) * k)  # zero thrust: zero length, hidden


def test_unit_meshes_are_closed_and_outward():
    for v, f in (S.cylinder_mesh(), S.arrow_mesh()):
        m = trimesh.Trimesh(v, f, process=False)
        assert m.is_winding_consistent and m.volume > 0


# --------------------------------------------------------------------------- frustum


def test_frustum_far_plane_matches_the_camera_model():
    pose = straight_pose()
    hfov, vfov, depth = 70.0, 55.0, 4.0
    fr = S.camera_frustum(pose, hfov, vfov, depth)
    corners = S.frustum_far_corners(fr, depth)
    x, y, z = pose.camera_R.T  # optical axis, image right, image down
    centre = corners.mean(axis=0)
    assert np.allclose(centre, pose.camera_position + depth * x)
    rel = corners - centre
    assert np.allclose(np.abs(rel @ y), depth * math.tan(math.radians(hfov) / 2))
    assert np.allclose(np.abs(rel @ z), depth * math.tan(math.radians(vfov) / 2))
    # the first corner is (-x, -y) in OpenCV terms: image left and up
    assert rel[0] @ y < 0 and rel[0] @ z < 0


def test_frustum_scale_inverts_the_client_formula():
    # viser's client (CameraFrustumVariants.tsx) draws depth z = scale / cbrt(x y / 3) with
    # y = tan(fov / 2), x = aspect y
    for fov, aspect, depth in [(0.9, 1.4, 4.0), (0.3, 1.0, 0.5), (1.5, 2.0, 10.0)]:
        s = S.frustum_scale(fov, aspect, depth)
        y = math.tan(fov / 2)
        assert np.isclose(s / ((aspect * y * y / 3) ** (1 / 3)), depth)


# -------------------------------------------------------------------------- recording


def recording(n=11, dt=0.2):
    t = np.arange(n) * dt
    data = {c.name: (np.zeros((n, c.width)) if c.components else np.zeros(n)) for c in COLUMNS}
    data["t"] = t
    data["p_n"] = np.column_stack([t, 2 * t, 10 + 0 * t])
    a = 0.3 * t  # yaw ramp
    data["quat_nb"] = np.column_stack([np.cos(a / 2), 0 * t, 0 * t, np.sin(a / 2)])
    data["thrust"] = np.tile(t[:, None], (1, 12))
    return Recording(data)


def test_sample_at_interpolates_between_rows():
    rec = recording()
    s = S.sample_at(rec, 0.4)
    assert s.row == 2 and np.allclose(s.p_n, [0.4, 0.8, 10])
    s = S.sample_at(rec, 0.5)
    assert np.allclose(s.p_n, [0.5, 1.0, 10]) and np.allclose(s.thrust, 0.5)
    assert np.isclose(np.linalg.norm(s.quat_wxyz), 1.0)
    assert np.isclose(2 * math.atan2(s.quat_wxyz[3], s.quat_wxyz[0]), 0.15, atol=1e-4)
    assert S.sample_at(rec, 99.0).t == pytest.approx(2.0)  # clamped to the end
    assert S.head_text(1.0, [1, -2.345, 3]) == "t = 1.00 s, head NED = (1.00, -2.35, 3.00) m"


# --------------------------------------------------------------------------- drawing


def test_offset_point_standoff_faces_the_viewer_and_altitude_is_up():
    hit = np.array([0.0, 0.0, 5.0])
    normal = np.array([0.0, 1.0, 0.0])  # wound away from the viewer
    ray = np.array([0.0, 1.0, 0.0])  # viewer west of the wall, looking east
    assert np.allclose(S.offset_point(hit, normal, ray, "standoff", 2.0), [0, -2, 5])
    assert np.allclose(S.offset_point(hit, -normal, ray, "standoff", 2.0), [0, -2, 5])
    assert np.allclose(S.offset_point(hit, normal, ray, "altitude", 3.0), [0, 0, 2])


POINTS = np.array([[0.0, -3.0, 5.0], [10.0, -3.0, 5.0], [10.0, -3.0, 12.0], [0.0, -3.0, 12.0]])


def test_mission_documents_are_valid_mission_specs():
    doc = S.mission_document("waypoints", POINTS, terrain_id="t1", name="w", offset_m=2.5, speed_m_s=0.4)
    spec = parse_mission(doc)
    assert spec.terrain == "t1" and spec.segments[0].points_ned_m == POINTS.tolist()
    assert spec.start.position_ned_m == POINTS[0].tolist() and spec.start.yaw_deg == 0.0

    area = np.array([[0.0, 0.0, 20], [0.0, 10.0, 20], [8.0, 10.0, 20], [8.0, 0.0, 20]])
    spec = parse_mission(S.mission_document("lawnmower", area, terrain_id="t1", offset_m=3.0))
    assert spec.segments[0].polygon_ne_m == area[:, :2].tolist() and spec.segments[0].altitude_m == 3.0

    hits = POINTS + [0, 2.5, 0]
    spec = parse_mission(S.mission_document("wall_mapping", POINTS, terrain_id="t1", hits_ned=hits,
                                            offset_m=2.0, terrain_depth_range_m=(0.0, 30.0)))
    seg = spec.segments[0]
    assert seg.width_m == pytest.approx(10.0) and seg.standoff_m == 2.0
    assert seg.margin_top_m == pytest.approx(5.0) and seg.margin_bottom_m == pytest.approx(18.0)


def test_mission_document_names_the_problem():
    with pytest.raises(S.SceneError, match="at least 2 points"):
        S.mission_document("waypoints", POINTS[:1], terrain_id=None)
    bow = np.array([[0.0, 0.0, 1], [0.0, 10.0, 1], [8.0, 0.0, 1], [8.0, 10.0, 1]])  # crossing edges
    with pytest.raises(S.SceneError, match="not convex"):
        S.mission_document("lawnmower", bow, terrain_id=None)
    with pytest.raises(S.SceneError, match="coincide"):
        S.mission_document("waypoints", np.vstack([POINTS[:1], POINTS[:1]]), terrain_id=None)


# ------------------------------------------------------------------------------ plots


def test_cursor_plot_data_draws_a_vertical_line_at_now():
    t = np.linspace(0.0, 10.0, 11)
    y = t**2
    x, yy, cur = S.cursor_plot_data(t, [y], 3.5, (-1.0, 101.0))
    assert np.all(np.diff(x) >= 0) and len(x) == len(t) + 2
    k = np.flatnonzero(np.isfinite(cur))
    assert len(k) == 2 and np.all(x[k] == 3.5) and set(cur[k]) == {-1.0, 101.0}
    assert np.allclose(yy[k], np.interp(3.5, t, y))
    assert np.array_equal(np.delete(yy, k), y)


def test_summary_markdown_lists_nested_figures():
    md = S.summary_markdown({"coverage": {"pct": 99.71}, "collision": False, "name": "a|b"})
    assert "| coverage.pct | 99.71 |" in md and "| collision | no |" in md and "a/b" in md
