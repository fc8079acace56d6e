"""Every example mission in missions/ validates and runs through the runner, and its summary
meets the thresholds of the guidance issue (mission checks 2 and 3; LOS tracking for the
lawnmower). The thesis cases are checked against the validation harness, a second path to the
same simulation. The full wall and pipeline missions are the long tests of the suite (about
1.5-2.5 min each on 2 cores); they replace the loop-level runs that tests/sim used to make."""

from pathlib import Path

import numpy as np
import pytest

from seasnake.mission.runner import run_mission
from seasnake.mission.spec import load_mission
from seasnake.validation.cases import Case, run_case

REPO = Path(__file__).resolve().parents[2]
MISSIONS = REPO / "missions"


def run_example(name, robot):
    return run_mission(load_mission(MISSIONS / name), base_dir=REPO, robot=robot)


def test_every_example_is_listed_here():
    assert sorted(p.name for p in MISSIONS.glob("*.yaml")) == sorted(
        ["demo_wall_mapping.yaml", "pipeline_inspection.yaml", "seabed_lawnmower.yaml"]
        + [f"thesis_{s}_{a}.yaml" for s in ("straight", "u") for a in ("surge", "sway", "heave")]
    )


@pytest.mark.parametrize("shape", ["straight", "U"])
@pytest.mark.parametrize("axis", ["surge", "sway", "heave"])
def test_thesis_missions_equal_the_validation_cases(robot, shape, axis):
    """The runner's joystick segment and the validation harness (chapter 5 cases, thruster 7
    failed) integrate the same closed loop: the missions start at 20 m depth instead of the
    surface, which changes nothing (no depth-dependent force), so positions differ by exactly
    that offset."""
    res = run_example(f"thesis_{shape.lower()}_{axis}.yaml", robot)
    assert res.status == "completed"
    ref = run_case(Case(shape, axis, (7,)), robot)
    rec = res.recording
    every = int(round(0.2 / 0.02))
    idx = np.arange(0, len(ref.t), every)[: len(rec) - 1]
    np.testing.assert_allclose(rec.t[: len(idx)], ref.t[idx], atol=1e-9)
    np.testing.assert_allclose(rec["p_n"][: len(idx)] - [0, 0, 20], ref.p_n[idx], atol=1e-6)
    np.testing.assert_allclose(rec["thrust"][: len(idx)], ref.thrust[idx], atol=1e-6)
    assert np.all(rec["thrust"][:, 7] == 0.0)


@pytest.fixture(scope="module")
def wall(robot):
    return run_example("demo_wall_mapping.yaml", robot)


def test_demo_wall_mapping_meets_check_2(wall):
    s = wall.summary
    assert wall.status == "completed", wall.reason
    assert s["coverage"] >= 0.90
    assert s["standoff_rms_m"] <= 0.25
    assert s["min_clearance_m"] >= 0.5
    assert s["collisions"] == 0
    # issue 10: with physical drag the whole demo needs little propulsive energy (843 Wh with
    # the eq. 2.60 damping; a few tens of Wh of ideal actuator-disk energy now)
    assert s["energy_J"] / 3600.0 < 50.0
    rec = wall.recording
    # the camera was re-aimed through the joints (head-camera pose optimisation)
    span = rec["q_joints"].max(axis=0) - rec["q_joints"].min(axis=0)
    assert span.max() > np.radians(5.0)
    # coverage grows monotonically and ends at the summary's figure
    cov = rec["coverage"][np.isfinite(rec["coverage"])]
    assert np.all(np.diff(cov) >= -1e-12) and cov[-1] == pytest.approx(s["coverage"])
    assert wall.face_seen is not None and np.nanmax(wall.face_seen) <= 1.0


@pytest.fixture(scope="module")
def pipeline(robot):
    return run_example("pipeline_inspection.yaml", robot)


def test_pipeline_inspection_meets_check_3(pipeline):
    seg = pipeline.summary["segments"][0]
    assert pipeline.status == "completed", pipeline.reason
    # the lateral error over the pipe is the recorded cross-track (NaN in the turn beyond its
    # end), one figure per quantity: no second lateral figure from the pipeline module
    assert seg["cross_track_rms_m"] <= 0.15 and "lateral_rms_m" not in seg
    assert seg["coverage"] >= 0.90
    assert pipeline.summary["collisions"] == 0 and pipeline.summary["min_clearance_m"] > 0.0
    assert pipeline.summary["cross_track_rms_m"] == seg["cross_track_rms_m"]
    assert np.isnan(pipeline.recording["cross_track"]).any()
    # one side sees at most about two thirds of the upper half; the pass back adds the rest
    assert 0.4 <= seg["coverage_pass1"] <= 0.70
    assert seg["coverage"] - seg["coverage_pass1"] >= 0.25


def test_seabed_lawnmower_tracks_its_lines(robot):
    res = run_example("seabed_lawnmower.yaml", robot)
    s = res.summary
    assert res.status == "completed", res.reason
    assert s["cross_track_rms_m"] <= 0.3  # the camera's horizontal distance from its line
    assert s["coverage"] >= 0.90  # the seabed faces inside the polygon, seen by the pitched-down head
    assert s["min_clearance_m"] >= 0.5
    assert s["collisions"] == 0
    assert s["distance_m"] > 150.0  # four 40 m lines and the steps between them


