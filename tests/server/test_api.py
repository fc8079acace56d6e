"""The REST API with the real app (FastAPI TestClient running its lifespan) on a temporary data
directory: upload -> mission -> run -> download, validation errors that name the field or the
check and leave nothing behind, cancel, an API that answers while a run simulates, restart."""

from __future__ import annotations

import json
import statistics
import struct
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh

with warnings.catch_warnings():  # starlette's notice about httpx vs httpx2, at import time
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from seasnake.mission.recording import COLUMN_BY_NAME, Recording
from seasnake.server.app import create_app

UPLOAD_CAP = 2 * 2**20
PLAYBACK = ("t", "p_n", "quat_nb", "q_joints", "thrust", "cross_track", "standoff_error", "coverage", "clearance")


def joystick_yaml(duration_s: float, name: str = "joystick", terrain: str | None = None) -> str:
    t = f"terrain: {terrain}\n" if terrain else ""
    return (f"version: 1\nname: {name}\n{t}sensor_noise: false\nstart: {{position_ned_m: [0, 0, 20]}}\n"
            f"segments:\n  - type: joystick\n    duration_s: {duration_s}\n"
            f"    schedule: [{{t_start_s: 0.5, t_end_s: {duration_s}, surge: 1.0}}]\n")


def app_for(data: Path, **kw):
    kw.setdefault("viewer_port", None)
    kw.setdefault("plots", False)
    kw.setdefault("max_upload_bytes", UPLOAD_CAP)
    return create_app(data, **kw)


def wait_run(c: TestClient, run_id: str, pred, timeout_s: float = 60.0) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        r = c.get(f"/api/runs/{run_id}")
        assert r.status_code == 200, r.text
        if pred(r.json()):
            return r.json()
        time.sleep(0.05)
    raise AssertionError(f"run {run_id}: timed out; last {r.json()}")


def done(run: dict) -> bool:
    return run["status"] not in ("queued", "running")


def simulating(run: dict) -> bool:
    return run["status"] == "running" and (run["sim_time_s"] or 0.0) >= 1.0


def add_mission(c: TestClient, yaml_text: str) -> dict:
    r = c.post("/api/missions", content=yaml_text, headers={"content-type": "text/yaml"})
    assert r.status_code == 201, r.text
    return r.json()


def box_stl(extents=(4.0, 6.0, 2.0)) -> bytes:
    return trimesh.creation.box(extents=extents).export(file_type="stl")


def terrain_files(data: Path) -> list[str]:
    root = data / "terrains"
    return sorted(str(p.relative_to(root)) for p in root.rglob("*")) if root.is_dir() else []


def problem_paths(resp) -> list[str]:
    return [p["path"] for p in resp.json()["detail"]["problems"]]


@pytest.fixture
def data(tmp_path) -> Path:
    return tmp_path / "data"


@pytest.fixture
def client(data):
    with TestClient(app_for(data)) as c:
        yield c


def test_health_docs_dashboard_and_seeded_examples(client):
    h = client.get("/api/health")
    assert h.status_code == 200 and h.json()["status"] == "ok"
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    for p in ("/api/health", "/api/terrains", "/api/terrains/{terrain_id}", "/api/missions", "/api/missions/{mission_id}",
              "/api/runs", "/api/runs/{run_id}", "/api/runs/{run_id}/cancel", "/api/runs/{run_id}/summary",
              "/api/runs/{run_id}/files/{name}", "/api/runs/{run_id}/recording"):
        assert p in paths, p
    page = client.get("/")
    assert page.status_code == 200 and 'id="terrain-upload"' in page.text
    assert client.get("/api/viewer").json()["enabled"] is False
    # the demo works with no upload: the example terrains and missions are there, linked by id
    terrains = {t["name"]: t for t in client.get("/api/terrains").json()}
    assert {"steep_wall", "pipeline"} <= set(terrains)
    assert terrains["steep_wall"]["kind"] == "wall" and terrains["steep_wall"]["stats"]["triangles"] > 1000
    missions = {m["name"]: m for m in client.get("/api/missions").json()}
    demo = missions["demo wall mapping"]
    assert demo["terrain"] == terrains["steep_wall"]["id"]
    assert demo["spec"]["segments"][0]["type"] == "wall_mapping" and "wall_mapping" in demo["yaml"]
    nf = client.get("/api/terrains/000000000000")
    assert nf.status_code == 404 and "000000000000" in nf.json()["detail"]["message"]
    assert client.get("/api/nothing").status_code == 404
    assert client.get("/api/terrains/").json() == client.get("/api/terrains").json()  # trailing slash


