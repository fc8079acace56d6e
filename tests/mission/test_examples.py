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
    assert seg["lateral_rms_m"] <= 0.15
    assert seg["coverage"] >= 0.90
    assert pipeline.summary["collisions"] == 0 and pipeline.summary["min_clearance_m"] > 0.0
    # the recorded cross-track is the lateral error over the pipe (NaN in the turn beyond its end)
    assert pipeline.summary["cross_track_rms_m"] <= 0.15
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


@pytest.mark.long  # the suite's longest test: started first under pytest-xdist
def test_wall_mapping_with_current_and_failed_thruster_meets_check_2(robot):
    """Check 2, degraded (issue 10): the demo mission with thruster 7 failed and a constant
    0.2 m/s current ACROSS the wall, toward it (east: the wall faces west), flown through the
    runner with full dynamics. With physical drag the robot holds this broadside current
    (the flight envelope gives it over 0.5 m/s); the same check-2 thresholds as the nominal
    run. Coverage and clearance are sampled every 1 s (0.5 s in the nominal run): the robot
    moves < 0.25 m between samples."""
    base = load_mission(MISSIONS / "demo_wall_mapping.yaml")
    spec = base.model_copy(update={
        "failed_thrusters": [7],
        "current": base.current.model_copy(update={"speed_m_s": 0.2, "direction_horizontal_deg": 90.0}),
    })
    from seasnake.mission.runner import RunnerSettings

    res = run_mission(spec, base_dir=REPO, robot=robot, settings=RunnerSettings(monitor_period_s=1.0))
    s = res.summary
    assert res.status == "completed", res.reason
    assert s["coverage"] >= 0.90
    assert s["standoff_rms_m"] <= 0.25
    assert s["min_clearance_m"] >= 0.5
    assert s["collisions"] == 0
    assert np.all(res.recording["thrust"][:, 7] == 0.0)
    # the current really pushed toward the wall and the thrusters held it off: on average they
    # balanced at least its broadside drag on links 2-5 (the head link is turned to the wall),
    # and sum |T_j| bounds the net force they make
    from seasnake.physics.hydro import LinkHydro

    h = LinkHydro.from_spec(robot.spec)
    v = 0.2
    drag = float(sum(h.drag_coeff[i] * h.strip_w[i].sum() * v * v + h.D_L[i][1, 1] * v for i in range(1, 5)))
    assert np.abs(res.recording["thrust"]).sum(axis=1).mean() >= drag
