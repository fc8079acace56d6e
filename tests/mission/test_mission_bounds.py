"""Bounds a mission must keep (issue 11, item 4; ``mission.bounds``): each limit refused with
its field named, the limit itself accepted, the limits in the JSON Schema, the estimates
agreeing with the planner and with the numbers they copy, and the planned durations checked
when the terrain gives a pattern its size."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from seasnake.mission import bounds as B
from seasnake.mission.recording import COLUMNS
from seasnake.mission.errors import MissionRunError
from seasnake.mission.plan import check_plan_bounds, plan_mission
from seasnake.mission.settings import RunnerSettings
from seasnake.mission.world import resolve_terrain
from seasnake.paths import REPO_DIR
from seasnake.mission.spec import MissionError, json_schema, load_mission, parse_mission

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
EXAMPLES = sorted(MISSIONS.glob("*.yaml"))


def doc(*segments, **changes) -> dict:
    return {"version": 1, "segments": list(segments) or [{"type": "joystick", "duration_s": 10.0}], **changes}


def joystick(duration_s: float, **kw) -> dict:
    return {"type": "joystick", "duration_s": duration_s, **kw}


def square(side: float) -> list[list[float]]:
    return [[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]]


def problems(d) -> dict[str, str]:
    with pytest.raises(MissionError) as info:
        parse_mission(d, "test.yaml")
    return {p: m for p, m, _ in info.value.problems}


def refused(d, path: str, *words: str) -> str:
    """The one problem at ``path`` (or below it); its message holds ``words``."""
    found = {p: m for p, m in problems(d).items() if p.startswith(path)}
    assert found, (path, problems(d))
    msg = " ".join(found.values())
    for w in words:
        assert w in msg, (w, msg)
    return msg


CASES = {
    "joystick duration_s": (doc(joystick(1e12)), "segments.0.joystick.duration_s", "21600"),
    "joystick command end": (doc(joystick(10.0, schedule=[{"t_start_s": 0, "t_end_s": 1e9}])),
                             "segments.0.joystick.schedule.0.t_end_s"),
    "joystick schedule size": (doc(joystick(3000.0, schedule=[{"t_start_s": i, "t_end_s": i + 0.5} for i in range(1001)])),
                               "segments.0.joystick.schedule", "1000"),
    "waypoint count": (doc({"type": "waypoints", "points_ned_m": [[i, 0, 5] for i in range(1001)]}),
                       "segments.0.waypoints.points_ned_m", "1000"),
    "waypoint coordinate": (doc({"type": "waypoints", "points_ned_m": [[0, 0, 5], [2e4, 0, 5]]}),
                            "segments.0.waypoints.points_ned_m.1.0", "10000"),
    "waypoint time": (doc({"type": "waypoints", "points_ned_m": [[-5e3, 0, 5], [5e3, 0, 5]], "speed_m_s": 0.1}),
                      "segments.0.waypoints", "points_ned_m", "100000 s"),
    "lawnmower 30 km": (doc({"type": "lawnmower", "polygon_ne_m": square(3e4)}), "segments.0.lawnmower.polygon_ne_m"),
    "lawnmower area": (doc({"type": "lawnmower", "polygon_ne_m": square(2e3)}),
                       "segments.0.lawnmower.polygon_ne_m", "area", "4e+06 m^2"),
    "lawnmower corners": (doc({"type": "lawnmower", "polygon_ne_m": [[math.cos(a) * 10, math.sin(a) * 10]
                                                                    for a in [2 * math.pi * k / 101 for k in range(101)]]}),
                          "segments.0.lawnmower.polygon_ne_m", "100"),
    "lawnmower time": (doc({"type": "lawnmower", "polygon_ne_m": square(900.0)}), "segments.0.lawnmower",
                       "polygon_ne_m", "223.1 h"),
    "lawnmower overlap 0.99": (doc({"type": "lawnmower", "polygon_ne_m": square(100.0), "overlap": 0.99}),
                               "segments.0.lawnmower", "polygon_ne_m"),
    "wall width": (doc({"type": "wall_mapping", "width_m": 5000.0}), "segments.0.wall_mapping.width_m", "1000"),
    "wall stand-off": (doc({"type": "wall_mapping", "standoff_m": 1e6}), "segments.0.wall_mapping.standoff_m"),
    "transit budget": (doc({"type": "transit", "goal": {}, "time_limit_s": 1e9}), "segments.0.transit.time_limit_s", "300"),
    "transit goal": (doc({"type": "transit", "goal": {"position_ned_m": [0, -1e7, 5]}}),
                     "segments.0.transit.goal.position_ned_m.1"),
    "pipeline height": (doc({"type": "pipeline", "height_above_top_m": 1e5}), "segments.0.pipeline.height_above_top_m"),
    "total time": (doc(*[joystick(5 * 3600.0)] * 3), "segments", "segments.2.duration_s", "43200 s"),
    "segment count": (doc(*[joystick(1.0)] * 101), "segments", "100"),
    "joint schedule size": (doc(joint_schedule=[{"time_s": i, "shape": "U"} for i in range(1001)]), "joint_schedule", "1000"),
    "joint change time": (doc(joint_schedule=[{"time_s": 1e9, "shape": "U"}]), "joint_schedule.0.time_s"),
    "start position": (doc(start={"position_ned_m": [0, 0, 1e9]}), "start.position_ned_m.2"),
    "name length": (doc(name="n" * 201), "name"),
    "terrain length": (doc(terrain="../" * 100), "terrain", "256"),
    "robot length": (doc(robot="r" * 257), "robot", "256"),
    "failed thrusters": (doc(failed_thrusters=list(range(65))), "failed_thrusters"),
    "current std": (doc(current={"std_m_s": 1e9}), "current.std_m_s"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_mission_past_a_bound_is_refused_naming_the_field(case):
    d, path, *words = CASES[case]
    refused(d, path, *words)


def test_the_limits_themselves_are_accepted():
    parse_mission(doc(joystick(B.MAX_SEGMENT_DURATION_S), joystick(B.MAX_SEGMENT_DURATION_S)))  # 12 h in all
    refused(doc(*[joystick(B.MAX_SEGMENT_DURATION_S)] * 2, joystick(1.0)), "segments", "segments.2.duration_s")
    parse_mission(doc(joystick(100.0, schedule=[{"t_start_s": i * 0.1, "t_end_s": i * 0.1 + 0.05}
                                                for i in range(B.MAX_SCHEDULE_ENTRIES)])))
    parse_mission(doc({"type": "waypoints", "points_ned_m": [[i, 0, 5] for i in range(B.MAX_WAYPOINTS)]}))
    parse_mission(doc(*[joystick(1.0)] * B.MAX_SEGMENTS))
    # 300 m x 300 m at 4 m altitude, no overlap, 1 m/s: 16070 s of lines (5.6 m apart) fit in 6 h
    parse_mission(doc({"type": "lawnmower", "polygon_ne_m": square(300.0), "altitude_m": 4.0, "overlap": 0.0, "speed_m_s": 1.0}))
    # the area limit (1 km^2) is the first check; the time limit binds before it in practice
    refused(doc({"type": "lawnmower", "polygon_ne_m": square(1000.0), "altitude_m": 4.0, "overlap": 0.0, "speed_m_s": 1.0}),
            "segments.0.lawnmower", "49.6 h")
    parse_mission(doc(start={"position_ned_m": [B.MAX_COORDINATE_M, -B.MAX_COORDINATE_M, B.MAX_COORDINATE_M]}))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_examples_keep_the_bounds_with_room(path):
    spec = load_mission(path)
    total = sum(B.segment_time_s(s)[0] for s in spec.segments)
    assert total < B.MAX_MISSION_DURATION_S / 10
    assert B.run_memory_bytes(total) < B.MAX_RUN_MEMORY_BYTES / 10


def test_the_schema_documents_the_limits():
    schema = json_schema()
    d = schema["$defs"]
    assert d["JoystickSegment"]["properties"]["duration_s"]["maximum"] == B.MAX_SEGMENT_DURATION_S
    assert d["JoystickSegment"]["properties"]["schedule"]["maxItems"] == B.MAX_SCHEDULE_ENTRIES
    assert d["WaypointsSegment"]["properties"]["points_ned_m"]["maxItems"] == B.MAX_WAYPOINTS
    assert d["LawnmowerSegment"]["properties"]["polygon_ne_m"]["maxItems"] == B.MAX_POLYGON_VERTICES
    assert "m^2" in d["LawnmowerSegment"]["properties"]["polygon_ne_m"]["description"]
    assert d["WallMappingSegment"]["properties"]["width_m"]["maximum"] == B.MAX_WALL_WIDTH_M
    assert d["TransitSegment"]["properties"]["time_limit_s"]["maximum"] == B.MAX_PLANNING_TIME_S
    seg = schema["properties"]["segments"]
    assert seg["maxItems"] == B.MAX_SEGMENTS and "43200" in seg["description"] and "GiB" in seg["description"]
    terrain = schema["properties"]["terrain"]
    assert [t.get("maxLength") for t in terrain["anyOf"]] == [B.MAX_REFERENCE_LENGTH, None]
    assert "stored terrain" in terrain["description"]
    text = json.dumps(schema)
    assert f'"maximum": {B.MAX_COORDINATE_M}' in text


def test_the_copied_numbers_match_their_sources():
    from seasnake.physics.simulator import DEFAULT_CONTROL_DT_S
    from seasnake.robot import build_model, eely500
    from seasnake.world.coverage import CameraModel

    assert B.RECORDING_ROW_FLOATS == sum(c.width for c in COLUMNS)
    assert B.CONTROL_DT_S == DEFAULT_CONTROL_DT_S and B.RECORD_PERIOD_S == RunnerSettings().record_period_s
    assert B.CAMERA_HFOV_DEG == CameraModel().hfov_deg
    r = build_model(eely500())
    assert B.control_row_floats(r.nq, r.nv, r.spec.n_thrusters, r.n_joints) == B.CONTROL_ROW_FLOATS


def test_the_memory_estimate_is_rows_times_columns_times_8():
    # 12 h: 2.16 M control steps x 80 floats + 216 k recording rows x 72 floats, 8 bytes each
    assert B.run_memory_bytes(43200.0, n_segments=0) == 8 * (2_160_000 * 80 + 216_000 * 72)
    assert B.run_memory_bytes(B.MAX_MISSION_DURATION_S) < B.MAX_RUN_MEMORY_BYTES  # time binds first for the EELY500
    fine = B.run_memory_bytes(B.MAX_MISSION_DURATION_S, record_period_s=0.02)
    assert fine > B.MAX_RUN_MEMORY_BYTES  # a 50 Hz recording of 12 h would not fit


def test_the_lawnmower_estimate_is_a_lower_bound_of_the_plan():
    spec = load_mission(MISSIONS / "seabed_lawnmower.yaml")
    world = resolve_terrain(spec, REPO_DIR)
    from seasnake.mission.resolve import FileResolver

    planned = plan_mission(spec, world, FileResolver().robot(spec)).segments[0].duration_s
    est, field = B.segment_time_s(spec.segments[0])
    assert field == "polygon_ne_m" and 0.7 * planned < est <= planned  # lines without the turns


def test_plan_checks_the_durations_only_the_terrain_gives():
    """A wall mapping's height comes from the terrain: overlap 0.99 on the demo wall passes the
    spec (one 120 s line) and is refused when planned (33.7 h of lines)."""
    from seasnake.mission.resolve import FileResolver

    spec = load_mission(MISSIONS / "demo_wall_mapping.yaml")
    data = spec.model_dump(mode="json")
    data["segments"][0]["overlap"] = 0.99
    fine = parse_mission(data)
    with pytest.raises(MissionRunError, match=r"segments\[0\] \(wall_mapping\): planned to take 1\d+ s .* over the limit of 21600 s"):
        plan_mission(fine, resolve_terrain(fine, REPO_DIR), FileResolver().robot(fine))


class _Planned:
    def __init__(self, k, duration_s):
        self.index, self.name, self.duration_s = k, f"segments[{k}] (joystick)", duration_s


def test_check_plan_bounds_sums_the_segments_and_applies_the_memory_cap(robot):
    ok = [_Planned(0, 6 * 3600.0), _Planned(1, 6 * 3600.0)]
    check_plan_bounds(ok, robot, RunnerSettings(), 0.02)
    with pytest.raises(MissionRunError, match=r"segments\[2\] \(joystick\): the mission is planned to take 43201 s"):
        check_plan_bounds(ok + [_Planned(2, 1.0)], robot, RunnerSettings(), 0.02)
    with pytest.raises(MissionRunError, match=r"segments\[0\] \(joystick\): planned to take 21601 s"):
        check_plan_bounds([_Planned(0, 21601.0)], robot, RunnerSettings(), 0.02)
    with pytest.raises(MissionRunError, match=r"segments: a run of 43200 s .* GiB .* over the cap of 2 GiB"):
        check_plan_bounds(ok, robot, RunnerSettings(record_period_s=0.02), 0.02)
