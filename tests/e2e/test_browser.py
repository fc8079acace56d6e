"""End to end in a real headless Chromium (Debian's, driven by Playwright): ``seasnake serve``
runs as a subprocess on free loopback ports over a temporary data directory, and the test works
the dashboard and the 3D viewer embedded in it as a user would.

- dashboard: a bad upload (random bytes) shows the loader's error and leaves no terrain; a small
  seabed STL (z up) uploads and is listed;
- viewer (the dashboard's iframe): the seabed is picked, three clicks on the canvas add three
  waypoints, speed and name are set and "Save mission" stores it (checked through the REST API:
  three waypoints 2.5 m off that seabed), "Start run" queues it;
- dashboard: the run's status goes to completed and its summary, files and plots show;
- viewer, Playback tab: the run is picked, dragging the "Time (s)" slider moves the head pose
  shown to the recorded pose at that time, and "Play" advances it; its update rate is measured.

Screenshots of each stage and the figures (serve to first page load, playback rate) go to
``tests/e2e/artifacts/`` (kept as artefacts, not committed). ``SEASNAKE_E2E_BIG=1`` adds a
measurement of a 1M-triangle upload until the viewer shows it (not in the default run).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import trimesh

from seasnake.world.terrain import load_terrain_file

# under pytest-xdist (--dist loadgroup) the whole module runs in one worker: its tests share one
# browser and one ``seasnake serve`` (module fixtures), run in order, and write METRICS to one
# artifacts/metrics.json
pytestmark = pytest.mark.xdist_group("e2e_browser")

CHROMIUM = shutil.which("chromium")
NO_CHROMIUM = "Debian chromium not installed (apt-get install chromium); the browser tests need it"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1280, "height": 900}
ARTIFACTS = Path(__file__).resolve().parent / "artifacts"
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 20.0
RUN_TIMEOUT_S = 90.0
BIG = os.environ.get("SEASNAKE_E2E_BIG") == "1"

# the seabed: 40 m x 40 m, 1 m cells, 20 m deep at its centre sloping down 0.15 m/m to the east,
# 0.3 m bumps; a z-up file (x east, y north)
SEABED_SIZE_M, SEABED_DEPTH_M, SEABED_SLOPE = 40.0, 20.0, 0.15
STANDOFF_M = 2.5  # the viewer's default offset, along the surface normal
SPEED_M_S = 0.5
MISSION_NAME = "e2e seabed waypoints"
# clicks (px) from the scene canvas's centre, where the viewer aims its camera at the terrain:
# about 8 px per metre at this terrain size, so legs of roughly 6-9 m
CLICK_OFFSETS_PX = [(-35, 30), (35, 30), (35, -35)]
PLAYBACK_MEASURE_MS = 3000

METRICS: dict[str, float] = {}
"""Figures measured here; written to artifacts/metrics.json and printed at the end."""


# ---------------------------------------------------------------------------- helpers


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(predicate, timeout_s: float = 15.0, what: str = "condition", poll_s: float = 0.1):
    """predicate()'s first truthy value, polled until ``timeout_s``; AssertionError naming ``what``."""
    end = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(poll_s)


