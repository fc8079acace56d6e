"""CSV and MCAP exports of a Recording: exact read-back of the CSV, and an MCAP whose topics,
schemas, counts and poses (NED forward kinematics converted to ENU) are checked with the
``mcap`` reader."""

import csv
import io
import json
import math

import numpy as np
import pinocchio as pin
import pytest
import trimesh
from mcap.reader import make_reader

from seasnake.mission.exports import (
    ExportError,
    csv_bytes,
    events_csv_bytes,
    mcap_bytes,
    state_schema,
    write_csv,
    write_mcap,
)
from seasnake.mission.recording import COLUMNS, Event, Recording

T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
YAW = math.radians(30.0)
SPEED = 0.5
DEPTH = 12.0


def line_recording(n=40, period_s=0.2, *, nan_pose_rows=()):
    """The head swims straight at SPEED along heading YAW at DEPTH, body straight except a
    bend at row 7; every other column gets distinct values; stand-off NaN in the first half."""
    t = np.arange(n) * period_s
    data = {}
    for k, c in enumerate(COLUMNS):
        shape = (n, c.width) if c.components else (n,)
        data[c.name] = (k + 1) * 0.1 + np.arange(np.prod(shape), dtype=float).reshape(shape) / 7.0
    data["t"] = t
    data["segment"] = (t >= t[n // 2]).astype(float)
    data["p_n"] = np.column_stack([SPEED * t * math.cos(YAW), SPEED * t * math.sin(YAW), np.full(n, DEPTH)])
    data["quat_nb"] = np.tile([math.cos(YAW / 2), 0.0, 0.0, math.sin(YAW / 2)], (n, 1))
    data["q_joints"] = np.zeros((n, 8))
    data["q_joints"][7] = [0.3, -0.2, 0.1, 0.4, -0.5, 0.2, 0.0, -0.1]
    data["standoff_error"][: n // 2] = np.nan
    data["clearance"][3] = np.inf
    for i in nan_pose_rows:
        data["p_n"][i] = np.nan
    events = (
        Event(0.0, "segment_start", "segment 0: transit", 0),
        Event(float(t[n // 2]), "segment_start", 'segment 1: "wall", mapping', 1),
        Event(float(t[n // 2]) + 0.05, "saturation", "thruster 3 saturated", 1),
        Event(float(t[-1]), "warning", "coverage below target", None),
    )
    return Recording(data, events=events, meta={"mission": "line", "seed": 7}, summary={"duration_s": float(t[-1]), "min_clearance_m": 1.5, "rms": np.float64(0.25)})


def read_mcap(blob):
    reader = make_reader(io.BytesIO(blob))
    msgs = [(s, c, m) for s, c, m in reader.iter_messages(log_time_order=False)]
    return reader, msgs


# -- CSV ------------------------------------------------------------------------------------


def test_csv_header_names_every_flat_column_with_its_unit():
    rec = line_recording()
    header = next(csv.reader(io.StringIO(csv_bytes(rec).decode())))
    flat = rec.flat()
    assert len(header) == len(flat) == sum(c.width for c in COLUMNS)
    assert header[0] == "t [s]" and "p_n.e [m]" in header and "thrust.t7 [N]" in header
    assert "alloc_error_moment.z [N m]" in header and "quat_nb.w [1]" in header
    assert header == [f"{name} [{unit}]" for name, unit, _ in flat]


def test_csv_reads_back_exactly(tmp_path):
    rec = line_recording()
    path = write_csv(rec, tmp_path / "recording.csv")
    rows = list(csv.reader(path.open(newline="")))[1:]
    assert len(rows) == len(rec)
    for j, (name, _, series) in enumerate(rec.flat()):
        for i, cell in enumerate(r[j] for r in rows):
            v = series[i]
            if np.isnan(v):
                assert cell == "", (name, i)
            else:
                assert float(cell) == v, (name, i)  # same bits: repr round-trips
    clearance = [r[[n for n, _, _ in rec.flat()].index("clearance")] for r in rows]
    assert clearance[3] == "inf"
    # numpy reads the empty fields as NaN
    arr = np.genfromtxt(path, delimiter=",", skip_header=1)
    want = np.column_stack([s for _, _, s in rec.flat()])
    np.testing.assert_array_equal(arr, want)


def test_events_csv():
    rec = line_recording()
    rows = list(csv.reader(io.StringIO(events_csv_bytes(rec).decode())))
    assert rows[0] == ["t [s]", "kind", "segment", "message"]
    assert len(rows) == 1 + len(rec.events)
    assert rows[2][1:] == ["segment_start", "1", 'segment 1: "wall", mapping']  # quoting survives
    assert float(rows[2][0]) == rec.events[1].t_s and rows[4][2] == ""


# -- MCAP -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def terrain():
    # a 2-triangle seabed patch 20 m below, given in NED
    v = np.array([[-10.0, -10.0, 20.0], [30.0, -10.0, 20.0], [30.0, 30.0, 21.0], [-10.0, 30.0, 21.0]])
    return trimesh.Trimesh(v, np.array([[0, 1, 2], [0, 2, 3]]), process=False)


@pytest.fixture(scope="module")
def exported(robot, terrain):
    rec = line_recording(nan_pose_rows=(11,))
    return rec, read_mcap(mcap_bytes(rec, robot=robot, terrain_mesh=terrain))


def test_mcap_topics_schemas_and_counts(exported):
    rec, (reader, msgs) = exported
    summary = reader.get_summary()
    by_topic = {c.topic: (summary.schemas[c.schema_id], c) for c in summary.channels.values()}
    assert {k: v[0].name for k, v in by_topic.items()} == {
        "/tf": "foxglove.FrameTransform",
        "/terrain": "foxglove.SceneUpdate",
        "/robot": "foxglove.SceneUpdate",
        "/track": "foxglove.SceneUpdate",
        "/seasnake/state": "seasnake.State",
        "/seasnake/events": "foxglove.Log",
    }
    assert all(s.encoding == "jsonschema" and json.loads(s.data)["type"] == "object" for s, _ in by_topic.values())
    assert all(c.message_encoding == "json" for _, c in by_topic.values())
    counts = {}
    for _, c, _ in msgs:
        counts[c.topic] = counts.get(c.topic, 0) + 1
    n_pose = len(rec) - 1  # row 11 has no finite pose
    assert counts == {"/tf": 6 * n_pose, "/terrain": 1, "/robot": 1, "/track": 1, "/seasnake/state": len(rec), "/seasnake/events": len(rec.events)}
    stats = summary.statistics
    assert stats.message_count == sum(counts.values())


def test_mcap_log_times_are_monotonic_and_mission_times(exported):
    rec, (_, msgs) = exported
    times = [m.log_time for _, _, m in msgs]
    assert times == sorted(times)
    state_t = [m.log_time for _, c, m in msgs if c.topic == "/seasnake/state"]
    np.testing.assert_array_equal(state_t, np.round(rec.t * 1e9).astype(np.int64))
    for _, c, m in msgs:
        if c.topic in ("/tf", "/seasnake/state", "/seasnake/events"):
            stamp = json.loads(m.data)["timestamp"]
            assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == m.log_time


def _tf(msgs, row_time_ns, child):
    for _, c, m in msgs:
        if c.topic == "/tf" and m.log_time == row_time_ns:
            d = json.loads(m.data)
            if d["child_frame_id"] == child:
                return d
    raise AssertionError(f"no /tf for {child} at {row_time_ns}")


def _quat_matrix(q):
    x, y, z, w = q["x"], q["y"], q["z"], q["w"]
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@pytest.mark.parametrize("row, frame", [(7, "link3"), (7, "camera"), (25, "link5"), (0, "link1")])
def test_mcap_pose_is_the_fk_pose_in_enu(exported, robot, row, frame):
    rec, (_, msgs) = exported
    q = np.concatenate([rec["p_n"][row], rec["quat_nb"][row][[1, 2, 3, 0]], rec["q_joints"][row]])
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    fid = robot.camera_frame_id if frame == "camera" else robot.link_frame_ids[int(frame[-1]) - 1]
    X = data.oMf[fid]
    d = _tf(msgs, int(round(rec.t[row] * 1e9)), frame)
    assert d["parent_frame_id"] == "world"
    tr = np.array([d["translation"][k] for k in "xyz"])
    np.testing.assert_allclose(tr, T @ X.translation, atol=1e-9)
    np.testing.assert_allclose(_quat_matrix(d["rotation"]), T @ X.rotation, atol=1e-9)


def test_mcap_straight_body_lies_behind_the_head_along_the_heading(exported, robot):
    # analytic: link i centre = head - s_i (cos yaw, sin yaw, 0) in NED, s_i the centre spacing
    rec, (_, msgs) = exported
    g = robot.spec.geometry
    L, lj = g.link_lengths_m, g.joint_module_length_m
    row = 20
    head = rec["p_n"][row]
    for i in range(5):
        s = sum(L[k] / 2 + lj + L[k + 1] / 2 for k in range(i))
        want_ned = head - s * np.array([math.cos(YAW), math.sin(YAW), 0.0])
        d = _tf(msgs, int(round(rec.t[row] * 1e9)), f"link{i + 1}")
        got = np.array([d["translation"][k] for k in "xyz"])
        np.testing.assert_allclose(got, [want_ned[1], want_ned[0], -want_ned[2]], atol=1e-9)
        # the link's forward axis points along the heading: north-east in ENU is (sin, cos, 0)
        np.testing.assert_allclose(_quat_matrix(d["rotation"])[:, 0], [math.sin(YAW), math.cos(YAW), 0.0], atol=1e-9)
        assert got[2] == pytest.approx(-DEPTH)  # 12 m deep is z = -12 in ENU


def test_mcap_terrain_in_enu(exported, terrain):
    _, (_, msgs) = exported
    (scene,) = [json.loads(m.data) for _, c, m in msgs if c.topic == "/terrain"]
    (ent,) = scene["entities"]
    assert ent["frame_id"] == "world" and ent["frame_locked"] is False
    (tri,) = ent["triangles"]
    pts = np.array([[p["x"], p["y"], p["z"]] for p in tri["points"]])
    np.testing.assert_array_equal(pts, np.asarray(terrain.vertices)[:, [1, 0, 2]] * [1, 1, -1])
    assert tri["indices"] == np.asarray(terrain.faces).ravel().tolist()
    # the seabed (positive depth) is below the world origin; the winding keeps the face normal
    # (T is a proper rotation): the NED normal turned by T is the ENU normal
    assert np.all(pts[:, 2] < 0)
    a, b, c = pts[tri["indices"][:3]]
    np.testing.assert_allclose(np.cross(b - a, c - a), T @ terrain.face_normals[0] * np.linalg.norm(np.cross(b - a, c - a)), atol=1e-9)


def test_mcap_robot_scene_locked_to_the_link_frames(exported, robot):
    _, (_, msgs) = exported
    (scene,) = [json.loads(m.data) for _, c, m in msgs if c.topic == "/robot"]
    ents = {e["id"]: e for e in scene["entities"]}
    assert set(ents) == {"link1", "link2", "link3", "link4", "link5", "camera"}
    for i in range(5):
        (cyl,) = ents[f"link{i + 1}"]["cylinders"]
        assert ents[f"link{i + 1}"]["frame_locked"] is True
        assert cyl["size"]["z"] == robot.spec.geometry.link_lengths_m[i]
        assert cyl["size"]["x"] == pytest.approx(2 * robot.spec.geometry.radius_m)
        # the cylinder's axis (its z) is turned onto the link's x axis
        np.testing.assert_allclose(_quat_matrix(cyl["pose"]["orientation"]) @ [0, 0, 1], [1, 0, 0], atol=1e-12)


def test_mcap_state_messages(exported):
    rec, (_, msgs) = exported
    states = [json.loads(m.data) for _, c, m in msgs if c.topic == "/seasnake/state"]
    assert len(states) == len(rec)
    for i in (0, 3, 30):
        s = states[i]
        for c in COLUMNS:
            a = rec[c.name][i]
            got = [s[c.name][k] for k in c.components] if c.components else [s[c.name]]
            want = [None if not np.isfinite(x) else float(x) for x in np.atleast_1d(a)]
            assert got == want, (c.name, i)
    assert states[0]["standoff_error"] is None and states[30]["standoff_error"] is not None
    assert states[3]["clearance"] is None  # inf has no JSON form either
    assert states[5]["p_n"]["e"] == rec["p_n"][5, 1]


def test_mcap_state_schema_carries_units(exported):
    rec, (reader, _) = exported
    summary = reader.get_summary()
    (ch,) = [c for c in summary.channels.values() if c.topic == "/seasnake/state"]
    units = json.loads(ch.metadata["units"])
    assert units == {name: unit for name, unit, _ in rec.flat()}
    schema = json.loads(summary.schemas[ch.schema_id].data)
    assert schema["properties"]["thrust"]["properties"]["t11"]["description"].endswith(", N")


def test_mcap_events_as_log(exported):
    rec, (_, msgs) = exported
    logs = [(m.log_time, json.loads(m.data)) for _, c, m in msgs if c.topic == "/seasnake/events"]
    assert [d["kind"] for _, d in logs] == [e.kind for e in rec.events]
    assert [d["level"] for _, d in logs] == [2, 2, 3, 3]
    assert logs[1][1]["message"] == rec.events[1].message and logs[1][1]["segment"] == 1
    assert logs[2][0] == int(round(rec.events[2].t_s * 1e9)) and logs[3][1]["segment"] is None


def test_mcap_summary_metadata_and_attachment(exported):
    rec, (reader, _) = exported
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert json.loads(meta["seasnake.summary"]["min_clearance_m"]) == 1.5
    assert json.loads(meta["seasnake.summary"]["rms"]) == 0.25
    assert json.loads(meta["seasnake.meta"]["seed"]) == 7
    (att,) = list(reader.iter_attachments())
    assert att.name == "recording_header.json" and att.media_type == "application/json"
    header = json.loads(att.data)
    assert [c["name"] for c in header["columns"]] == [c.name for c in COLUMNS]
    assert len(header["events"]) == len(rec.events)


def test_mcap_messages_match_their_schemas(exported):
    import jsonschema  # a test extra
    _, (reader, msgs) = exported
    schemas = reader.get_summary().schemas
    validators = {}
    for _, c, m in msgs:
        if c.topic not in validators:
            schema = json.loads(schemas[c.schema_id].data)
            jsonschema.Draft202012Validator.check_schema(schema)
            validators[c.topic] = jsonschema.Draft202012Validator(schema)
        validators[c.topic].validate(json.loads(m.data))
    assert len(validators) == 6


def test_mcap_tf_decimated_to_the_rate_limit(robot, tmp_path):
    rec = line_recording(n=101, period_s=0.01)  # 100 Hz
    path = write_mcap(rec, tmp_path / "r.mcap", robot=robot, max_rate_hz=20.0)
    _, msgs = read_mcap(path.read_bytes())
    tf_times = sorted({m.log_time for _, c, m in msgs if c.topic == "/tf"})
    assert len(tf_times) == 21  # every 5th row of 101
    assert np.all(np.diff(tf_times) >= 0.05e9 - 1)
    assert sum(c.topic == "/seasnake/state" for _, c, _ in msgs) == 101  # the series stay complete


def test_mcap_without_terrain_and_bad_input(robot):
    rec = line_recording(n=10)
    _, msgs = read_mcap(mcap_bytes(rec, robot=robot))
    assert not any(c.topic == "/terrain" for _, c, _ in msgs)
    with pytest.raises(ExportError, match="max_rate_hz"):
        mcap_bytes(rec, robot=robot, max_rate_hz=0.0)
    data = {k: v.copy() for k, v in rec.data.items()}
    data["t"][3] = data["t"][1]
    with pytest.raises(ExportError, match="row 3"):
        mcap_bytes(Recording(data), robot=robot)
    with pytest.raises(ExportError, match="terrain_mesh"):
        mcap_bytes(rec, robot=robot, terrain_mesh=object())


def test_state_schema_lists_every_column():
    props = state_schema(line_recording(n=10))["properties"]
    assert set(props) == {"timestamp"} | {c.name for c in COLUMNS}
