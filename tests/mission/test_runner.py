"""The mission runner: planning before simulation, determinism, cancel, failure with the data
kept, continuity between segments, and the Recording's columns and units."""

import math
from pathlib import Path

import numpy as np
import pytest

from seasnake.guidance.errors import GuidanceError
from seasnake.mission.recording import COLUMNS, Recording, RecordingError
from seasnake.mission.errors import MissionRunError
from seasnake.mission.runner import run_mission
from seasnake.mission.settings import RunnerSettings
from seasnake.mission.world import World, resolve_terrain
from seasnake.mission.spec import parse_mission

REPO = Path(__file__).resolve().parents[2]


def mission(**kw):
    doc = {"version": 1, "name": "test", "start": {"position_ned_m": [0.0, 0.0, 20.0]}, "seed": 1}
    doc.update(kw)
    return parse_mission(doc)


WAYPOINTS = dict(
    current={"speed_m_s": 0.1, "std_m_s": 0.05, "time_constant_s": 20.0, "direction_horizontal_deg": 90.0},
    segments=[{"type": "waypoints", "points_ned_m": [[0, 0, 20], [12, 0, 20], [12, 6, 21]], "speed_m_s": 0.4}],
)


@pytest.fixture(scope="module")
def waypoint_run(robot):
    return run_mission(mission(**WAYPOINTS), robot=robot)


def test_same_seed_gives_an_identical_recording(robot, waypoint_run):
    again = run_mission(mission(**WAYPOINTS), robot=robot)
    assert again.status == waypoint_run.status == "completed"
    for c in COLUMNS:
        np.testing.assert_array_equal(again.recording[c.name], waypoint_run.recording[c.name], err_msg=c.name)
    other = run_mission(mission(**{**WAYPOINTS, "seed": 2}), robot=robot)
    assert not np.array_equal(other.recording["p_n"][-50:], waypoint_run.recording["p_n"][-50:])


def test_recording_has_every_column_with_units_and_round_trips(tmp_path, waypoint_run):
    rec = waypoint_run.recording
    assert [c.name for c in rec.columns] == [c.name for c in COLUMNS]
    n = len(rec)
    assert n > 100
    # the record period, and the segment's last state kept as the last row
    assert np.allclose(np.diff(rec.t)[:-1], 0.2, atol=1e-9) and 0 < np.diff(rec.t)[-1] <= 0.2 + 1e-9
    assert rec["thrust"].shape == (n, 12) and rec["q_joints"].shape == (n, 8)
    assert np.allclose(np.linalg.norm(rec["quat_nb"], axis=1), 1.0, atol=1e-9)
    units = {name: unit for name, unit, _ in rec.flat()}
    assert units["p_n.e"] == "m" and units["nu_ang.r"] == "rad/s" and units["thrust.t7"] == "N"
    # the path was followed: the last row is near the last waypoint, cross-track was measured
    assert np.linalg.norm(rec["p_n"][-1] - [12, 6, 21]) < 3.5
    assert np.isfinite(rec["cross_track"]).all()
    assert np.isnan(rec["standoff_error"]).all()  # not a wall segment: NaN, never 0
    back = Recording.load_npz(rec.save_npz(tmp_path / "r.npz"))
    for c in COLUMNS:
        np.testing.assert_array_equal(back[c.name], rec[c.name])
    assert back.summary == rec.summary and back.events == rec.events and back.meta == rec.meta


def test_summary_figures_follow_from_the_recording(waypoint_run):
    s, rec = waypoint_run.summary, waypoint_run.recording
    assert s["duration_s"] == pytest.approx(rec.t[-1])
    path = np.sum(np.linalg.norm(np.diff(rec["p_n"], axis=0), axis=1))
    assert s["distance_m"] == pytest.approx(path)
    assert 12 + 6 - 2 * 3 < s["distance_m"] < 12 + 6.1 + 4  # the legs' length, less the acceptance circles
    ct = rec["cross_track"]
    assert s["cross_track_rms_m"] == pytest.approx(math.sqrt(np.mean(ct**2)))
    assert s["energy_J"] > 0 and s["thrust_impulse_Ns"] > 0
    assert s["collisions"] == 0 and s["min_clearance_m"] is None  # no terrain
    kinds = [e.kind for e in rec.events]
    assert kinds[0] == "segment_start" and kinds[-1] == "segment_end"