def seabed_stl(path: Path, size_m: float = SEABED_SIZE_M, cell_m: float = 1.0) -> Path:
    """A seabed-like heightfield as binary STL, z up (x east, y north, z = -depth), normals up."""
    n = int(round(size_m / cell_m)) + 1
    xs = np.linspace(-size_m / 2, size_m / 2, n)
    x, y = np.meshgrid(xs, xs, indexing="xy")
    z = -(SEABED_DEPTH_M + SEABED_SLOPE * x + 0.3 * np.sin(0.5 * x) * np.cos(0.4 * y))
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.vstack([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    mesh = trimesh.Trimesh(np.column_stack([x.ravel(), y.ravel(), z.ravel()]), faces, process=False)
    assert mesh.face_normals[:, 2].min() > 0.9  # wound upward: the side the viewer looks from
    path.write_bytes(mesh.export(file_type="stl"))
    return path


@dataclass
class Server:
    """A running ``seasnake serve``: URLs, process, log file, start-up times (s)."""

    base: str
    proc: subprocess.Popen
    log_path: Path
    data_dir: Path
    viewer_port: int = 0
    viewer_url: str = ""
    times: dict[str, float] = field(default_factory=dict)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def get(self, path: str, timeout_s: float = 10.0):
        """GET base + path as JSON; AssertionError with the body on an HTTP error."""
        try:
            with urllib.request.urlopen(self.base + path, timeout=timeout_s) as r:
                return json.loads(r.read())
        except urllib.error.HTTPError as exc:
            raise AssertionError(f"GET {path}: HTTP {exc.code}: {exc.read()[:2000]!r}") from None


PORT_TRIES = 3
"""Starts of ``seasnake serve`` on new free ports when the ones picked were taken meanwhile
(another test process, e.g. a pytest-xdist worker, may bind a port between the pick and the
server's bind)."""


def launch_server(tmp: Path) -> tuple[Server, float]:
    """``seasnake serve`` started on two free loopback ports; (server, perf_counter at start)."""
    port = free_port()
    viewer_port = free_port()
    while viewer_port == port:
        viewer_port = free_port()
    data = tmp / "data"
    log_path = tmp / "serve.log"
    cmd = [sys.executable, "-m", "seasnake.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
           "--viewer-port", str(viewer_port), "--data-dir", str(data)]
    with open(log_path, "wb") as log:
        t0 = time.perf_counter()
        # unbuffered: the log is read while the server runs
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    srv = Server(base=f"http://127.0.0.1:{port}", proc=proc, log_path=log_path, data_dir=data, viewer_port=viewer_port)
    return srv, t0


def start_server(tmp: Path, page) -> Server:
    """``seasnake serve`` as a subprocess; ``page`` polls ``/`` until the first load. The
    caller stops it (``stop_server``) whatever happens; here it is stopped on any failure."""
    srv, t0 = launch_server(tmp)
    tries = 1
    try:
        while True:
            if srv.proc.poll() is not None:
                if tries < PORT_TRIES and "already in use" in srv.log():
                    # a port was taken between the pick and the bind: again on other ports
                    tries += 1
                    srv, t0 = launch_server(tmp)
                    continue
                raise AssertionError(f"seasnake serve exited with code {srv.proc.returncode}:\n{srv.log()}")
            if time.perf_counter() - t0 > START_TIMEOUT_S:
                raise AssertionError(f"no page at {srv.base}/ after {START_TIMEOUT_S} s:\n{srv.log()}")
            try:
                resp = page.goto(srv.base + "/", wait_until="load", timeout=10_000)
            except Exception as exc:  # net::ERR_CONNECTION_REFUSED until uvicorn listens
                if "ERR_CONNECTION_REFUSED" not in str(exc):
                    raise
                time.sleep(0.1)
                continue
            if resp is not None and resp.ok:
                break
            time.sleep(0.1)
        srv.times["serve_to_first_page_load_s"] = time.perf_counter() - t0
        page.wait_for_selector("body[data-ready='1']", timeout=30_000)
        srv.times["serve_to_dashboard_ready_s"] = time.perf_counter() - t0
        health = srv.get("/api/health")
        assert health["status"] == "ok", health
        viewer = srv.get("/api/viewer")
        assert viewer["enabled"] and viewer["port"] == srv.viewer_port, viewer
        srv.viewer_url = viewer["url"]
    except BaseException:
        stop_server(srv)
        raise
    return srv


def stop_server(srv: Server) -> int | None:
    """SIGTERM, then SIGKILL after STOP_TIMEOUT_S; the exit code (None if it had to be killed)."""
    p = srv.proc
    if p.poll() is not None:
        return p.returncode
    p.terminate()
    try:
        return p.wait(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=10)
        return None


def labelled(scope, text: str):
    """The viser control that the label ``text`` names (its ``label[for]``)."""
    label = scope.locator("label").filter(has_text=re.compile(rf"^\s*{re.escape(text)}\s*$")).first
    label.wait_for(timeout=15_000)
    ident = label.get_attribute("for")
    assert ident, f"label {text!r} has no for attribute"
    control = scope.locator(f"[id='{ident}']")
    if control.count() == 0:
        # viser 1.1's text input keeps Mantine's generated id, not the one its label names:
        # take the input of the nearest element that holds both
        control = label.locator("xpath=ancestor::*[.//input][1]").locator("input").first
    return control


def scene_canvas_box(frame) -> dict:
    """Bounding box, in main-page coordinates, of the largest canvas (the 3D scene, not a plot)."""
    boxes = [b for b in (c.bounding_box() for c in frame.locator("canvas").all()) if b]
    assert boxes, "no canvas in the viewer"
    return max(boxes, key=lambda b: b["width"] * b["height"])


POSE_RE = re.compile(r"t = ([-\d.]+) s, head NED = \(([-\d.]+), ([-\d.]+), ([-\d.]+)\) m")


def pose(frame) -> tuple[float, np.ndarray]:
    """(t s, head NED (3,) m) as the Playback tab shows them."""
    text = frame.get_by_text("head NED").first.inner_text()
    m = POSE_RE.search(text)
    assert m, f"no pose in {text!r}"
    return float(m.group(1)), np.array([float(m.group(i)) for i in (2, 3, 4)])


def choose(frame, dropdown: str, option) -> None:
    frame.get_by_role("combobox", name=dropdown).click()
    frame.get_by_role("option", name=option).click()


def canvas_click(page, x: float, y: float) -> None:
    # move, let viser's hover settle, then press: under software GL a press right after a move
    # is sometimes not taken as a click
    page.mouse.move(x, y)
    time.sleep(0.3)
    page.mouse.down()
    page.mouse.up()


def shot(page, name: str, *, frame_only: bool = False) -> None:
    path = ARTIFACTS / f"{name}.png"
    if frame_only:
        page.locator("#viewer-frame").screenshot(path=str(path))
    else:
        # the viewer stops drawing while its iframe is scrolled out of view: bring it back and
        # let it paint, so the full-page shot shows the scene too
        page.evaluate("window.scrollTo(0, 0)")
        time.sleep(0.5)
        page.screenshot(path=str(path), full_page=True)


def dismiss_notices(frame) -> None:
    """Close viser's notifications (the "Software WebGL rendering detected" toast covers part
    of the scene in the screenshots)."""
    for button in frame.locator(".mantine-Notification-root button").all():
        try:
            button.click(timeout=2_000)
        except Exception:  # gone by itself meanwhile
            pass


def wait_rendered(vframe, min_triangles: int, max_triangles: int | None = None, timeout_ms: int = 60_000) -> None:
    """Until a frame the viewer rendered has between min and max triangles (viser's test hook)."""
    vframe.wait_for_function(
        """([lo, hi]) => { const r = window.__viserTestpoints && window.__viserTestpoints.rendererInfo;
                          const n = r ? r.render.triangles : 0; return n >= lo && (hi === null || n <= hi); }""",
        arg=[min_triangles, max_triangles], timeout=timeout_ms, polling=100)


# ---------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def artifacts():
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    yield ARTIFACTS
    if METRICS:
        (ARTIFACTS / "metrics.json").write_text(json.dumps(METRICS, indent=1, sort_keys=True) + "\n")
        print("\ne2e figures: " + ", ".join(f"{k} = {v:.3g}" for k, v in sorted(METRICS.items())))


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip(NO_CHROMIUM)
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    try:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()
    finally:
        pw.stop()


@pytest.fixture(scope="module")
def served(browser, artifacts, tmp_path_factory):
    """(server, dashboard page): ``seasnake serve`` started after the browser, so the time to
    the first page load is the server's; always stopped at the end (SIGTERM, then SIGKILL)."""
    tmp = tmp_path_factory.mktemp("serve")
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    srv = None
    try:
        srv = start_server(tmp, page)
        METRICS.update(srv.times)
        yield srv, page
    finally:
        try:
            context.close()
        finally:
            if srv is not None:
                code = stop_server(srv)
                # SIGTERM is a clean stop: the lifespan closes the worker, viewer and store, exit 0
                assert code == 0 and "Application shutdown complete" in srv.log(), (
                    f"seasnake serve did not stop cleanly (exit code {code}); log tail:\n{srv.log()[-3000:]}")


# ------------------------------------------------------------------------------- tests


def test_a_bad_upload_shows_the_error_and_leaves_no_terrain(served, tmp_path):
    srv, page = served
    shot(page, "01_dashboard_loaded")
    before = srv.get("/api/terrains")
    folders = sorted(p.name for p in (srv.data_dir / "terrains").iterdir())
    noise = np.random.default_rng(6).bytes(4096)
    page.set_input_files("#terrain-file", files=[{"name": "noise.stl", "mimeType": "model/stl", "buffer": noise}])
    page.select_option("#terrain-up", "z_up")
    page.click("#terrain-upload-submit")
    box = page.locator("[data-testid=terrain-upload-error]")
    box.wait_for(state="visible", timeout=15_000)
    message = box.locator("[data-testid=error-message]").inner_text()
    assert "noise.stl" in message and "format" in message, message
    assert box.locator("[data-testid=error-problem][data-path=file]").count() == 1
    assert page.locator("[data-testid=terrain-upload-status]").inner_text() == "upload refused"
    shot(page, "02_dashboard_bad_upload")
    assert srv.get("/api/terrains") == before
    assert sorted(p.name for p in (srv.data_dir / "terrains").iterdir()) == folders
    names = page.locator("[data-testid=terrain-name]").all_inner_texts()
    assert "noise.stl" not in names and len(names) == len(before)


def test_upload_draw_save_run_and_play_back(served, tmp_path):
    srv, page = served
    t_test = time.perf_counter()

    # -- dashboard: upload the seabed -----------------------------------------------------
    stl = seabed_stl(tmp_path / "e2e_seabed.stl")
    terrain_ned = load_terrain_file(stl, up="z_up").mesh  # what the store keeps (NED)
    page.set_input_files("#terrain-file", str(stl))
    page.select_option("#terrain-up", "z_up")
    page.fill("#terrain-scale", "1")
    page.click("#terrain-upload-submit")
    page.get_by_text(re.compile(r"^added e2e_seabed(\.stl)?: 3200 triangles$")).wait_for(timeout=30_000)
    assert page.locator("[data-testid=terrain-upload-error]").is_hidden()
    row = page.locator("[data-testid=terrain-row]").filter(has_text="e2e_seabed.stl")
    row.wait_for()
    assert row.locator("[data-testid=terrain-triangles]").inner_text() == "3200"
    (terrain,) = [t for t in srv.get("/api/terrains") if t["filename"] == "e2e_seabed.stl"]
    assert terrain["up"] == "z_up" and terrain["stats"]["triangles"] == len(terrain_ned.faces) == 3200
    tid = terrain["id"]
    shot(page, "03_dashboard_terrain_uploaded")

    # -- viewer (the dashboard's iframe): pick the seabed, click three waypoints ----------------
    frame = page.frame_locator("#viewer-frame")
    vframe = page.locator("#viewer-frame").element_handle().content_frame()
    page.locator("#viewer-frame").scroll_into_view_if_needed()
    frame.get_by_role("tab", name="Mission").wait_for(timeout=30_000)
    dismiss_notices(frame)
    label = f"{terrain['name']} (3200 triangles)"
    wait_for(lambda: _has_option(frame, "Terrain", label), timeout_s=15.0, what=f"terrain option {label!r}")
    choose(frame, "Terrain", label)
    frame.get_by_text("3,200 of 3,200 faces shown").wait_for(timeout=30_000)
    # the seabed drawn, the pipeline shown before (57,880 faces) gone
    wait_rendered(vframe, 3200, 50_000)
    click_box = frame.get_by_role("checkbox", name="Click adds waypoints")
    click_box.check()
    assert click_box.is_checked()
    frame.get_by_text("0 waypoints", exact=True).wait_for()
    shot(page, "04_viewer_seabed", frame_only=True)

    box = scene_canvas_box(frame)
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    for k, (dx, dy) in enumerate(CLICK_OFFSETS_PX, start=1):
        canvas_click(page, cx + dx, cy + dy)
        frame.get_by_text(f"{k} waypoint{'s' if k > 1 else ''}", exact=True).wait_for(timeout=15_000)
    shot(page, "05_viewer_three_waypoints", frame_only=True)

    speed = labelled(frame, "Speed (m/s)")
    speed.fill(str(SPEED_M_S))
    speed.press("Tab")
    name = labelled(frame, "Mission name")
    name.fill(MISSION_NAME)
    name.press("Tab")
    time.sleep(0.3)  # the GUI values reach the server before the save click
    frame.get_by_role("button", name="Save mission").click()
    saved = frame.get_by_text(re.compile(r"Saved mission [0-9a-f]{12}"))
    saved.wait_for(timeout=15_000)
    mid = re.search(r"Saved mission ([0-9a-f]{12})", saved.inner_text()).group(1)
    shot(page, "06_viewer_mission_saved", frame_only=True)

    # -- the mission through the REST API ------------------------------------------------------
    missions = {m["id"]: m for m in srv.get("/api/missions")}
    assert mid in missions, f"mission {mid} not in GET /api/missions"
    spec = missions[mid]["spec"]
    assert spec["name"] == MISSION_NAME and spec["terrain"] == tid
    (seg,) = spec["segments"]
    assert seg["type"] == "waypoints" and seg["speed_m_s"] == pytest.approx(SPEED_M_S)
    pts = np.array(seg["points_ned_m"], dtype=float)
    assert pts.shape == (3, 3)
    assert np.allclose(spec["start"]["position_ned_m"], pts[0], atol=1e-3)
    # each waypoint is the clicked seabed point plus 2.5 m along its face normal (up): above the
    # seabed, and its nearest seabed point no farther than the stand-off
    _, dist, _ = trimesh.proximity.closest_point(terrain_ned, pts)
    assert np.all(dist <= STANDOFF_M + 1e-3) and np.all(dist > STANDOFF_M - 0.6), dist
    lo, hi = terrain_ned.bounds
    assert np.all((pts[:, :2] > lo[:2]) & (pts[:, :2] < hi[:2])), pts
    below = trimesh.proximity.closest_point(terrain_ned, pts + [0.0, 0.0, STANDOFF_M])[1]
    assert np.all(below < 0.3), "the waypoints are not 2.5 m above the seabed"
    legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.all(legs > 2.0), f"clicks landed too close together: legs {legs} m"
    METRICS["mission_leg_lengths_m_max"] = float(legs.max())

    # -- run it from the viewer; follow it in the dashboard --------------------------------------
    frame.get_by_role("button", name="Start run").click()
    queued = frame.get_by_text(re.compile(r"Run [0-9a-f]{12}"))
    queued.wait_for(timeout=15_000)
    rid = re.search(r"Run ([0-9a-f]{12})", queued.first.inner_text()).group(1)
    runs = srv.get(f"/api/runs?mission_id={mid}")
    assert [r["id"] for r in runs] == [rid], runs
    t_run = time.perf_counter()
    show = page.locator(f"[data-testid=run-row][data-id='{rid}'] [data-testid=run-view]")
    show.wait_for(timeout=15_000)  # the dashboard's run list refreshes every 3 s
    show.click()
    page.locator("[data-testid=run-status]").filter(has_text=re.compile("queued|running|completed")).wait_for()
    shot(page, "07_dashboard_run_in_progress")
    finished = page.locator("[data-testid=run-status]:is([data-status=completed], [data-status=failed], "
                            "[data-status=cancelled], [data-status=interrupted])")
    finished.wait_for(timeout=RUN_TIMEOUT_S * 1000)
    run = srv.get(f"/api/runs/{rid}")
    assert run["status"] == "completed", f"run {rid}: {run['status']}: {run['error']}"
    assert finished.get_attribute("data-status") == "completed"
    METRICS["run_wall_time_s"] = time.perf_counter() - t_run
    METRICS["run_sim_time_s"] = float(run["sim_time_s"] or 0.0)

    # the summary, files and plots of that run in the dashboard
    summary = run["summary"]
    assert summary and summary["collisions"] == 0, summary
    rows = page.locator("[data-testid=summary] [data-testid=summary-row]")
    rows.first.wait_for()
    keys = rows.evaluate_all("rs => rs.map(r => r.dataset.key)")
    assert {"duration_s", "distance_m", "collisions"} <= set(keys), keys
    assert set(keys) <= set(summary), set(keys) - set(summary)
    assert page.locator("[data-testid=summary-row][data-key=collisions] td").inner_text() == "0"
    shown_distance = float(page.locator("[data-testid=summary-row][data-key=distance_m] td").inner_text())
    assert shown_distance == pytest.approx(summary["distance_m"], abs=1e-3)
    # the robot flew the drawn legs (within the acceptance radius of the ends)
    assert 0.5 * legs.sum() < summary["distance_m"] < legs.sum() + 5.0, (summary["distance_m"], legs)
    files = page.locator("[data-testid=run-file]").evaluate_all("as => as.map(a => a.dataset.name)")
    assert "recording.npz" in files and "summary.json" in files, files
    assert set(files) == set(run["files"])
    plots = page.locator("[data-testid=run-plot]")
    assert plots.count() >= 1
    plots.first.scroll_into_view_if_needed()
    wait_for(lambda: plots.first.evaluate("img => img.complete && img.naturalWidth > 0"), what="a run plot to load")
    shot(page, "08_dashboard_run_summary")

    # -- viewer, Playback tab: pick the run, scrub, play -----------------------------------------
    page.locator("#viewer-frame").scroll_into_view_if_needed()
    frame.get_by_role("tab", name="Playback").click()
    wait_for(lambda: _has_option(frame, "Run", re.compile(re.escape(rid))), timeout_s=15.0, what=f"run {rid} in the Run list")
    choose(frame, "Run", re.compile(re.escape(rid)))
    frame.get_by_text("head NED").first.wait_for(timeout=15_000)
    rec = srv.get(f"/api/runs/{rid}/recording?columns=t,p_n&max_points=200000")
    t_rec = np.array(rec["data"]["t"], dtype=float)
    p_rec = np.array(rec["data"]["p_n"], dtype=float)
    assert rec["returned"] == rec["rows"] and len(t_rec) >= 10

    def recorded_head(t: float) -> np.ndarray:
        return np.array([np.interp(t, t_rec, p_rec[:, i]) for i in range(3)])

    t0, p0 = pose(frame)
    assert t0 == pytest.approx(t_rec[0], abs=0.01)
    assert np.allclose(p0, recorded_head(t0), atol=0.011)
    shot(page, "09_viewer_run_loaded", frame_only=True)

    slider = labelled(frame, "Time (s)")
    sb = slider.bounding_box()
    y = sb["y"] + sb["height"] / 2
    page.mouse.move(sb["x"] + 2, y)
    page.mouse.down()
    for f in np.linspace(0.05, 0.4, 8):  # a drag along the track, to 40 % of the run
        page.mouse.move(sb["x"] + f * sb["width"], y)
        time.sleep(0.03)
    page.mouse.up()
    span = t_rec[-1] - t_rec[0]
    wait_for(lambda: pose(frame)[0] > t_rec[0] + 0.25 * span, what="the pose text to follow the slider")
    time.sleep(0.3)  # the last drag position settles
    t1, p1 = pose(frame)
    assert t1 == pytest.approx(t_rec[0] + 0.4 * span, abs=0.1 * span)
    assert np.linalg.norm(p1 - p0) > 1.0, (p0, p1)  # the robot moved along the drawn legs
    assert np.allclose(p1, recorded_head(t1), atol=0.011), (p1, recorded_head(t1))
    # the keyboard moves it too: one step (the recording's row spacing) per arrow key
    thumb = slider if slider.get_attribute("role") == "slider" else slider.get_by_role("slider").first
    step = float(np.median(np.diff(t_rec)))
    thumb.focus()
    for _ in range(5):
        thumb.press("ArrowRight")
    wait_for(lambda: pose(frame)[0] > t1 + 4.5 * step, what="the pose to follow 5 arrow keys")
    time.sleep(0.3)
    t2, p2 = pose(frame)
    print(f"slider: drag to t = {t1:.2f} s, 5 x ArrowRight (step {step:.3f} s) to t = {t2:.2f} s")
    assert t2 == pytest.approx(t1 + 5 * step, abs=0.5 * step + 0.011)
    assert np.allclose(p2, recorded_head(t2), atol=0.011)
    shot(page, "10_viewer_after_scrub", frame_only=True)

    choose(frame, "Playback speed", re.compile(r"^1x$"))
    frame.get_by_role("button", name="Play").click()
    frame.get_by_role("button", name="Pause").wait_for()
    stats = vframe.evaluate(
        """async (ms) => {
            const leaf = () => [...document.querySelectorAll('p, div, span')].find(
                e => e.childElementCount === 0 && e.textContent.includes('head NED'));
            let last = leaf().textContent, changes = 0, frames = 0;
            const t0 = performance.now();
            await new Promise(done => {
              function step() {
                frames++;
                const el = leaf();
                if (el && el.textContent !== last) { changes++; last = el.textContent; }
                if (performance.now() - t0 < ms) requestAnimationFrame(step); else done();
              }
              requestAnimationFrame(step);
            });
            const s = (performance.now() - t0) / 1000;
            return {pose_updates_per_s: changes / s, animation_frames_per_s: frames / s, seconds: s};
        }""",
        PLAYBACK_MEASURE_MS,
    )
    shot(page, "11_viewer_playing", frame_only=True)
    t3, p3 = pose(frame)
    frame.get_by_role("button", name="Pause").click()
    frame.get_by_role("button", name="Play").wait_for()
    METRICS["playback_pose_updates_per_s"] = stats["pose_updates_per_s"]
    METRICS["playback_animation_frames_per_s"] = stats["animation_frames_per_s"]
    assert stats["pose_updates_per_s"] > 0.5, stats  # it played (not a speed check)
    assert t3 > t2 and np.allclose(p3, recorded_head(t3), atol=0.011)
    shot(page, "12_dashboard_end")
    METRICS["scenario_s"] = time.perf_counter() - t_test


def _has_option(frame, dropdown: str, option) -> bool:
    """Whether the viser dropdown lists ``option`` (opens and closes it)."""
    box = frame.get_by_role("combobox", name=dropdown)
    box.click()
    found = frame.get_by_role("option", name=option).count() > 0
    box.press("Escape")
    return found


@pytest.mark.skipif(not BIG, reason="measurement only: set SEASNAKE_E2E_BIG=1 (a 48 MiB, 1M-triangle upload)")
def test_measure_a_1m_triangle_upload_until_the_viewer_shows_it(served, tmp_path):
    from seasnake.world.collision import rough_wall

    srv, page = served
    mesh = rough_wall(1_000_000)
    path = tmp_path / "rough_wall_1m.stl"
    path.write_bytes(mesh.export(file_type="stl"))  # binary STL, NED coordinates
    METRICS["big_upload_file_mib"] = path.stat().st_size / 2**20
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.set_input_files("#terrain-file", str(path))
    page.select_option("#terrain-up", "ned")
    t0 = time.perf_counter()
    page.click("#terrain-upload-submit")
    page.get_by_text(re.compile(r"^added rough_wall_1m(\.stl)?: ")).wait_for(timeout=600_000)
    t_uploaded = time.perf_counter()
    (terrain,) = [t for t in srv.get("/api/terrains") if t["filename"] == "rough_wall_1m.stl"]
    n = terrain["stats"]["triangles"]
    assert n >= 1_000_000
    frame = page.frame_locator("#viewer-frame")
    vframe = page.locator("#viewer-frame").element_handle().content_frame()
    page.locator("#viewer-frame").scroll_into_view_if_needed()
    dismiss_notices(frame)
    label = f"{terrain['name']} ({n} triangles)"
    wait_for(lambda: _has_option(frame, "Terrain", label), timeout_s=60.0, what=f"terrain option {label!r}")
    t_listed = time.perf_counter()
    choose(frame, "Terrain", label)
    info = frame.get_by_text(re.compile(rf"of {n:,} faces shown"))
    info.wait_for(timeout=600_000)
    shown = int(info.inner_text().split(" of ")[0].replace(",", ""))
    t_info = time.perf_counter()
    wait_rendered(vframe, shown, timeout_ms=600_000)
    t_drawn = time.perf_counter()
    page.locator("#viewer-frame").screenshot(path=str(ARTIFACTS / "13_viewer_1m_terrain.png"))
    METRICS.update({
        "big_upload_request_s": t_uploaded - t0,
        "big_upload_return_to_viewer_listed_s": t_listed - t_uploaded,
        "big_upload_return_to_viewer_prepared_s": t_info - t_uploaded,
        "big_upload_return_to_viewer_drawn_s": t_drawn - t_uploaded,
        "big_upload_submit_to_viewer_drawn_s": t_drawn - t0,
        "big_display_faces": float(shown),
    })
