"""execute_run: one run and all its files, as the CLI and the worker's child use it; the
exports draw the robot the mission names; a run whose files cannot all be written fails with
the recording and the summary kept."""

import errno
import io
import json
from importlib import resources

import pytest
from mcap.reader import make_reader

from seasnake.mission import outputs
from seasnake.mission.execute import execute_run
from seasnake.mission.recording import Recording
from seasnake.mission.resolve import FileResolver
from seasnake.mission.spec import parse_mission
from seasnake.mission.world import World

JOYSTICK = [{"type": "joystick", "duration_s": 2.0, "schedule": [{"t_start_s": 0, "t_end_s": 2, "surge": 0.5}]}]


def wide_robot(tmp_path, radius_m: float = 0.13):
    """A robot file like the bundled one with a wider body (and another name)."""
    text = (resources.files("seasnake.robot") / "robots" / "eely500.toml").read_text(encoding="utf-8")
    assert text.count("radius_m = 0.10") == 1
    path = tmp_path / "wide.toml"
    path.write_text(text.replace("radius_m = 0.10", f"radius_m = {radius_m}"), encoding="utf-8")
    return path


def robot_cylinder_diameters(mcap_path) -> set[float]:
    """Diameters of the link cylinders of the MCAP's /robot scene update."""
    reader = make_reader(io.BytesIO(mcap_path.read_bytes()))
    for _, channel, message in reader.iter_messages(topics=["/robot"]):
        scene = json.loads(message.data)
        return {round(c["size"]["x"], 6) for e in scene["entities"] for c in e.get("cylinders", [])}
    raise AssertionError("no /robot message")


def test_the_exports_draw_the_robot_the_mission_names(tmp_path):
    spec = parse_mission({"version": 1, "name": "wide", "robot": str(wide_robot(tmp_path)), "segments": JOYSTICK})
    robot = FileResolver(tmp_path).robot(spec)
    assert robot.spec.geometry.radius_m == 0.13
    run = execute_run(spec, World(), tmp_path / "out", robot=robot, plots=False)
    assert run.ok and run.outputs_error is None
    assert {"recording.npz", "summary.json", "recording.csv", "events.csv", "recording.mcap"} <= set(run.files)
    assert robot_cylinder_diameters(tmp_path / "out" / "recording.mcap") == {0.26}
    assert Recording.load_npz(tmp_path / "out" / "recording.npz").meta["robot"] == robot.spec.name


def test_a_run_whose_exports_fail_is_failed_with_its_recording_and_summary(tmp_path, monkeypatch, robot):
    def full_disk(*a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "out" / "recording.csv"))

    monkeypatch.setattr(outputs, "write_run_outputs", full_disk)
    spec = parse_mission({"version": 1, "name": "j", "segments": JOYSTICK})
    stages = []
    run = execute_run(spec, World(), tmp_path / "out", robot=robot, check=stages.append)
    assert run.result.ok and not run.ok
    assert run.status == "failed" and run.reason == "outputs: No space left on device (ENOSPC) writing recording.csv"
    assert run.summary["outputs_error"] == run.reason
    assert set(run.files) == {"recording.npz", "summary.json"}
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "completed"  # what the run did
    assert stages == ["start", "recording", "summary"]


def test_planning_errors_are_raised_before_anything_is_written(tmp_path, robot):
    spec = parse_mission({"version": 1, "segments": [{"type": "wall_mapping"}]})
    from seasnake.mission.errors import MissionRunError

    with pytest.raises(MissionRunError, match=r"segments\[0\] \(wall_mapping\): wall mapping needs the terrain's wall sidecar"):
        execute_run(spec, World(), tmp_path / "out", robot=robot)
    assert not (tmp_path / "out").exists()


def test_seasnake_run_exports_with_the_robot_the_mission_names(tmp_path):
    """Through the CLI (which used to export every run with the bundled robot)."""
    import subprocess
    import sys

    import yaml

    wide_robot(tmp_path)
    mission = tmp_path / "wide.yaml"
    mission.write_text(yaml.safe_dump({"version": 1, "name": "wide", "robot": "wide.toml", "segments": JOYSTICK}))
    res = subprocess.run([sys.executable, "-m", "seasnake.cli", "run", str(mission), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert res.returncode == 0, res.stderr
    assert robot_cylinder_diameters(tmp_path / "out" / "recording.mcap") == {0.26}