def test_summary_energy_follows_the_power_model_of_the_robot_file(robot, waypoint_run):
    """energy_J is the ideal actuator-disk energy of the recorded thrust (A and rho from the
    robot file); electrical energy = propulsive / efficiency + hotel load x duration; the means
    are the energies over the duration; the assumptions are the robot file's [power]."""
    s, rec = waypoint_run.summary, waypoint_run.recording
    pw, rho = robot.spec.power, robot.spec.environment.water_density_kg_m3
    A = math.pi * pw.propeller_diameter_m**2 / 4
    P = (np.abs(rec["thrust"]) ** 1.5).sum(axis=1) / math.sqrt(2 * rho * A)
    assert s["energy_J"] == pytest.approx(np.trapezoid(P, rec.t), rel=1e-9)
    assert s["hotel_energy_J"] == pytest.approx(pw.hotel_load_w * s["duration_s"], rel=1e-9)
    assert s["electrical_energy_J"] == pytest.approx(s["energy_J"] / pw.thruster_efficiency + s["hotel_energy_J"], rel=1e-9)
    assert s["electrical_power_mean_W"] == pytest.approx(s["electrical_energy_J"] / s["duration_s"])
    assert s["propulsive_power_mean_W"] == pytest.approx(s["energy_J"] / s["duration_s"])
    assert s["power_assumptions"] == {
        "thruster_efficiency": 0.4, "hotel_load_w": 100.0, "propeller_diameter_m": 0.10, "battery_wh": 1200.0,
        "water_density_kg_m3": 1025.0,
    }
    assert not any("battery" in w for w in s["warnings"])  # a 30 s mission in a 1.2 kWh battery


def test_a_mission_beyond_the_battery_of_the_robot_file_gets_a_warning(tmp_path):
    """A robot file with a 0.05 Wh (180 J) battery: the 100 W hotel load alone empties it in
    1.8 s of a 5 s mission: a warning event at that time, in the summary's warnings, naming the
    electrical energy and the battery in Wh. Without battery_wh there is no warning."""
    from importlib import resources

    text = (resources.files("seasnake.robot") / "robots" / "eely500.toml").read_text(encoding="utf-8")
    assert text.count("battery_wh = 1200.0") == 1
    tiny, none = tmp_path / "tiny.toml", tmp_path / "none.toml"
    tiny.write_text(text.replace("battery_wh = 1200.0", "battery_wh = 0.05"), encoding="utf-8")
    none.write_text(text.replace("battery_wh = 1200.0", ""), encoding="utf-8")
    joy = [{"type": "joystick", "duration_s": 5.0, "schedule": [{"t_start_s": 0, "t_end_s": 5, "surge": 0.5}]}]

    res = run_mission(mission(robot=str(tiny), segments=joy))
    s = res.summary
    assert res.status == "completed" and s["power_assumptions"]["battery_wh"] == 0.05
    warn = [e for e in res.recording.events if e.kind == "warning" and "battery" in e.message]
    assert len(warn) == 1 and warn[0].message in s["warnings"]
    assert f"{s['electrical_energy_J'] / 3600:.4g} Wh" in warn[0].message and "0.05 Wh" in warn[0].message
    assert s["electrical_energy_J"] > 0.05 * 3600
    assert 0.0 < warn[0].t_s <= 180.0 / 100.0 + 1e-9  # the hotel load alone takes 1.8 s

    res = run_mission(mission(robot=str(none), segments=joy))
    assert res.summary["power_assumptions"]["battery_wh"] is None
    assert not any("battery" in w for w in res.summary["warnings"])