def test_upload_mission_run_download(client, tmp_path):
    up = client.post("/api/terrains", files={"file": ("block.stl", box_stl())}, data={"up": "z_up", "scale": "1.0"})
    assert up.status_code == 201, up.text
    t = up.json()
    assert t["stats"]["triangles"] == 12 and t["format"] == "stl_binary"
    assert client.get(f"/api/terrains/{t['id']}").json()["stats"]["area_m2"] == pytest.approx(2 * (24 + 8 + 12))
    assert client.get(f"/api/terrains/{t['id']}/file").content == box_stl()

    m = add_mission(client, joystick_yaml(6.0, "short", terrain=t["id"]))
    assert m["terrain"] == t["id"] and m["spec"]["segments"][0]["duration_s"] == 6.0
    # the terrain is in use
    assert client.delete(f"/api/terrains/{t['id']}").status_code == 409

    r = client.post("/api/runs", json={"mission_id": m["id"]})
    assert r.status_code == 202 and r.json()["status"] in ("queued", "running")
    run = wait_run(client, r.json()["id"], done)
    assert run["status"] == "completed", run["error"]
    assert run["progress"] == 1.0 and run["summary"]["duration_s"] == pytest.approx(6.0, abs=0.25)
    assert {"recording.npz", "recording.csv", "recording.mcap", "summary.json"} <= set(run["files"])
    rid = run["id"]
    assert client.get(f"/api/runs/{rid}/summary").json()["summary"] == run["summary"]
    assert rid in [x["id"] for x in client.get("/api/runs").json()]
    assert [x["id"] for x in client.get(f"/api/runs?mission_id={m['id']}").json()] == [rid]

    npz = client.get(f"/api/runs/{rid}/files/recording.npz")
    assert npz.status_code == 200
    (tmp_path / "rec.npz").write_bytes(npz.content)
    rec = Recording.load_npz(tmp_path / "rec.npz")
    for name in PLAYBACK:
        assert rec[name].shape[0] == len(rec), name
    assert rec.t[-1] == pytest.approx(6.0, abs=0.25) and rec["p_n"][-1, 0] > 0.5
    csv = client.get(f"/api/runs/{rid}/files/recording.csv")
    assert csv.status_code == 200 and csv.text.splitlines()[0].startswith("t")
    assert client.get(f"/api/runs/{rid}/files/recording.mcap").content[:5] == b"\x89MCAP"
    assert json.loads(client.get(f"/api/runs/{rid}/files/summary.json").content)["duration_s"] == run["summary"]["duration_s"]
    assert client.get(f"/api/runs/{rid}/files/nope.png").status_code == 404
    assert client.get(f"/api/runs/{rid}/files/..%2Fseasnake.sqlite").status_code in (400, 404)

    # playback JSON: the columns the viewer needs, NaN as null, decimated on request
    pb = client.get(f"/api/runs/{rid}/recording").json()
    assert set(pb["data"]) == set(PLAYBACK) and pb["rows"] == len(rec) == pb["returned"]
    assert np.allclose(pb["data"]["t"], rec.t)
    assert np.allclose(np.array(pb["data"]["p_n"]), rec["p_n"], atol=1e-5)
    assert pb["columns"]["p_n"]["unit"] == COLUMN_BY_NAME["p_n"].unit == "m"
    assert pb["data"]["standoff_error"][0] is None  # not defined for a joystick segment
    small = client.get(f"/api/runs/{rid}/recording?max_points=5&columns=t,p_n").json()
    assert set(small["data"]) == {"t", "p_n"} and small["returned"] <= 6
    assert small["data"]["t"][-1] == pytest.approx(rec.t[-1])
    bad = client.get(f"/api/runs/{rid}/recording?columns=t,warp")
    assert bad.status_code == 400 and "warp" in bad.json()["detail"]["message"]

    # delete: run, then mission, then the terrain is free
    assert client.delete(f"/api/runs/{rid}").status_code == 204
    assert client.delete(f"/api/missions/{m['id']}").status_code == 204
    assert client.delete(f"/api/terrains/{t['id']}").status_code == 204
    assert client.get(f"/api/terrains/{t['id']}").status_code == 404


