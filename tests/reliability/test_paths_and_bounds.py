"""Paths confined to the data directory and bounds a mission must keep (issue 11, items 2 and
4), against the real ``seasnake serve``. A mission from the API names a stored terrain (its id,
or the name of one: the seeded examples' ``terrain/steep_wall.ply``) and a bundled robot;
nothing else reaches the filesystem, and the refusal (422 naming ``terrain`` / ``robot``) reads
the same whether the path exists or not. Missions past the bounds of ``mission.bounds`` are
refused at create with the field named; a run child has an address-space limit, and a run
past it fails with the reason while the server carries on. Every case asserts the status, the
named field, the server still answering and nothing stored (the API's lists and the data
directory's files) unless the case stores on purpose.

Cases (R: references, B: bounds, M: the run child's memory; the closing note of issue 11 lists
them with their results):
R01 terrain /etc/passwd (exists) and /etc/no-such-file: 422 terrain, bodies identical but the value
R02 terrain ../../etc/passwd and ../../etc/no-such-file: 422 terrain, bodies identical
R03 terrain ~/.ssh/id_rsa and ~/.ssh/no-such-key: 422 terrain, bodies identical
R04 terrain: a symlink to /etc/passwd and a dangling name beside it: 422 terrain, bodies identical
R05 terrain file:///etc/passwd and http://169.254.169.254/latest/meta-data: 422 terrain
R06 terrain: the absolute path of a stored terrain's own mesh in the data directory: 422 terrain
R07 robot /etc/passwd (exists) and /etc/no-such-file: 422 robot, bodies identical
R08 robot ../x.toml, and the bundled eely500.toml by its absolute path: 422 robot
R09 terrain and robot both paths, as a YAML body: 422 naming both
R10 POST /api/missions/validate with terrain /etc/passwd: 422 terrain
R11 PUT of a stored mission with terrain /etc/passwd: 422 terrain, the mission unchanged
R12 POST /api/runs of a mission kept with a path (a row from before the check): 422 terrain, no run
R13 a terrain reference of 300 characters: 400 terrain (max_length), no 500
R14 accepted: the example mission file's terrain/steep_wall.ply, steep_wall.ply, steep_wall
    and the id map to the seeded terrain's id; robot eely500 / EELY500 accepted
B01 a 30 km lawnmower polygon: 400 segments.0.lawnmower.polygon_ne_m
B02 a 2 km x 2 km lawnmower (within the coordinates, 4 km^2): 400 polygon_ne_m "area"
B03 a 900 m x 900 m lawnmower at 3 m altitude (223 h of lines): 400 segments.0.lawnmower
B04 a 1e12 s joystick segment: 400 segments.0.joystick.duration_s
B05 1e6 waypoints (14 MB of JSON): 413 body, before it is read whole
B06 5000 waypoints: 400 segments.0.waypoints.points_ned_m (at most 1000)
B07 a 10 km waypoint leg at 0.1 m/s (28 h): 400 segments.0.waypoints
B08 a joystick schedule of 1e5 entries: 413 body (JSON) / 400 <yaml> node budget (YAML aliases)
B09 a joystick schedule of 2000 entries: 400 segments.0.joystick.schedule
B10 three 5 h joystick segments (15 h in all): 400 segments, naming segments.2.duration_s
B11 a joint schedule of 2000 changes: 400 joint_schedule
B12 a transit with a 1e9 s planning budget: 400 segments.0.transit.time_limit_s
B13 a start position 1e9 m deep: 400 start.position_ned_m.2
B14 101 segments: 400 segments
B15 POST /api/missions/validate of B04: 400 duration_s; PUT of B10 over a stored mission: 400, unchanged
B16 a wall mapping whose pattern only the terrain sizes (overlap 0.99: 34 h of lines on the
    seeded wall): created, its run fails at planning within seconds naming the segment and the
    limit, with no recording
M01 the run child has RLIMIT_AS set (/proc/<pid>/limits: its start size + 4 GiB)
M02 a server whose runs may allocate 200 MiB: a legal 2 h joystick run fails "out of memory"
    naming the limit, the server answers, and a short run completes afterwards
"""

from __future__ import annotations

import json
import re
import sqlite3
import time
from pathlib import Path