def test_cancel_keeps_what_was_recorded(robot):
    seen = []

    def progress(p):
        seen.append(p)

    spec = mission(segments=[{"type": "joystick", "duration_s": 60.0, "schedule": [{"t_start_s": 0, "t_end_s": 60, "surge": 1.0}]}])
    res = run_mission(spec, robot=robot, progress=progress, cancel=lambda: bool(seen) and seen[-1].sim_time_s >= 10.0)
    assert res.status == "cancelled" and res.reason == "cancelled"
    assert 10.0 <= res.last_good_time_s <= 11.0
    assert res.recording.t[-1] == res.last_good_time_s
    assert res.recording.events[-1].kind == "cancelled"
    assert all(0.0 <= p.fraction <= 1.0 for p in seen)
    assert [p.fraction for p in seen] == sorted(p.fraction for p in seen)


def test_a_failing_segment_ends_the_run_as_failed_with_the_data_so_far(robot):
    """The second segment pushes the head past the guard's divergence limit (set between what
    the gentle first segment and full surge reach): status failed, the reason names the segment,
    the first segment's data is kept."""
    spec = mission(segments=[
        {"type": "joystick", "duration_s": 8.0, "schedule": [{"t_start_s": 0, "t_end_s": 8, "surge": 0.1}]},
        {"type": "joystick", "duration_s": 30.0, "schedule": [{"t_start_s": 0, "t_end_s": 30, "surge": 1.0}]},
    ])
    res = run_mission(spec, robot=robot, settings=RunnerSettings(divergence_speed_m_s=0.3))
    assert res.status == "failed"
    assert res.reason.startswith("segments[1] (joystick)") and "diverged" in res.reason
    seg = res.recording["segment"]
    assert set(seg) == {0.0, 1.0}
    assert res.recording.t[seg == 0][-1] == pytest.approx(8.0, abs=0.03)
    assert 8.0 < res.last_good_time_s < 38.0
    assert res.summary["status"] == "failed" and res.summary["reason"] == res.reason


PIPE_CROSSING = dict(
    # across the pipe at n = -20 m (axis at e = -0.36 m, 19.87 m deep, top 19.62 m), 1.7 m above
    # the seabed: the straight line passes the pipe top 1.1 m off, less than the margin
    terrain="terrain/pipeline.ply",
    start={"position_ned_m": [-20.0, -5.36, 18.3], "yaw_deg": 90.0},
    segments=[{"type": "transit", "goal": {"position_ned_m": [-20.0, 7.64, 18.3], "yaw_deg": 90.0},
               "margin_m": 1.2, "time_limit_s": 20.0, "speed_m_s": 0.3}],
)


@pytest.fixture(scope="module")
def transit_run(robot):
    return run_mission(mission(**PIPE_CROSSING), robot=robot, base_dir=REPO)


def test_a_transit_is_planned_before_the_flight_and_flown_around_the_obstacle(robot, transit_run):
    """OMPL runs at planning time (the plan holds the path and its LOS waypoints); the robot
    flies it to the goal past the pipe the straight line comes too close to, without a collision."""
    from seasnake.mission.plan import TransitPlan
    from seasnake.world.planning import pose_to_configuration

    spec = mission(**PIPE_CROSSING)
    world = resolve_terrain(spec, REPO)
    col = world.collider(robot)
    start = np.array([-20.0, -5.36, 18.3, math.pi / 2, 0.0])
    goal = np.array([-20.0, 7.64, 18.3, math.pi / 2, 0.0])
    line = [start + t * (goal - start) for t in np.linspace(0.0, 1.0, 60)]
    assert min(col.clearance(pose_to_configuration(robot, p)).distance_m for p in line) < 1.2

    res = transit_run
    assert res.status == "completed", res.reason
    ps = res.plan.segments[0]
    assert isinstance(ps.plan, TransitPlan)
    np.testing.assert_array_equal(ps.plan.start, start)
    assert ps.duration_s == pytest.approx(ps.plan.planned.length_m / 0.3)
    assert res.recording.meta["paths_ned"][0] == ps.path_ned.tolist()
    rec = res.recording
    assert np.linalg.norm(rec["p_n"][-1] - goal[:3]) < 2.0  # inside the last acceptance radius
    # the plan keeps the margin where the straight line does not (its LOS waypoints are the
    # planned poses thinned); the flight, which tracks it with some error, touches nothing
    planned = ps.plan.planned.poses
    assert min(col.clearance(robot.configuration(p[:3], p[3:7], robot.straight())).distance_m for p in planned) >= 1.2
    assert all(any(np.allclose(w, p[:3]) for p in planned) for w in ps.path_ned)
    s = res.summary
    assert s["collisions"] == 0 and s["min_clearance_m"] > 0.0
    assert any(e.kind == "info" and "OMPL transit path" in e.message for e in rec.events)
    assert not any(e.kind == "warning" for e in rec.events)  # started where it was planned to