def test_a_waypoints_run_over_the_seeded_pipeline_terrain(client):
    """A stored terrain with its sidecar goes to the worker's child: a 10 m leg at 16 m depth
    over the seabed at 19.6-20.7 m flies without collision, clearance set by that depth."""
    t = {x["name"]: x for x in client.get("/api/terrains").json()}["pipeline"]
    seabed = client.get(f"/api/terrains/{t['id']}/sidecar").json()["seabed"]["depth_range_m"]
    doc = {"version": 1, "name": "leg", "terrain": t["id"], "sensor_noise": False,
           "start": {"position_ned_m": [-20.0, 4.0, 16.0]},
           "segments": [{"type": "waypoints", "points_ned_m": [[-20, 4, 16], [-10, 4, 16]], "speed_m_s": 0.5,
                         "acceptance_radius_m": 1.0}]}
    m = client.post("/api/missions", json=doc)
    assert m.status_code == 201, m.text
    rid = client.post("/api/runs", json={"mission_id": m.json()["id"]}).json()["id"]
    run = wait_run(client, rid, done)
    assert run["status"] == "completed", run["error"]
    s = run["summary"]
    assert 9.0 - 0.3 <= s["distance_m"] <= 10.0 + 0.5 and s["collisions"] == 0
    # the lowest point of the body (0.1 m radius, side thrusters 0.18 m out) is near 16.2 m
    assert seabed[0] - 16.0 - 0.3 <= s["min_clearance_m"] <= seabed[1] - 16.0
    pb = client.get(f"/api/runs/{rid}/recording?columns=t,cross_track").json()
    assert all(x is not None for x in pb["data"]["cross_track"][1:])


def test_bad_uploads_name_the_check_and_leave_no_file_or_row(client, data):
    before_rows, before_files = client.get("/api/terrains").json(), terrain_files(data)

    def refused(resp, status: int, *words: str):
        assert resp.status_code == status, resp.text
        msg = resp.json()["detail"]["message"]
        for w in words:
            assert w in msg, (w, msg)
        assert client.get("/api/terrains").json() == before_rows
        assert terrain_files(data) == before_files

    rng = np.random.default_rng(1)
    refused(client.post("/api/terrains", files={"file": ("noise.stl", rng.bytes(5000))}), 400, "noise.stl", "format")
    # a binary STL header claiming far more triangles than the bytes hold
    liar = b"\0" * 80 + struct.pack("<I", 6_000_000) + rng.bytes(50 * 10)
    refused(client.post("/api/terrains", files={"file": ("liar.stl", liar)}), 400, "liar.stl", "6000000")
    refused(client.post("/api/terrains", files={"file": ("big.stl", b"\0" * (UPLOAD_CAP + 100_000))}), 413, "cap")

    def chunks():  # no content-length: the cap is counted as the body streams in
        for _ in range(40):
            yield b"\0" * 100_000

    refused(client.post("/api/terrains", content=chunks(),
                        headers={"content-type": "multipart/form-data; boundary=xyz"}), 413, "cap")
    r = client.post("/api/terrains", files={"file": ("block.stl", box_stl())}, data={"up": "sideways"})
    refused(r, 400, "sideways")
    assert problem_paths(r) == ["up"]
    r = client.post("/api/terrains", files={"file": ("block.stl", box_stl())}, data={"scale": "-2"})
    refused(r, 400, "scale")
    refused(client.post("/api/terrains", data={"up": "ned"}), 422, "file")