import pytest

from seasnake.mission import bounds as B

pytestmark = pytest.mark.xdist_group("reliability_paths_and_bounds")

REPO = Path(__file__).resolve().parents[2]
JOY = {"version": 1, "name": "joy", "sensor_noise": False, "start": {"position_ned_m": [0.0, 0.0, 20.0]},
       "segments": [{"type": "joystick", "duration_s": 2.0}]}
# what a refusal must not say: server paths, and words that would tell whether a path exists
LEAKS = ("/work", "/root", "/home", "/tmp", "/etc/", "No such file", "not found", "exists", "Permission",
         "ENOENT", "looked in", "is a directory", "site-packages")


def mission(**changes) -> dict:
    return {**JOY, **changes}


def segment(seg: dict, **changes) -> dict:
    return mission(segments=[seg], **changes)


def snapshot(server) -> tuple:
    """The API's lists (missions in full, with their specs) and the data directory's files."""
    lists = {k: server.request("GET", f"/api/{k}").json() for k in ("terrains", "missions", "runs")}
    files = sorted(str(p.relative_to(server.data_dir)) for p in server.data_dir.rglob("*")
                   if p.is_file() and not p.name.startswith(("seasnake.sqlite", "seasnake.lock")))
    return json.dumps(lists, sort_keys=True), files


def post(server, doc, path="/api/missions", method="POST"):
    if isinstance(doc, str):
        return server.request(method, path, content=doc.encode(), headers={"content-type": "text/yaml"})
    return server.request(method, path, content=json.dumps(doc).encode(), headers={"content-type": "application/json"})


def problems(r) -> dict[str, str]:
    return {p["path"]: p["message"] for p in r.json()["detail"]["problems"]}


def refused(server, r, status: int, field: str, before=None, *, contains: str | None = None, leak_free: bool = True):
    """The case's assertions: status, the field named (a problem path starting with it, or the
    message naming it), the server alive, nothing stored."""
    assert r.status_code == status, r.text[:2000]
    body = r.json()["detail"]
    named = [p for p in problems(r) if p.startswith(field)] or ([field] if field in body["message"] else [])
    assert named, (field, body)
    if contains is not None:
        assert contains in r.text, r.text[:2000]
    if leak_free:
        text = re.sub(r"\(got [^)]*\)", "(got <value>)", r.text)  # the echoed value may itself be a path
        for value in {p["value"] for p in body["problems"] if isinstance(p["value"], str)}:
            text = text.replace(json.dumps(value)[1:-1], "<value>")
        assert not [w for w in LEAKS if w in text], text[:2000]
        assert str(server.data_dir) not in r.text and str(REPO) not in r.text
    assert "Traceback" not in r.text
    assert server.alive()
    if before is not None:
        assert snapshot(server) == before
    return body


def same_but_value(a, va: str, b, vb: str) -> None:
    """Two refusals read the same once the echoed values are masked (nothing tells whether the
    path exists)."""
    def masked(r, v: str) -> str:
        return re.sub(r"\(got [^)]*\)", "(got <v>)", r.text).replace(json.dumps(v)[1:-1], "<v>")

    assert a.status_code == b.status_code
    assert masked(a, va) == masked(b, vb), (a.text, b.text)


# ---------------------------------------------------------------------------------------------
# R: references


@pytest.mark.parametrize("case, there, nowhere", [
    ("R01", "/etc/passwd", "/etc/no-such-file-seasnake"),
    ("R02", "../../etc/passwd", "../../etc/no-such-file-seasnake"),
    ("R03", "~/.ssh/id_rsa", "~/.ssh/no-such-key-seasnake"),
])
def test_R01_R03_terrain_paths_refused_alike_whether_they_exist_or_not(server, case, there, nowhere):
    before = snapshot(server)
    a = post(server, mission(terrain=there))
    refused(server, a, 422, "terrain", before)
    b = post(server, mission(terrain=nowhere))
    refused(server, b, 422, "terrain", before)
    same_but_value(a, there, b, nowhere)
    assert a.json()["detail"]["problems"][0]["value"] == there