def test_a_transit_start_is_checked_at_planning_time(robot):
    """The first segment ends 1 m above the seabed; the transit that follows keeps a 1.5 m
    margin, so its planned start is invalid: refused before anything is simulated. After a
    joystick segment (an end known only once flown) a transit cannot be planned: refused too."""
    called = []
    spec = parse_mission({
        "version": 1, "terrain": "terrain/pipeline.ply", "start": {"position_ned_m": [-20.0, -5.0, 19.0]},
        "segments": [
            {"type": "waypoints", "points_ned_m": [[-20, -5, 19], [-14, -5, 19]]},
            {"type": "transit", "goal": {"position_ned_m": [0.0, -5.0, 15.0]}, "margin_m": 1.5, "time_limit_s": 1.0},
        ],
    })
    with pytest.raises(MissionRunError, match=r"segments\[1\] \(transit\): start pose"):
        run_mission(spec, robot=robot, base_dir=REPO, progress=called.append)
    spec = parse_mission({
        "version": 1, "terrain": "terrain/pipeline.ply", "start": {"position_ned_m": [-20.0, -5.0, 15.0]},
        "segments": [
            {"type": "joystick", "duration_s": 8.0},
            {"type": "transit", "goal": {"position_ned_m": [0.0, -5.0, 15.0]}},
        ],
    })
    with pytest.raises(MissionRunError, match=r"segments\[1\] \(transit\): follows a joystick segment"):
        run_mission(spec, robot=robot, base_dir=REPO, progress=called.append)
    assert called == []


def test_divergence_is_a_failure_with_the_last_good_time(robot):
    """The guard's divergence limit (here set below what full surge reaches) stops the loop."""
    spec = mission(segments=[{"type": "joystick", "duration_s": 30.0, "schedule": [{"t_start_s": 0, "t_end_s": 30, "surge": 1.0}]}])
    from seasnake.mission import runner

    res = runner.run_mission(spec, robot=robot, settings=RunnerSettings(divergence_speed_m_s=0.3))
    assert res.status == "failed" and "diverged" in res.reason
    assert 0.0 < res.last_good_time_s < 30.0
    assert np.linalg.norm(res.recording["nu_lin"][-1]) <= 0.3 + 0.1


def test_segments_continue_from_the_previous_state_and_joint_schedule_applies(robot):
    spec = mission(
        joint_schedule=[{"time_s": 10.0, "shape": [0, 30, 0, 0, 0, 0, 0, 0]}],
        segments=[
            {"type": "joystick", "duration_s": 8.0, "schedule": [{"t_start_s": 0, "t_end_s": 8, "surge": 1.0}]},
            {"type": "joystick", "duration_s": 12.0},
        ],
    )
    rec = run_mission(spec, robot=robot).recording
    seg = rec["segment"]
    k = int(np.argmax(seg == 1))
    # no jump at the join: position continuous, velocity carried over (still moving)
    assert np.linalg.norm(rec["p_n"][k] - rec["p_n"][k - 1]) < 0.05
    assert rec["nu_lin"][k, 0] > 0.2
    # joint 1 yaw goes to 30 deg after t = 10 s (the joint PD tracks the schedule)
    assert abs(rec["q_joints"][rec.t < 9.5, 1]).max() < math.radians(1.0)
    assert rec["q_joints"][-1, 1] == pytest.approx(math.radians(30.0), abs=math.radians(1.5))