def test_bad_missions_name_the_field_and_change_nothing(client):
    before = client.get("/api/missions").json()
    cases = [
        ({"version": 1, "segments": [{"type": "teleport"}]}, "segments.0"),
        ({"version": 1, "segments": [{"type": "lawnmower", "polygon_ne_m": [[0, 0], [10, 0], [10, 10]], "overlap": -0.5}]},
         "segments.0.lawnmower.overlap"),
        ({"version": 2, "segments": [{"type": "joystick", "duration_s": 1}]}, "version"),
    ]
    for doc, path in cases:
        r = client.post("/api/missions", json=doc)
        assert r.status_code == 400, r.text
        assert any(p.startswith(path) for p in problem_paths(r)), (path, r.json())
    nan = client.post("/api/missions", json={"text": "version: 1\nsegments:\n  - type: waypoints\n"
                                                     "    points_ned_m: [[0, 0, 5], [10, 0, .nan]]\n"})
    assert nan.status_code == 400
    p = nan.json()["detail"]["problems"][0]
    assert p["path"].endswith("points_ned_m.1.2") and p["value"] == "NaN"
    yaml_err = client.post("/api/missions", content="version: 1\nsegments: [", headers={"content-type": "text/yaml"})
    assert yaml_err.status_code == 400 and problem_paths(yaml_err) == ["<yaml>"]
    missing = client.post("/api/missions", content=joystick_yaml(2.0, terrain="abcdefabcdef"),
                          headers={"content-type": "application/x-yaml"})
    # a reference to no stored terrain: 422 naming the field (mission.resolve.StoreResolver)
    assert missing.status_code == 422 and problem_paths(missing) == ["terrain"]
    assert client.post("/api/missions", content=b"{", headers={"content-type": "application/json"}).status_code == 400
    assert client.post("/api/missions", content=b"x", headers={"content-type": "image/png"}).status_code == 415
    assert client.get("/api/missions").json() == before

    # validate without saving, update, refused update keeps the old spec
    ok = client.post("/api/missions/validate", json={"text": joystick_yaml(3.0, "v")})
    assert ok.status_code == 200 and ok.json()["spec"]["name"] == "v"
    assert client.get("/api/missions").json() == before
    m = add_mission(client, joystick_yaml(3.0, "first"))
    doc = dict(m["spec"], name="renamed")
    put = client.put(f"/api/missions/{m['id']}", json=doc)
    assert put.status_code == 200 and put.json()["name"] == "renamed"
    bad = client.put(f"/api/missions/{m['id']}", json=dict(doc, seed=-1))
    assert bad.status_code == 400 and problem_paths(bad) == ["seed"]
    assert client.get(f"/api/missions/{m['id']}").json()["name"] == "renamed"
    assert client.put("/api/missions/000000000000", json=doc).status_code == 404
    assert client.post("/api/runs", json={"mission_id": "000000000000"}).status_code == 404
    assert client.post("/api/runs", json={}).status_code == 422
    assert client.get("/api/missions/schema").json()["title"].startswith("seasnake mission")


