"""Mission files: examples validate, round trips, field-named errors (issue missions, spec part)."""

import json
from pathlib import Path

import pytest

from seasnake.mission.spec import MissionError, MissionSpec, dump_mission, json_schema, load_mission, parse_mission

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
EXAMPLES = sorted(MISSIONS.glob("*.yaml"))


def test_the_examples_are_there():
    names = {p.name for p in EXAMPLES}
    assert {"demo_wall_mapping.yaml", "pipeline_inspection.yaml", "seabed_lawnmower.yaml"} <= names
    assert len([n for n in names if n.startswith("thesis_")]) == 6


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_example_validates_and_round_trips(path):
    spec = load_mission(path)
    assert isinstance(spec, MissionSpec)
    for fmt in ("yaml", "json"):
        again = load_mission(dump_mission(spec, fmt), text=True)
        assert again == spec


def minimal(**changes):
    doc = {"version": 1, "segments": [{"type": "joystick", "duration_s": 10.0}]}
    doc.update(changes)
    return doc


def error_paths(doc) -> dict[str, str]:
    with pytest.raises(MissionError) as info:
        parse_mission(doc, "test.yaml")
    assert "test.yaml" in str(info.value)
    return {p: m for p, m, _ in info.value.problems}


def test_defaults_fill_everything():
    spec = parse_mission(minimal())
    assert spec.body_shape == "straight" and spec.seed == 0 and spec.current.speed_m_s == 0.0
    assert spec.start.position_ned_m == [0.0, 0.0, 10.0]


def test_wrong_version_is_named():
    assert set(error_paths(minimal(version=2))) == {"version"}


def test_unknown_segment_type_is_named():
    paths = error_paths(minimal(segments=[{"type": "somersault"}]))
    assert any(p.startswith("segments.0") for p in paths)


def test_negative_spacing_and_nan_waypoint_are_named():
    doc = minimal(segments=[
        {"type": "wall_mapping", "standoff_m": -1.0},
        {"type": "waypoints", "points_ned_m": [[0, 0, 5], [float("nan"), 0, 5]]},
    ])
    paths = error_paths(doc)
    assert "segments.0.wall_mapping.standoff_m" in paths
    assert any(p.startswith("segments.1.waypoints.points_ned_m.1.0") for p in paths)


def test_misspelt_key_and_bad_shape_are_named():
    paths = error_paths(minimal(seeed=3, body_shape=[0.0] * 7))
    assert "seeed" in paths
    assert any(p.startswith("body_shape") for p in paths)
    paths = error_paths(minimal(body_shape=[90.0] + [0.0] * 7))
    assert any(p.startswith("body_shape") for p in paths)


def test_joystick_out_of_range_and_reversed_window():
    doc = minimal(segments=[{"type": "joystick", "duration_s": 5.0,
                             "schedule": [{"t_start_s": 3.0, "t_end_s": 1.0, "surge": 1.5}]}])
    paths = error_paths(doc)
    assert "segments.0.joystick.schedule.0.surge" in paths
    assert any("schedule.0" in p for p in paths)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(MissionError, match="cannot read"):
        load_mission(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nsegments: [\n")
    with pytest.raises(MissionError, match="not valid YAML"):
        load_mission(bad)


def test_json_schema_names_the_segment_types():
    schema = json_schema()
    text = json.dumps(schema)
    for t in ("transit", "waypoints", "lawnmower", "wall_mapping", "pipeline", "joystick"):
        assert f'"{t}"' in text
    assert schema["properties"]["version"]["const"] == 1


def test_hydrodynamics_profile_override_reaches_the_robot():
    """A mission may fly the thesis's damping instead of the robot file's (issue 10)."""
    from seasnake.mission.resolve import FileResolver

    base = {"version": 1, "segments": [{"type": "joystick", "duration_s": 1.0, "schedule": [{"t_start_s": 0, "t_end_s": 1, "surge": 1.0}]}]}
    assert FileResolver().robot(parse_mission(base)).spec.hydrodynamics.profile == "physical"
    spec = parse_mission({**base, "hydrodynamics_profile": "thesis_eq260"})
    assert FileResolver().robot(spec).spec.hydrodynamics.profile == "thesis_eq260"
    with pytest.raises(MissionError, match="hydrodynamics_profile"):
        parse_mission({**base, "hydrodynamics_profile": "linear"})