def _reference_rate_per_line(rec, speed_m_s):
    """[(direction north +1 / south -1, governor rate per recorded row)] per horizontal line of
    a wall lawnmower. The commanded velocity (``nu_cmd_lin``, head frame) is the pattern's
    velocity times the governor rate (sim.inspection), so its norm over the pattern speed is the
    rate; rotated to NED with ``quat_nb`` it runs north or south along a line."""
    w, u = rec["quat_nb"][:, :1], rec["quat_nb"][:, 1:]
    v = rec["nu_cmd_lin"]
    t = np.cross(u, v)
    v_ned = v + 2.0 * w * t + 2.0 * np.cross(u, t)  # R(q) v for a unit quaternion (w, u)
    speed = np.linalg.norm(v_ned, axis=1)
    along = np.where(np.abs(v_ned[:, 0]) > 0.9 * speed, np.sign(v_ned[:, 0]), 0.0)
    edges = np.flatnonzero(np.diff(along)) + 1
    return [(int(along[a]), speed[a:b] / speed_m_s)
            for a, b in zip(np.r_[0, edges], np.r_[edges, len(along)]) if along[a] != 0 and b - a > 5]


def test_wall_mapping_with_current_and_failed_thruster_meets_check_2(robot):
    """Check 2, degraded (issue 10), on a narrow region of the demo wall (8 m wide, 8 m high:
    four 8 m lines, about 115 s simulated instead of the demo's 1660 s; issue 12): thruster 7
    failed and a 0.5 m/s current 25 deg east of north, i.e. 0.21 m/s ACROSS the wall toward it
    (east: the wall faces west) and 0.45 m/s ALONG it (north: the first and third lines run
    downstream, the second and fourth upstream), flown through the runner with full dynamics.
    The pattern speed is the segment's largest, 1 m/s: with physical drag 0.25 m/s leaves the
    governor idle; at 1 m/s the shape with T7 failed cannot make the feed-forward wrench with
    the governor's margin, so it slows the reference on every line, and more upstream, where
    the robot lags behind it against the current the feed-forward does not know."""
    base = load_mission(MISSIONS / "demo_wall_mapping.yaml")
    seg = base.segments[0].model_copy(update={"width_m": 8.0, "margin_top_m": 10.0, "margin_bottom_m": 12.0, "speed_m_s": 1.0})
    spec = base.model_copy(update={
        "segments": [seg], "failed_thrusters": [7],
        "current": base.current.model_copy(update={"speed_m_s": 0.5, "direction_horizontal_deg": 25.0}),
    })
    res = run_mission(spec, base_dir=REPO, robot=robot)
    s, rec = res.summary, res.recording
    assert res.status == "completed", res.reason
    assert np.all(rec["thrust"][:, 7] == 0.0)
    # thresholds from the measured run (this machine, issue 12) with a margin; check 2's own
    # limits (coverage 0.90, stand-off RMS 0.25 m, clearance 0.5 m) are looser
    assert s["coverage"] >= 0.95  # measured 1.000
    # stand-off: camera-to-wall distance (truth) against the commanded 2.5 m
    assert s["standoff_rms_m"] <= 0.15  # measured 0.090 m
    assert s["standoff_max_m"] <= 0.45  # measured 0.289 m
    err = rec["standoff_error"][np.isfinite(rec["standoff_error"])]
    assert len(err) > 100 and np.sqrt(np.mean(err**2)) <= 0.15
    # clearance: the robot never nearer the wall than the planner's 0.5 m margin (measured 1.65 m)
    assert s["min_clearance_m"] >= 1.2
    assert np.nanmin(rec["clearance"]) >= 1.2 and s["collisions"] == 0
    # the governor: four lines, alternately downstream (north) and upstream; on each the
    # reference ran slower than the pattern for most of the line (measured medians 0.71-0.72
    # downstream, 0.54-0.56 upstream), and upstream slower on average (lag toward the current)
    lines = _reference_rate_per_line(rec, seg.speed_m_s)
    assert [d for d, _ in lines] == [1, -1, 1, -1]
    for _, rate in lines:
        assert np.median(rate) < 0.85 and rate.max() <= 1.0 + 1e-9
    down = np.mean([r.mean() for d, r in lines if d > 0])  # measured 0.68
    up = np.mean([r.mean() for d, r in lines if d < 0])  # measured 0.53
    assert up < down - 0.07
    # the current really pushed toward the wall and the thrusters held it off: on average they
    # balanced at least its broadside drag on links 2-5 (the head link is turned to the wall),
    # and sum |T_j| bounds the net force they make
    from seasnake.physics.hydro import LinkHydro

    h = LinkHydro.from_spec(robot.spec)
    v = 0.5 * np.sin(np.radians(25.0))
    drag = float(sum(h.drag_coeff[i] * h.strip_w[i].sum() * v * v + h.D_L[i][1, 1] * v for i in range(1, 5)))
    assert np.abs(rec["thrust"]).sum(axis=1).mean() >= drag
