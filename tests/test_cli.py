"""The seasnake command, end to end in a subprocess (what the README tells users to run)."""

import json
import subprocess
import sys


def seasnake(*args, cwd=None, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "seasnake.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=timeout
    )


def test_bench_json_reports_core_figures():
    res = seasnake("bench", "--quick", "--json")
    assert res.returncode == 0, res.stderr
    figures = json.loads(res.stdout.strip().splitlines()[-1])
    assert figures["machine"]["cpu_count"] >= 1
    for key in ("core_real_time_factor", "core_closed_loop_steps_per_s", "core_step_to_aba_ratio"):
        assert figures[key] > 0
    # steps/s and real-time factor describe the same measurement
    assert abs(figures["core_real_time_factor"] - figures["core_closed_loop_steps_per_s"] * figures["core_dt_s"]) < 1e-6 * figures["core_real_time_factor"]


def test_validate_exit_code_follows_the_findings(monkeypatch, capsys, tmp_path):
    """Exit 0 when every finding holds or does not hold for its stated reason, 1 when one does
    not hold for no known reason. The full run (both profiles, about a minute of CPU) is
    `seasnake validate` itself; tests/validation measures the findings and renders the report."""
    from seasnake import cli
    from seasnake.validation import report
    from seasnake.validation.cases import Finding

    held = Finding(1, "Straight", "thesis", "0.0 m", True, "physical")
    explained = Finding(3, "Coupling", "thesis", "0.77 deg", False, "physical", why="couplings centred")
    unexplained = Finding(4, "Failed thruster", "thesis", "65%", False, "thesis_eq260")
    monkeypatch.setattr(report, "write_report", lambda out, progress=print: [held, explained])
    assert cli.main(["validate", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "[physical: does not hold, explained] 3. Coupling" in out and "1 of 2 findings hold" in out
    monkeypatch.setattr(report, "write_report", lambda out, progress=print: [held, explained, unexplained])
    assert cli.main(["validate", "--out", str(tmp_path)]) == 1
    assert "findings 4 (thesis_eq260) do not hold for no known reason" in capsys.readouterr().err


def test_unknown_bench_group_is_an_error():
    res = seasnake("bench", "--only", "nonsense", "--json")
    assert res.returncode != 0
    assert "unknown bench 'nonsense'" in res.stderr


def test_mission_check_and_schema(tmp_path):
    from pathlib import Path

    demo = Path(__file__).resolve().parents[1] / "missions" / "demo_wall_mapping.yaml"
    res = seasnake("mission", "check", str(demo))
    assert res.returncode == 0, res.stderr
    assert "valid mission 'demo wall mapping'" in res.stdout
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nsegments:\n  - type: lawnmower\n    altitude_m: -2\n    polygon_ne_m: [[0, 0], [1, 0], [0, 1]]\n")
    res = seasnake("mission", "check", str(bad))
    assert res.returncode == 2
    assert "segments.0.lawnmower.altitude_m" in res.stderr
    res = seasnake("mission", "schema")
    assert res.returncode == 0 and json.loads(res.stdout)["title"].startswith("seasnake mission")


def test_run_writes_recording_exports_summary_and_plots(tmp_path):
    from pathlib import Path

    from seasnake.mission.recording import Recording

    repo = Path(__file__).resolve().parents[1]
    out = tmp_path / "out"
    res = seasnake("run", str(repo / "missions" / "thesis_straight_sway.yaml"), "--out", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "status" in res.stdout and "completed" in res.stdout
    assert "ideal propulsive energy" in res.stdout and "electrical energy" in res.stdout
    assert "thruster efficiency 0.4, hotel load 100 W" in res.stdout  # the assumptions, from the robot file
    assert "%" in res.stderr  # the progress bar
    names = {p.name for p in out.iterdir()}
    assert {"recording.npz", "recording.csv", "events.csv", "recording.mcap", "summary.json"} <= names
    assert {"track.png", "errors.png", "thrust.png", "coverage.png", "clearance.png"} <= names
    summary = json.loads((out / "summary.json").read_text())
    rec = Recording.load_npz(out / "recording.npz")
    assert summary["status"] == "completed" and summary["duration_s"] == rec.t[-1]
    header = (out / "recording.csv").read_text().splitlines()[0].split(",")
    assert header[:3] == ["t [s]", "segment [1]", "p_n.n [m]"]
    assert len(header) == len(rec.flat())


def test_run_rejects_a_bad_mission_before_simulating(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nterrain: nowhere.ply\nsegments:\n  - type: joystick\n    duration_s: 5\n")
    res = seasnake("run", str(bad), "--out", str(tmp_path / "o"))
    assert res.returncode == 2
    assert "terrain: file 'nowhere.ply' not found" in res.stderr
    assert not (tmp_path / "o").exists()


def test_mission_waypoints_round_trip_through_geojson_and_export_qgc_plan(tmp_path):
    import numpy as np
    import yaml

    pts = [[0.0, 0.0, 5.0], [120.0, 40.0, 8.0], [150.0, -30.0, 12.5]]
    m = tmp_path / "m.yaml"
    m.write_text(yaml.safe_dump({
        "version": 1, "name": "geo", "geodetic_origin": {"latitude_deg": 63.44, "longitude_deg": 10.4},
        "segments": [{"type": "waypoints", "points_ned_m": pts}],
    }))
    gj, plan = tmp_path / "w.geojson", tmp_path / "w.plan"
    res = seasnake("mission", "export", str(m), "--geojson", str(gj), "--plan", str(plan))
    assert res.returncode == 0, res.stderr
    qgc = json.loads(plan.read_text())
    assert qgc["fileType"] == "Plan" and len([i for i in qgc["mission"]["items"] if i["command"] == 16]) == 3
    res = seasnake("mission", "from-geojson", str(gj))
    assert res.returncode == 0, res.stderr
    back = yaml.safe_load(res.stdout)
    np.testing.assert_allclose(back["segments"][0]["points_ned_m"], pts, atol=1e-6)
    assert back["geodetic_origin"]["latitude_deg"] == 63.44
    # a mission without an origin cannot be exported geodetically: the error names the field
    m.write_text(yaml.safe_dump({"version": 1, "segments": [{"type": "waypoints", "points_ned_m": pts}]}))
    res = seasnake("mission", "export", str(m), "--geojson", str(gj))
    assert res.returncode == 2 and "geodetic_origin" in res.stderr