def test_cancel_a_running_run_and_health_answers_while_it_simulates(client):
    m = add_mission(client, joystick_yaml(3600.0, "long"))
    rid = client.post("/api/runs", json={"mission_id": m["id"]}).json()["id"]
    wait_run(client, rid, simulating)
    # the simulation runs in another process: the API is not held up by it
    lat = []
    for _ in range(40):
        t0 = time.perf_counter()
        assert client.get("/api/health").json()["runs_running"] == 1
        lat.append(time.perf_counter() - t0)
        time.sleep(0.02)
    p95 = float(np.percentile(lat, 95))
    print(f"\nhealth latency during a run: median {statistics.median(lat) * 1e3:.1f} ms, p95 {p95 * 1e3:.1f} ms")
    assert p95 < 1.0
    running = client.get(f"/api/runs/{rid}").json()
    assert running["status"] == "running" and 0.0 < running["progress"] < 0.5 and running["eta_s"] is not None
    c = client.post(f"/api/runs/{rid}/cancel")
    assert c.status_code == 200 and c.json()["cancel_requested"]
    run = wait_run(client, rid, done, 30.0)
    assert run["status"] == "cancelled" and "recording.npz" in run["files"]
    pb = client.get(f"/api/runs/{rid}/recording?columns=t").json()
    assert running["sim_time_s"] - 0.5 <= pb["data"]["t"][-1] < 3600.0
    again = client.post(f"/api/runs/{rid}/cancel")
    assert again.status_code == 409 and "cancelled" in again.json()["detail"]["message"]


def test_restart_finds_everything_and_shows_the_stopped_run_interrupted(data):
    with TestClient(app_for(data, plots=True)) as c:
        t = c.post("/api/terrains", files={"file": ("block.stl", box_stl())}, data={"up": "ned", "name": "my block"}).json()
        m = add_mission(c, joystick_yaml(3.0, "short", terrain=t["id"]))
        rid = c.post("/api/runs", json={"mission_id": m["id"]}).json()["id"]
        first = wait_run(c, rid, done)
        assert first["status"] == "completed"
        assert {"track.png", "errors.png"} <= set(first["files"])
        long_m = add_mission(c, joystick_yaml(3600.0, "long"))
        lid = c.post("/api/runs", json={"mission_id": long_m["id"]}).json()["id"]
        wait_run(c, lid, simulating)
        counts = {k: len(c.get(f"/api/{k}").json()) for k in ("terrains", "missions", "runs")}
        npz = c.get(f"/api/runs/{rid}/files/recording.npz").content
    # the app stopped with the long run going
    with TestClient(app_for(data)) as c:
        assert {k: len(c.get(f"/api/{k}").json()) for k in ("terrains", "missions", "runs")} == counts  # no re-seed
        assert c.get(f"/api/terrains/{t['id']}").json()["name"] == "my block"
        assert c.get(f"/api/missions/{m['id']}").json()["spec"]["segments"][0]["duration_s"] == 3.0
        again = c.get(f"/api/runs/{rid}").json()
        assert again["status"] == "completed" and again["summary"] == first["summary"]
        assert c.get(f"/api/runs/{rid}/files/recording.npz").content == npz
        png = c.get(f"/api/runs/{rid}/files/track.png")
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
        stopped = c.get(f"/api/runs/{lid}").json()
        assert stopped["status"] == "interrupted" and "running" in stopped["error"]
        # and the worker takes new runs after the restart
        rid2 = c.post("/api/runs", json={"mission_id": m["id"]}).json()["id"]
        assert wait_run(c, rid2, done)["status"] == "completed"