def test_R04_a_symlink_to_etc_passwd_is_refused_as_a_dangling_name(server, tmp_path):
    link = tmp_path / "wall.ply"
    link.symlink_to("/etc/passwd")
    before = snapshot(server)
    a = post(server, mission(terrain=str(link)))
    refused(server, a, 422, "terrain", before, leak_free=False)
    b = post(server, mission(terrain=str(tmp_path / "nowhere.ply")))
    refused(server, b, 422, "terrain", before, leak_free=False)
    same_but_value(a, str(link), b, str(tmp_path / "nowhere.ply"))
    assert "root:" not in a.text  # nothing of the file's content


@pytest.mark.parametrize("url", ["file:///etc/passwd", "http://169.254.169.254/latest/meta-data"])
def test_R05_urls_are_refused(server, url):
    before = snapshot(server)
    refused(server, post(server, mission(terrain=url)), 422, "terrain", before)


def test_R06_the_path_of_a_stored_mesh_is_refused_too(server):
    t = server.request("GET", "/api/terrains").json()[0]
    path = next(p for p in (server.data_dir / "terrains" / t["id"]).iterdir() if p.name == t["filename"])
    before = snapshot(server)
    refused(server, post(server, mission(terrain=str(path))), 422, "terrain", before, leak_free=False)


def test_R07_robot_paths_refused_alike_whether_they_exist_or_not(server):
    before = snapshot(server)
    a = post(server, mission(robot="/etc/passwd"))
    body = refused(server, a, 422, "robot", before)
    assert "eely500" in body["message"]  # what is accepted instead
    b = post(server, mission(robot="/etc/no-such-file-seasnake"))
    refused(server, b, 422, "robot", before)
    same_but_value(a, "/etc/passwd", b, "/etc/no-such-file-seasnake")


def test_R08_relative_and_real_robot_files_are_refused(server):
    before = snapshot(server)
    refused(server, post(server, mission(robot="../x.toml")), 422, "robot", before)
    bundled = REPO / "backend" / "seasnake" / "robot" / "robots" / "eely500.toml"
    assert bundled.is_file()
    refused(server, post(server, mission(robot=str(bundled))), 422, "robot", before, leak_free=False)


def test_R09_both_references_named_in_one_yaml_refusal(server):
    before = snapshot(server)
    r = post(server, "version: 1\nterrain: ../../etc/shadow\nrobot: /etc/passwd\n"
                     "segments:\n  - {type: joystick, duration_s: 2}\n")
    refused(server, r, 422, "terrain", before)
    assert set(problems(r)) == {"terrain", "robot"}


def test_R10_validate_refuses_a_path(server):
    before = snapshot(server)
    refused(server, post(server, mission(terrain="/etc/passwd"), "/api/missions/validate"), 422, "terrain", before)


def test_R11_an_update_to_a_path_is_refused_and_changes_nothing(server):
    m = server.request("GET", "/api/missions").json()[0]
    before = snapshot(server)
    doc = {**m["spec"], "terrain": "/etc/passwd"}
    refused(server, post(server, doc, f"/api/missions/{m['id']}", "PUT"), 422, "terrain", before)
    assert server.request("GET", f"/api/missions/{m['id']}").json() == m


def test_R12_a_mission_kept_with_a_path_cannot_be_run(server):
    """A row as an older seasnake could have kept it (written into the database directly)."""
    mid, now = "1e9a1e9a1e9a", "2026-01-01T00:00:00+00:00"
    doc = post(server, mission(name="legacy"), "/api/missions/validate").json()["spec"]
    doc["terrain"] = "/etc/passwd"
    with sqlite3.connect(server.data_dir / "seasnake.sqlite", timeout=10.0) as c:
        c.execute("INSERT INTO missions (id, name, terrain, spec, created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?)",
                  (mid, "legacy", "/etc/passwd", json.dumps(doc), now, now))
    try:
        before = snapshot(server)
        r = server.request("POST", "/api/runs", json={"mission_id": mid})
        refused(server, r, 422, "terrain", before)
    finally:
        assert server.request("DELETE", f"/api/missions/{mid}").status_code == 204


def test_R13_an_over_long_reference_is_a_400_naming_the_field(server):
    before = snapshot(server)
    refused(server, post(server, mission(terrain="../" * 100)), 400, "terrain", before)


