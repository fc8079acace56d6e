"""Mission check 3 (issue guidance): pipeline inspection in U-shape along the example pipeline,
full dynamics. Thresholds of the issue: lateral RMS error <= 0.15 m (link 3, the body point
that straddles the pipe, against the pipe axis: intended offset 0), >= 90% coverage of the
pipe's upper half (tube faces with an upward outward normal), no collision.

The mission flies with a seeded Gauss-Markov current across the pipe (mean 0.05 m/s): without
a disturbance the model feed-forward tracks the reference to the millimetre and the lateral
check could not fail."""

import json
import math

import numpy as np
import pytest

from seasnake.world.coverage import CameraModel
from seasnake.world.terrain import load_terrain_file
from seasnake.paths import TERRAIN_DIR
from seasnake.sim.pipeline import (
    UTurnReference,
    _horizontal_offsets,
    camera_geometry,
    pipeline_shape,
    upper_half_faces,
)

# The full mission (check 3) runs through the mission runner: tests/mission/test_examples.py.


def test_inspection_shape_centres_the_pipe_at_45_deg(robot):
    shape = pipeline_shape(robot)
    assert np.all(np.abs(shape) <= np.radians(80.0))
    g = camera_geometry(robot, shape)
    assert g["elevation_deg"] == pytest.approx(45.0, abs=1.0)
    # the pipe surface lies within the camera's range window, and near enough that a face
    # seen at the 60 deg incidence limit still meets the 5 mm/px resolution
    cam = CameraModel()
    r_at_60 = cam.max_footprint_m_per_px * cam.focal_px * math.cos(math.radians(cam.max_incidence_deg))
    assert cam.min_range_m < g["range_m"] - 0.25 and g["range_m"] + 0.25 < min(cam.max_range_m, r_at_60)


def test_uturn_reference_puts_the_head_on_both_sides():
    track = np.column_stack([np.linspace(0.0, 10.0, 21), np.zeros(21), np.full(21, 17.0)])
    ref = UTurnReference(track, 0.1, overrun_m=2.0, turn_s=50.0)
    x_out = ref.attitude(10.0)[:, 0]
    x_back = ref.attitude(ref.pass_s + ref.turn_s + 10.0)[:, 0]
    np.testing.assert_allclose(x_out, [0.0, 1.0, 0.0], atol=1e-12)  # east of a northward pass
    np.testing.assert_allclose(x_back, [0.0, -1.0, 0.0], atol=1e-12)
    # halfway through the turn the head points beyond the pipe end (north), not back over it
    np.testing.assert_allclose(ref.attitude(ref.pass_s + 25.0)[:, 0], [1.0, 0.0, 0.0], atol=1e-9)
    p_turn, v_turn = ref.at(ref.pass_s + 10.0)
    np.testing.assert_allclose(p_turn, [12.0, 0.0, 17.0])
    assert not np.any(v_turn)
    p_back, v_back = ref.at(ref.pass_s + ref.turn_s + 20.0)
    np.testing.assert_allclose(p_back, [10.0, 0.0, 17.0], atol=1e-9)
    np.testing.assert_allclose(v_back, [-0.1, 0.0, 0.0], atol=1e-12)
    for R in (ref.attitude(t) for t in np.linspace(0.0, ref.duration_s, 37)):
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_horizontal_offsets_against_a_bent_line():
    centre = np.array([[0.0, 0.0, 5.0], [10.0, 0.0, 5.0], [20.0, 10.0, 5.0]])
    pts = np.array([[5.0, 0.3, 9.0], [5.0, -0.2, 0.0], [15.0, 5.0 - 1.0, 5.0]])
    d, u = _horizontal_offsets(pts, centre)
    np.testing.assert_allclose(d, [0.3, -0.2, -math.sqrt(0.5)], atol=1e-12)  # starboard positive
    np.testing.assert_allclose(u, [0.5, 0.5, 1.45], atol=1e-12)


def test_upper_half_is_half_the_tube():
    mesh = load_terrain_file(TERRAIN_DIR / "pipeline.ply", up="ned").mesh
    sidecar = json.loads((TERRAIN_DIR / "pipeline.json").read_text())
    faces = upper_half_faces(mesh, sidecar)
    assert np.all(mesh.face_normals[faces, 2] < 0)
    lo, hi = sidecar["pipe"]["face_index_range"]
    assert np.all((faces >= lo) & (faces < hi)) and len(faces) == (hi - lo) // 2
    # area: half the perimeter of the mesh's 24-gon ring times the 3D length of the axis
    centre = np.array(sidecar["centreline_ned_m"])
    r, m = 0.5 * sidecar["pipe_diameter_m"], sidecar["params"]["ring_segments"]
    length = np.linalg.norm(np.diff(centre, axis=0), axis=1).sum()
    half_perimeter = 0.5 * m * 2.0 * r * math.sin(math.pi / m)
    assert mesh.area_faces[faces].sum() == pytest.approx(half_perimeter * length, rel=0.01)