def test_bad_segments_are_rejected_before_simulation(robot):
    called = []
    # a waypoint inside the seabed of the pipeline terrain
    spec = parse_mission({
        "version": 1, "terrain": "terrain/pipeline.ply",
        "segments": [{"type": "waypoints", "points_ned_m": [[-20, -5, 15], [-10, -5, 22]]}],
    })
    with pytest.raises(GuidanceError) as exc:
        run_mission(spec, robot=robot, base_dir=REPO, progress=called.append)
    assert "segments[0] (waypoints): leg[0]" in str(exc.value) and "inside the terrain" in str(exc.value)
    # a transit goal below the seabed (no collision there: the robot would be buried, not touching)
    spec = parse_mission({
        "version": 1, "terrain": "terrain/pipeline.ply",
        "segments": [{"type": "transit", "goal": {"position_ned_m": [-20.0, 10.0, 25.0]}}],
    })
    with pytest.raises(GuidanceError, match=r"segments\[0\] \(transit\).*goal.position_ned_m.*inside the terrain"):
        run_mission(spec, robot=robot, base_dir=REPO, progress=called.append)
    # wall mapping on a terrain without a wall
    spec = parse_mission({"version": 1, "terrain": "terrain/pipeline.ply", "segments": [{"type": "wall_mapping"}]})
    with pytest.raises(MissionRunError, match=r"segments\[0\] \(wall_mapping\).*sidecar"):
        run_mission(spec, robot=robot, base_dir=REPO, progress=called.append)
    # a lawnmower area narrower than one line spacing
    spec = parse_mission({
        "version": 1, "terrain": "terrain/pipeline.ply",
        "segments": [{"type": "lawnmower", "polygon_ne_m": [[0, 0], [10, 0], [10, 0.5], [0, 0.5]], "altitude_m": 3.0}],
    })
    with pytest.raises(GuidanceError, match=r"segments\[0\] \(lawnmower\)"):
        run_mission(spec, robot=robot, base_dir=REPO, progress=called.append)
    # a missing terrain file names the field
    spec = parse_mission({"version": 1, "terrain": "no/such.ply", "segments": [{"type": "joystick", "duration_s": 1}]})
    with pytest.raises(MissionRunError, match="terrain: file 'no/such.ply' not found"):
        resolve_terrain(spec, REPO)
    assert called == []  # nothing was simulated


def test_recording_rejects_inconsistent_columns():
    n = 3
    data = {c.name: np.zeros((n,) if not c.components else (n, c.width)) for c in COLUMNS}
    data["thrust"] = np.zeros((n, 11))
    with pytest.raises(RecordingError, match="'thrust'"):
        Recording(data)


def test_inside_terrain_votes_over_upward_rays():
    """Below the seabed, inside the pipe and inside the wall's rock are 'inside'; water above,
    beside the wall and under its overhang is not. Under the embedded pipe the seabed is cut
    away (a gap in the surface): a single vertical ray meets the pipe's underside from the
    water side there, the tilted rays meet the seabed from below and outvote it."""
    from seasnake.world.terrain import load_terrain_file

    pipe = World(load_terrain_file(REPO / "terrain" / "pipeline.ply", up="ned"))
    # pipe axis at (0, 0, 19.67), radius 0.25; seabed near 20 m
    got = pipe.inside(np.array([[0, 0, 25.0], [0, 0, 19.5], [0, 0, 19.3], [-10, -5, 22.0], [-10, -5, 15.0]]))
    assert got.tolist() == [True, True, False, True, False]
    wall = World(load_terrain_file(REPO / "terrain" / "steep_wall.ply", up="ned"))
    # at n = 0 the face is at e = 0.19 m (5 m deep) and e = 0.45 m (8 m: it overhangs); seabed 30 m
    got = wall.inside(np.array([[0, -2.5, 5.0], [0, 3.0, 5.0], [0, 0.3, 8.0], [0, 1.0, 8.0], [0, -4.0, 31.0], [0, -4.0, 29.0]]))
    assert got.tolist() == [False, True, False, True, True, False]