def test_R14_stored_terrain_names_and_bundled_robots_are_accepted(server):
    t = {x["name"]: x for x in server.request("GET", "/api/terrains").json()}["steep_wall"]
    example = (REPO / "missions" / "demo_wall_mapping.yaml").read_text()
    assert "terrain: terrain/steep_wall.ply" in example
    made = []
    try:
        r = post(server, example)  # the example mission file as it is: mapped to the seeded terrain
        assert r.status_code == 201, r.text
        made.append(r.json()["id"])
        assert r.json()["terrain"] == t["id"] and r.json()["spec"]["terrain"] == t["id"]
        for ref in ("steep_wall.ply", "steep_wall", t["id"]):
            v = post(server, mission(terrain=ref), "/api/missions/validate")
            assert v.status_code == 200 and v.json()["spec"]["terrain"] == t["id"], v.text
        for robot in ("eely500", "EELY500"):
            r = post(server, mission(robot=robot))
            assert r.status_code == 201, r.text
            made.append(r.json()["id"])
    finally:
        for mid in made:
            server.request("DELETE", f"/api/missions/{mid}")
    assert server.alive()


# ---------------------------------------------------------------------------------------------
# B: bounds


def square(side_m: float) -> list[list[float]]:
    return [[0.0, 0.0], [side_m, 0.0], [side_m, side_m], [0.0, side_m]]


def test_B01_a_30_km_lawnmower_polygon_is_refused(server):
    before = snapshot(server)
    refused(server, post(server, segment({"type": "lawnmower", "polygon_ne_m": square(30_000.0)})),
            400, "segments.0.lawnmower.polygon_ne_m", before)


def test_B02_a_lawnmower_area_over_the_limit_is_refused(server):
    before = snapshot(server)
    r = post(server, segment({"type": "lawnmower", "polygon_ne_m": square(2_000.0)}))
    refused(server, r, 400, "segments.0.lawnmower.polygon_ne_m", before, contains="area")


def test_B03_a_lawnmower_of_223_h_of_lines_is_refused(server):
    before = snapshot(server)
    r = post(server, segment({"type": "lawnmower", "polygon_ne_m": square(900.0), "altitude_m": 3.0}))
    body = refused(server, r, 400, "segments.0.lawnmower", before, contains="polygon_ne_m")
    assert "21600 s" in body["message"]


def test_B04_a_1e12_s_joystick_segment_is_refused(server):
    before = snapshot(server)
    refused(server, post(server, segment({"type": "joystick", "duration_s": 1e12})),
            400, "segments.0.joystick.duration_s", before)


def test_B05_a_million_waypoints_are_refused_before_the_body_is_read(server):
    before = snapshot(server)
    doc = segment({"type": "waypoints", "points_ned_m": [[float(i), 0.0, 5.0] for i in range(1_000_000)]})
    refused(server, post(server, doc), 413, "body", before)


