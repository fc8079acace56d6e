"""Terrain sidecars parsed once into typed facts: the bundled ones read as the generator wrote
them, and every malformed field is named with its file."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from seasnake.world.sidecar import SidecarError, load_sidecar, parse_sidecar

TERRAIN = Path(__file__).resolve().parents[2] / "terrain"


def doc(name: str) -> dict:
    return json.loads((TERRAIN / f"{name}.json").read_text())


def test_the_bundled_sidecars_read_as_written():
    raw = doc("steep_wall")
    wall = load_sidecar(TERRAIN / "steep_wall.json")
    assert wall.kind == "wall" and wall.pipe is None and wall.source == "steep_wall.json"
    assert (wall.wall.faces.start, wall.wall.faces.stop) == tuple(raw["face"]["face_index_range"])
    assert wall.top_depth_m == raw["top_depth_m"] and wall.seabed_depth_m == raw["seabed_depth_m"]
    np.testing.assert_array_equal(wall.wall.outward_normal_ned, raw["face"]["outward_normal_ned"])
    assert wall.wall.n_mid_m == 0.5 * sum(raw["face"]["n_range_m"])
    raw = doc("pipeline")
    pipe = load_sidecar(TERRAIN / "pipeline.json")
    assert pipe.kind == "pipeline" and pipe.wall is None and pipe.top_depth_m is None
    np.testing.assert_array_equal(pipe.pipe.centreline_ned_m, raw["centreline_ned_m"])
    assert pipe.pipe.diameter_m == raw["pipe_diameter_m"]
    assert pipe.as_dict() == raw


def test_as_dict_is_a_copy():
    side = parse_sidecar(doc("pipeline"), "pipeline.json")
    d = side.as_dict()
    d["pipe"]["face_index_range"] = [0, 1]
    assert side.as_dict()["pipe"]["face_index_range"] == doc("pipeline")["pipe"]["face_index_range"]


def test_face_range_mask():
    side = parse_sidecar(doc("steep_wall"), "w.json")
    m = side.wall.faces.mask(side.wall.faces.stop + 5)
    assert m.sum() == side.wall.faces.stop - side.wall.faces.start and not m[-1]


def broken(name, path, value):
    d = copy.deepcopy(doc(name))
    *head, last = path.split(".")
    cur = d
    for k in head:
        cur = cur[k]
    if value is KeyError:
        del cur[last]
    else:
        cur[last] = value
    return d


@pytest.mark.parametrize("name, path, value, message", [
    ("steep_wall", "face.outward_normal_ned", KeyError, "face.outward_normal_ned: missing"),
    ("steep_wall", "face.outward_normal_ned", [0.0, -2.0, 0.0], "face.outward_normal_ned: must be a unit vector"),
    ("steep_wall", "face.outward_normal_ned", [0.0, 1.0], r"face.outward_normal_ned: must have shape \(3\)"),
    ("steep_wall", "face.face_index_range", [10, 5], "face.face_index_range: must be .start, stop."),
    ("steep_wall", "face.face_index_range", [0.0, 5.0], "face.face_index_range: must be .start, stop."),
    ("steep_wall", "face.n_range_m", [20.0, -20.0], "face.n_range_m: must be increasing"),
    ("steep_wall", "top_depth_m", 40.0, "top_depth_m: must be above the seabed"),
    ("steep_wall", "seabed_depth_m", "deep", "seabed_depth_m: must be a finite number"),
    ("steep_wall", "face.east_profile_m", [[0.0, "x"]], "face.east_profile_m: must be an array of numbers"),
    ("pipeline", "centreline_ned_m", [[0.0, 0.0, 20.0]], "centreline_ned_m: needs at least 2 points"),
    ("pipeline", "centreline_ned_m", [[0.0, 0.0, float("nan")]] * 3, "centreline_ned_m: must hold finite numbers"),
    ("pipeline", "pipe_diameter_m", -0.5, "pipe_diameter_m: must be > 0"),
    ("pipeline", "pipe", KeyError, "pipe.face_index_range: missing"),
])
def test_a_malformed_field_is_named_with_the_file(name, path, value, message):
    with pytest.raises(SidecarError, match=rf"sidecar 'up.json': {message}"):
        parse_sidecar(broken(name, path, value), "up.json")


def test_a_document_of_neither_kind_or_not_an_object(tmp_path):
    with pytest.raises(SidecarError, match=r"neither 'face' \(a wall\) nor 'centreline_ned_m'"):
        parse_sidecar({"name": "x"}, "x.json")
    with pytest.raises(SidecarError, match="must be a JSON object"):
        parse_sidecar([1, 2], "x.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SidecarError, match="sidecar 'bad.json'.*not valid JSON"):
        load_sidecar(bad)
