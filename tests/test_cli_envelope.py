"""``seasnake envelope`` and the envelope check of ``seasnake mission check``, end to end in a
subprocess (as tests/test_cli.py runs the command)."""

import json
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
DEMO = REPO / "missions" / "demo_wall_mapping.yaml"


def seasnake(*args, cwd=None, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "seasnake.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=timeout
    )


def test_envelope_table_json_and_polar_plot(tmp_path):
    res = seasnake("envelope", "--shape", "straight", "--failed", "7", "--step", "30", "--out", str(tmp_path))
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert "shape straight, failed T7, physical profile, 10% thrust margin" in lines[0]
    rows = [ln.split() for ln in lines if ln.strip() and ln.split()[0].isdigit()]
    assert [int(r[0]) for r in rows] == list(range(0, 360, 30))
    # the straight robot holds 0.5 m/s broadside, also with T7 failed
    broadside = {int(r[0]): (float(r[1]), float(r[2])) for r in rows}
    assert broadside[90][0] >= 0.5 and broadside[270][1] >= 0.5
    png = tmp_path / "envelope_straight_T7_physical.png"
    assert png.is_file() and png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10_000
    res = seasnake("envelope", "--shape", "U", "--profile", "thesis_eq260", "--step", "90", "--json")
    assert res.returncode == 0, res.stderr
    d = json.loads(res.stdout)
    assert d["shape"] == "U" and d["profile"] == "thesis_eq260" and d["failed_thrusters"] == []
    assert [r["direction_deg"] for r in d["rows"]] == [0, 90, 180, 270]
    assert d["compute_time_s"] > 0 and d["png"] is None


def test_envelope_bad_arguments_name_the_option():
    for args, option in ((("--shape", "1,2,3"), "--shape"), (("--shape", "0,90,0,0,0,0,0,0"), "--shape"),
                         (("--failed", "12"), "--failed"), (("--step", "7"), "--step")):
        res = seasnake("envelope", *args)
        assert res.returncode == 2, (args, res.stdout)
        assert option in res.stderr, (args, res.stderr)


def test_mission_check_plans_against_the_terrain_and_the_envelope(tmp_path):
    res = seasnake("mission", "check", str(DEMO))
    assert res.returncode == 0, res.stderr
    assert "valid mission 'demo wall mapping'" in res.stdout
    assert "planned against" in res.stdout and "steep_wall.ply" in res.stdout and "0 warnings" in res.stdout
    doc = yaml.safe_load(DEMO.read_text())
    doc["terrain"] = str(REPO / doc["terrain"])
    # toward the wall (its inward normal is east): broadside to link 3, which runs along the wall
    for speed, code in ((1.5, 2), (0.47, 0)):
        doc["current"] = {"speed_m_s": speed, "direction_horizontal_deg": 90.0}
        f = tmp_path / f"wall_{speed}.yaml"
        f.write_text(yaml.safe_dump(doc))
        res = seasnake("mission", "check", str(f))
        assert res.returncode == code, res.stdout + res.stderr
        if code == 2:
            assert "planning error: segments[0] (wall_mapping)" in res.stderr and "1.50 m/s" in res.stderr
            assert "flight envelope gives" in res.stderr
        else:
            assert "1 warnings" in res.stdout and "warning: segments[0] (wall_mapping)" in res.stdout
            assert "within 20%" in res.stdout
    # a terrain that does not resolve here: validated, not planned
    doc["terrain"] = "nowhere/none.ply"
    f = tmp_path / "lost.yaml"
    f.write_text(yaml.safe_dump(doc))
    res = seasnake("mission", "check", str(f))
    assert res.returncode == 0 and "not planned" in res.stdout