def test_the_viewer_runs_beside_the_api_over_the_same_store(data):
    """With a viewer port, the lifespan starts viser; its backend sees what the API stored,
    saves missions and starts runs through the same validation and worker."""
    with TestClient(app_for(data, viewer_port=0)) as c:
        v = c.get("/api/viewer").json()
        assert v["enabled"] and v["port"] > 0 and v["url"].endswith(f":{v['port']}/")
        backend = c.app.state.viewer.backend
        up = c.post("/api/terrains", files={"file": ("block.stl", box_stl())}, data={"up": "ned"}).json()
        assert up["id"] in dict(backend.list_terrains())
        assert len(backend.terrain_mesh(up["id"]).faces) == 12
        with pytest.raises(ValueError, match="segments"):
            backend.save_mission({"version": 1, "segments": []})
        mid = backend.save_mission({"version": 1, "name": "drawn", "terrain": up["id"], "sensor_noise": False,
                                    "start": {"position_ned_m": [0, 0, 20]},
                                    "segments": [{"type": "joystick", "duration_s": 3.0}]})
        assert c.get(f"/api/missions/{mid}").json()["name"] == "drawn"
        rid = backend.start_run(mid)
        run = wait_run(c, rid, done)
        st = backend.run_status(rid)
        assert run["status"] == "completed" and st.finished and st.succeeded and st.progress == 1.0
        assert rid in dict(backend.list_runs())
        pb = backend.run_playback(rid)
        assert pb.terrain_id == up["id"] and len(pb.recording) == c.get(f"/api/runs/{rid}/recording").json()["rows"]


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serve_fails_fast_when_a_port_is_taken(tmp_path, monkeypatch):
    import socket

    from seasnake.server.serve import ServeError, default_data_dir, serve

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = taken.getsockname()[1]
        with pytest.raises(ServeError, match=f"API port {busy} .* in use.*--port"):
            serve(port=busy, viewer_port=_free_port(), data_dir=tmp_path / "a")
        with pytest.raises(ServeError, match=f"viewer port {busy} .* in use.*--viewer-port"):
            serve(port=_free_port(), viewer_port=busy, data_dir=tmp_path / "b")
    with pytest.raises(ServeError, match="two different ports"):
        serve(port=8123, viewer_port=8123, data_dir=tmp_path / "c")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()  # nothing started
    monkeypatch.setenv("SEASNAKE_DATA_DIR", str(tmp_path / "env"))
    assert default_data_dir() == tmp_path / "env"
    monkeypatch.delenv("SEASNAKE_DATA_DIR")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert default_data_dir() == tmp_path / "xdg" / "seasnake"


def test_serve_answers_on_loopback_and_stops_cleanly(tmp_path):
    """The real entry point in its own process: first page, then Ctrl-C (SIGINT) ends it
    cleanly; a second serve on the same data directory is refused with the reason."""
    import signal
    import subprocess
    import sys
    import urllib.request

    port = _free_port()
    code = f"from seasnake.server.serve import serve; serve(port={port}, viewer_port=None, data_dir={str(tmp_path / 'd')!r})"
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        while True:
            assert p.poll() is None, p.stdout.read()
            assert time.perf_counter() - t0 < 60, "no page after 60 s"
            try:
                page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2).read().decode()
                break
            except OSError:
                time.sleep(0.05)
        print(f"\nseasnake serve -> first page: {time.perf_counter() - t0:.2f} s")
        assert 'id="terrain-upload"' in page
        code2 = f"from seasnake.server.serve import serve; serve(port={_free_port()}, viewer_port=None, data_dir={str(tmp_path / 'd')!r})"
        second = subprocess.run([sys.executable, "-c", code2], capture_output=True, text=True, timeout=60)
        assert second.returncode != 0 and "in use by another open Store" in second.stderr
    finally:
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=30)
    assert p.returncode == 0, out
    assert f"dashboard http://127.0.0.1:{port}/" in out and "Application shutdown complete" in out


def test_openapi_docs_page_is_served_without_a_cdn(client):
    page = client.get("/docs")
    assert page.status_code == 200
    assert "/docs-assets/swagger-ui-bundle.js" in page.text and "//cdn" not in page.text
    js = client.get("/docs-assets/swagger-ui-bundle.js")
    assert js.status_code == 200 and len(js.content) > 100_000
    assert client.get("/docs-assets/swagger-ui.css").status_code == 200
    spec = client.get("/openapi.json").json()
    assert "/api/runs" in spec["paths"] and "/api/terrains" in spec["paths"]