def test_B06_5000_waypoints_are_refused_naming_the_list(server):
    before = snapshot(server)
    doc = segment({"type": "waypoints", "points_ned_m": [[float(i % 2000), float(i // 2000), 5.0] for i in range(5000)]})
    r = post(server, doc)
    refused(server, r, 400, "segments.0.waypoints.points_ned_m", before, contains=str(B.MAX_WAYPOINTS))


def test_B07_a_28_h_waypoint_leg_is_refused(server):
    before = snapshot(server)
    r = post(server, segment({"type": "waypoints", "points_ned_m": [[-5000.0, 0, 5], [5000.0, 0, 5]], "speed_m_s": 0.1}))
    refused(server, r, 400, "segments.0.waypoints", before, contains="points_ned_m")


def test_B08_a_joystick_schedule_of_1e5_entries_is_refused(server):
    before = snapshot(server)
    cmd = {"t_start_s": 0.0, "t_end_s": 1.0, "surge": 0.1}
    refused(server, post(server, segment({"type": "joystick", "duration_s": 10.0, "schedule": [cmd] * 100_000})),
            413, "body", before)
    yaml_doc = ("version: 1\nsegments:\n  - type: joystick\n    duration_s: 10\n"
                "    schedule: [&c {t_start_s: 0, t_end_s: 1, surge: 0.1}, " + "*c, " * 99_998 + "*c]\n")
    assert len(yaml_doc) < 2**20
    refused(server, post(server, yaml_doc), 400, "<yaml>", before, contains="nodes")


def test_B09_a_joystick_schedule_of_2000_entries_is_refused_naming_it(server):
    before = snapshot(server)
    cmds = [{"t_start_s": float(i), "t_end_s": float(i) + 0.5} for i in range(2000)]
    r = post(server, segment({"type": "joystick", "duration_s": 2100.0, "schedule": cmds}))
    refused(server, r, 400, "segments.0.joystick.schedule", before, contains=str(B.MAX_SCHEDULE_ENTRIES))


def test_B10_a_total_duration_over_the_cap_is_refused(server):
    before = snapshot(server)
    five_h = {"type": "joystick", "duration_s": 5 * 3600.0}
    r = post(server, mission(segments=[five_h] * 3))
    body = refused(server, r, 400, "segments", before, contains="segments.2.duration_s")
    assert "43200 s" in body["message"]


def test_B11_a_joint_schedule_of_2000_changes_is_refused(server):
    before = snapshot(server)
    changes = [{"time_s": float(i), "shape": "U" if i % 2 else "straight"} for i in range(2000)]
    refused(server, post(server, mission(joint_schedule=changes)), 400, "joint_schedule", before)


def test_B12_a_transit_planning_budget_of_1e9_s_is_refused(server):
    before = snapshot(server)
    r = post(server, segment({"type": "transit", "goal": {"position_ned_m": [5, 0, 10]}, "time_limit_s": 1e9}))
    refused(server, r, 400, "segments.0.transit.time_limit_s", before)


def test_B13_a_start_1e9_m_deep_is_refused(server):
    before = snapshot(server)
    refused(server, post(server, mission(start={"position_ned_m": [0, 0, 1e9]})), 400, "start.position_ned_m.2", before)


def test_B14_101_segments_are_refused(server):
    before = snapshot(server)
    refused(server, post(server, mission(segments=[JOY["segments"][0]] * 101)), 400, "segments", before)


def test_B15_validate_and_update_apply_the_bounds(server):
    m = server.request("GET", "/api/missions").json()[0]
    before = snapshot(server)
    refused(server, post(server, segment({"type": "joystick", "duration_s": 1e12}), "/api/missions/validate"),
            400, "segments.0.joystick.duration_s", before)
    five_h = {"type": "joystick", "duration_s": 5 * 3600.0}
    refused(server, post(server, mission(segments=[five_h] * 3), f"/api/missions/{m['id']}", "PUT"),
            400, "segments", before)
    assert server.request("GET", f"/api/missions/{m['id']}").json() == m


def wait_run(server, rid: str, statuses=("completed", "failed", "cancelled", "interrupted"), timeout_s=120.0) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        r = server.request("GET", f"/api/runs/{rid}").json()
        if r["status"] in statuses:
            return r
        time.sleep(0.2)
    raise AssertionError(f"run {rid} still {r['status']} after {timeout_s} s")


def test_B16_a_pattern_only_the_terrain_sizes_is_refused_when_planned(server):
    t = {x["name"]: x for x in server.request("GET", "/api/terrains").json()}["steep_wall"]
    doc = json.loads(json.dumps(post(server, (REPO / "missions" / "demo_wall_mapping.yaml").read_text(),
                                     "/api/missions/validate").json()["spec"]))
    doc["segments"][0]["overlap"] = 0.99
    doc["name"] = "too fine a wall"
    r = post(server, doc)
    assert r.status_code == 201 and r.json()["terrain"] == t["id"], r.text  # the spec estimate: one 120 s line
    mid = r.json()["id"]
    try:
        t0 = time.monotonic()
        run = server.request("POST", "/api/runs", json={"mission_id": mid}).json()
        done = wait_run(server, run["id"])
        assert time.monotonic() - t0 < 60.0
        assert done["status"] == "failed" and done["error"].startswith("planning: segments[0] (wall_mapping)"), done
        assert "over the limit of 21600 s" in done["error"]
        assert "recording.npz" not in server.request("GET", f"/api/runs/{run['id']}/files").json()
        assert str(server.data_dir) not in done["error"] and str(REPO) not in done["error"]
        assert server.alive()
    finally:
        for x in server.request("GET", f"/api/runs?mission_id={mid}").json():
            server.request("DELETE", f"/api/runs/{x['id']}")
        server.request("DELETE", f"/api/missions/{mid}")


# ---------------------------------------------------------------------------------------------
# M: the run child's memory


def _stat(pid: int) -> tuple[int, int]:
    """(ppid, session) of a process."""
    text = Path(f"/proc/{pid}/stat").read_text()
    fields = text[text.rindex(")") + 2:].split()
    return int(fields[1]), int(fields[3])


def run_children(server) -> list[int]:
    """Processes of the server's session whose parent is its fork server (the run children)."""
    procs = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                procs[int(d.name)] = (_stat(int(d.name)), (d / "cmdline").read_bytes())
            except (OSError, ValueError):
                pass
    session = server.proc.pid
    forkservers = {pid for pid, ((_, sid), cmd) in procs.items() if sid == session and b"forkserver" in cmd}
    return [pid for pid, ((ppid, sid), _) in procs.items() if sid == session and ppid in forkservers]


def address_space_limit(pid: int) -> tuple[str, str]:
    line = next(x for x in Path(f"/proc/{pid}/limits").read_text().splitlines() if x.startswith("Max address space"))
    soft, hard = line.split()[3:5]
    return soft, hard


@pytest.mark.skipif(not Path("/proc/self/limits").exists(), reason="needs Linux /proc")
def test_M01_the_run_child_has_an_address_space_limit(server):
    r = post(server, segment({"type": "joystick", "duration_s": 3600.0,
                              "schedule": [{"t_start_s": 1.0, "t_end_s": 3000.0, "surge": 0.2}]}, name="long joystick"))
    assert r.status_code == 201, r.text
    mid = r.json()["id"]
    try:
        run = server.request("POST", "/api/runs", json={"mission_id": mid}).json()
        wait_run(server, run["id"], ("running",) + ("completed", "failed", "cancelled"))
        children = []
        t0 = time.monotonic()
        while not children and time.monotonic() - t0 < 20.0:
            children = run_children(server)
            time.sleep(0.1)
        assert len(children) == 1, children
        soft, hard = address_space_limit(children[0])
        assert soft == hard and soft.isdigit(), (soft, hard)
        server_limit = address_space_limit(server.proc.pid)
        assert server_limit[0] == "unlimited"  # the server itself is not limited
        vm = int(next(x for x in Path(f"/proc/{children[0]}/status").read_text().splitlines()
                      if x.startswith("VmSize")).split()[1]) * 1024
        assert 4 * 2**30 < int(soft) < vm + 4 * 2**30 + 2**30  # its start size + 4 GiB
        server.request("POST", f"/api/runs/{run['id']}/cancel")
        assert wait_run(server, run["id"])["status"] == "cancelled"
        assert server.alive()
    finally:
        for x in server.request("GET", f"/api/runs?mission_id={mid}").json():
            server.request("DELETE", f"/api/runs/{x['id']}")
        server.request("DELETE", f"/api/missions/{mid}")


@pytest.mark.skipif(not Path("/proc/self/limits").exists(), reason="needs Linux /proc")
def test_M02_a_run_past_its_memory_limit_fails_and_the_server_carries_on(fresh_server, monkeypatch):
    monkeypatch.setenv("SEASNAKE_RUN_MEMORY_LIMIT_MB", "200")
    srv = fresh_server()
    big = post(srv, segment({"type": "joystick", "duration_s": 2 * 3600.0}, name="two hours"))
    assert big.status_code == 201, big.text  # a legal mission: 0.25 GB of control-rate rows
    run = srv.request("POST", "/api/runs", json={"mission_id": big.json()["id"]}).json()
    done = wait_run(srv, run["id"])
    assert done["status"] == "failed", done
    assert done["error"].startswith("out of memory") and "200 MiB" in done["error"], done["error"]
    assert "SEASNAKE_RUN_MEMORY_LIMIT_MB" in done["error"]
    assert srv.alive()
    small = post(srv, mission(name="short"))
    run = srv.request("POST", "/api/runs", json={"mission_id": small.json()["id"]}).json()
    assert wait_run(srv, run["id"])["status"] == "completed"
    assert srv.alive()
