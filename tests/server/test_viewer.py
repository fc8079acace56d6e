"""The viser viewer in a real headless Chromium (Debian's, driven by Playwright): the page
renders the terrain, clicks on the canvas add waypoints to that browser's drawing only, saving
hands the backend a valid MissionSpec, and the time slider moves the robot.

The backend here is a small in-memory object holding the bundled steep wall and a short
synthetic recording. Screenshots go to pytest's temporary directory.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from seasnake.mission.recording import COLUMNS, Recording
from seasnake.mission.spec import parse_mission
from seasnake.mission.status import RunStatus
from seasnake.robot import build_model, eely500
from seasnake.server import scene as S
from seasnake.server.viewer import Playback, RunProgress, Viewer, ViewerBackend, ViewerError
from seasnake.world.terrain import load_terrain_file

# under pytest-xdist (--dist loadgroup) the whole module runs in one worker: the browser tests
# share one browser, viewer and page (module fixtures) and run in order (the save, reorder and
# play tests need the state the click and slider tests leave)
pytestmark = pytest.mark.xdist_group("viewer_browser")

CHROMIUM = shutil.which("chromium")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="Debian chromium not installed (apt-get install chromium)")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
VIEWPORT = {"width": 1280, "height": 720}
CLICKS = [(420, 250), (490, 280), (560, 310)]  # on the wall face, left of the docked control panel
DISPLAY_CAP = 20_000  # software GL in CI: decimate the 51,840-face wall for display
WALL_FACES = 38400  # steep_wall.json: face_index_range of the wall face


def synthetic_recording(n: int = 80, dt: float = 0.2) -> Recording:
    """The head runs 0.5 m/s north and sinks 0.3 m/s, 3.5 m off the wall, thrusters cycling."""
    t = np.arange(n) * dt
    data = {c.name: (np.zeros((n, c.width)) if c.components else np.zeros(n)) for c in COLUMNS}
    data["t"] = t
    data["p_n"] = np.column_stack([-10 + 0.5 * t, np.full(n, -3.5), 5 + 0.3 * t])
    data["quat_nb"] = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    data["q_joints"] = 0.3 * np.sin(t[:, None] + np.arange(8)[None, :])
    data["thrust"] = 40 * np.sin(t[:, None] + np.arange(12)[None, :])
    data["cross_track"] = 0.2 * np.sin(t)
    data["standoff_error"] = 0.1 * np.cos(t)
    data["coverage"] = t / t[-1]
    return Recording(data, summary={"coverage_pct": 42.0, "min_clearance_m": 1.2})


class MemoryBackend:
    def __init__(self):
        self.mesh = load_terrain_file("terrain/steep_wall.ply", up="ned").mesh
        self.recording = synthetic_recording()
        self.saved: list[dict] = []
        self.uploads: list[tuple[str, bytes]] = []

    def list_terrains(self):
        return [("steep_wall", "steep wall")]

    def terrain_mesh(self, terrain_id):
        return self.mesh

    def upload_terrain(self, filename, content):
        self.uploads.append((filename, content))
        raise ValueError(f"terrain {filename!r} failed check 'format': not STL, PLY, OBJ or GLB")

    def list_runs(self):
        return [("run1", "synthetic run")]

    def run_playback(self, run_id):
        cov = np.full(len(self.mesh.faces), np.nan)
        cov[:WALL_FACES] = np.linspace(0.0, 1.0, WALL_FACES)
        return Playback(self.recording, "steep_wall", path_ned=self.recording["p_n"][::10], coverage_faces=cov,
                        summary=self.recording.summary, label="synthetic run")

    def save_mission(self, doc):
        parse_mission(doc)  # raises MissionError (a ValueError) with the field path
        self.saved.append(doc)
        return f"m{len(self.saved)}"

    def start_run(self, mission_id):
        return "run1"

    def run_status(self, run_id):
        return RunProgress(RunStatus.COMPLETED, 1.0)


@pytest.fixture(scope="module")
def backend():
    return MemoryBackend()


@pytest.fixture(scope="module")
def viewer(backend):
    # port 0: viser binds a free port itself (a port picked beforehand could be taken meanwhile)
    v = Viewer(backend, build_model(eely500()), port=0, display_face_cap=DISPLAY_CAP).start()
    yield v
    v.stop()


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("Debian chromium not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    pw = sync_playwright().start()
    b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
    yield b
    b.close()
    pw.stop()


def wait_for(predicate, timeout_s: float = 15.0, what: str = "condition"):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def open_page(browser, viewer):
    """A new browser page on the viewer; returns (page, client id) once its terrain rendered."""
    before = set(viewer.client_ids())
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(viewer.url)
    new = wait_for(lambda: set(viewer.client_ids()) - before, what="the page's viser client")
    (cid,) = new
    page.wait_for_function(
        "n => window.__viserTestpoints && window.__viserTestpoints.rendererInfo.render.triangles >= n",
        arg=viewer.terrain("steep_wall").display.faces.shape[0], timeout=30_000,
    )
    return page, cid


def click_canvas(page, viewer, cid, xy, expect: int):
    # move, let the hover settle, then press: a press right after a move is sometimes not
    # taken as a click by viser's client under software rendering
    page.mouse.move(*xy)
    time.sleep(0.3)
    page.mouse.down()
    page.mouse.up()
    wait_for(lambda: len(viewer.drawing(cid).points_ned) == expect, what=f"waypoint {expect}")


def pose_text(page) -> str:
    return page.get_by_text("head NED").inner_text()


def parse_pose(text: str) -> tuple[float, np.ndarray]:
    m = re.search(r"t = ([-\d.]+) s, head NED = \(([-\d.]+), ([-\d.]+), ([-\d.]+)\) m", text)
    assert m, text
    return float(m.group(1)), np.array([float(m.group(i)) for i in (2, 3, 4)])


@pytest.fixture(scope="module")
def page1(browser, viewer):
    page, cid = open_page(browser, viewer)
    yield page, cid
    page.close()


# --------------------------------------------------------------------------------- tests


def test_backend_satisfies_the_protocol(backend):
    assert isinstance(backend, ViewerBackend)


@needs_chromium
def test_page_loads_and_canvas_renders(page1, viewer, tmp_path):
    page, cid = page1
    assert page.locator("canvas").count() >= 1
    assert viewer.shown_terrain(cid) == "steep_wall"
    shown = viewer.terrain("steep_wall").display
    assert shown.decimated and len(shown.faces) <= DISPLAY_CAP
    page.get_by_text(f"{len(shown.faces):,} of 51,840 faces shown").wait_for()
    page.screenshot(path=str(tmp_path / "viewer_loaded.png"))


@needs_chromium
def test_clicks_add_waypoints_to_that_client_only(page1, browser, viewer, backend, tmp_path):
    page, cid = page1
    for k, xy in enumerate(CLICKS, start=1):
        click_canvas(page, viewer, cid, xy, k)
    d = viewer.drawing(cid)
    assert d.points_ned.shape == (3, 3)
    # the hit points lie on the terrain surface, the waypoints 2.5 m off it toward the camera
    _, dist, _ = trimesh.proximity.closest_point(backend.mesh, d.hits_ned)
    assert np.all(dist < 1e-6)
    offset = d.points_ned - d.hits_ned
    assert np.allclose(np.linalg.norm(offset, axis=1), 2.5)
    cam_ned = S.viewer_to_ned(viewer._client(cid).client.camera.position)
    assert np.all(np.einsum("ij,ij->i", offset, cam_ned - d.hits_ned) > 0)
    # three different places on the wall, in the order clicked (screen right = south here)
    assert np.all(np.diff(d.hits_ned[:, 0]) < -1.0)
    page.get_by_text("3 waypoints").wait_for()
    page.screenshot(path=str(tmp_path / "three_waypoints.png"))

    page2, cid2 = open_page(browser, viewer)
    try:
        assert cid2 != cid and len(viewer.drawing(cid2).points_ned) == 0
        page2.get_by_text("0 waypoints").wait_for()
        click_canvas(page2, viewer, cid2, CLICKS[1], 1)
        assert len(viewer.drawing(cid2).points_ned) == 1
        assert np.array_equal(viewer.drawing(cid).points_ned, d.points_ned)  # untouched
    finally:
        page2.close()


@needs_chromium
def test_save_hands_the_backend_a_valid_mission(page1, viewer, backend):
    page, cid = page1
    d = viewer.drawing(cid)
    assert len(d.points_ned) == 3, "runs after the click test"
    n_saved = len(backend.saved)
    page.get_by_role("button", name="Save mission").click()
    wait_for(lambda: len(backend.saved) == n_saved + 1, what="save_mission")
    doc = backend.saved[-1]
    spec = parse_mission(doc)
    assert spec.terrain == "steep_wall"
    assert np.allclose(spec.segments[0].points_ned_m, d.points_ned, atol=1e-3)
    assert np.allclose(spec.start.position_ned_m, d.points_ned[0], atol=1e-3)
    page.get_by_text(f"Saved mission m{n_saved + 1}").wait_for()


@needs_chromium
def test_upload_goes_to_the_backend_and_its_error_is_shown(page1, backend):
    page, _ = page1
    page.locator("input[type=file]").set_input_files(
        files=[{"name": "notes.txt", "mimeType": "text/plain", "buffer": b"not a mesh"}])
    wait_for(lambda: backend.uploads, what="upload_terrain")
    assert backend.uploads[-1] == ("notes.txt", b"not a mesh")
    page.get_by_text("failed check 'format'").wait_for()


@needs_chromium
def test_reorder_and_delete_waypoints(page1, viewer):
    page, cid = page1
    before = viewer.drawing(cid)
    assert len(before.points_ned) == 3 and before.selected == 2, "runs after the click test"
    page.get_by_role("button", name="Move up").click()
    wait_for(lambda: viewer.drawing(cid).selected == 1, what="the selection to move up")
    assert np.array_equal(viewer.drawing(cid).points_ned, before.points_ned[[0, 2, 1]])
    page.get_by_role("button", name="Delete last").click()
    wait_for(lambda: len(viewer.drawing(cid).points_ned) == 2, what="delete last")
    assert np.array_equal(viewer.drawing(cid).points_ned, before.points_ned[[0, 2]])
    page.get_by_text("2 waypoints").wait_for()
    # a gizmo drag (its update event, as viser delivers it) moves the waypoint and its hit
    c = viewer._client(cid)
    d = viewer.drawing(cid)
    moved = d.points_ned[1] + [0.5, 0.0, -1.0]
    c._on_drag(1, c.wp_generation, SimpleNamespace(target=SimpleNamespace(position=tuple(moved))))
    after = viewer.drawing(cid)
    assert np.allclose(after.points_ned[1], moved) and np.allclose(after.hits_ned[1], d.hits_ned[1] + [0.5, 0.0, -1.0])
    page.get_by_text(f"({moved[0]:.2f}, {moved[1]:.2f}, {moved[2]:.2f}) m").wait_for()  # the list item
    c._on_drag(1, c.wp_generation - 1, SimpleNamespace(target=SimpleNamespace(position=(0.0, 0.0, 0.0))))
    assert np.allclose(viewer.drawing(cid).points_ned[1], moved)  # a stale gizmo is ignored
    page.get_by_role("button", name="Clear").click()
    wait_for(lambda: len(viewer.drawing(cid).points_ned) == 0, what="clear")
    page.get_by_text("0 waypoints").wait_for()


@needs_chromium
def test_time_slider_moves_the_robot(page1, viewer, backend, tmp_path):
    page, cid = page1
    page.get_by_role("tab", name="Playback").click()
    page.get_by_role("combobox", name="Run").click()
    page.get_by_role("option", name="synthetic run").click()
    page.get_by_text("t = 0.00 s").wait_for()
    page.get_by_text("coverage_pct").wait_for()  # the summary table
    t0, p0 = parse_pose(pose_text(page))
    assert np.allclose(p0, backend.recording["p_n"][0], atol=0.01)
    keys = page.evaluate("Object.keys(window.__viserSceneTree.getState())")
    assert {"/ned/robot/links", "/ned/robot/thrust", "/ned/robot/camera", "/ned/heat"} <= set(keys)

    slider_id = page.locator("label", has_text="Time (s)").get_attribute("for")
    box = page.locator(f"[id='{slider_id}']").bounding_box()
    page.mouse.click(box["x"] + 0.75 * box["width"], box["y"] + box["height"] / 2)
    wait_for(lambda: parse_pose(pose_text(page))[0] > 5.0, what="the pose text to follow the slider")
    t1, p1 = parse_pose(pose_text(page))
    expected = S.sample_at(backend.recording, viewer.playback_time(cid))
    assert t1 == pytest.approx(expected.t, abs=0.006)
    assert np.allclose(p1, expected.p_n, atol=0.006)
    assert np.linalg.norm(p1 - p0) > 1.0
    page.screenshot(path=str(tmp_path / "after_slider.png"), full_page=True)


@needs_chromium
def test_play_advances_the_pose_and_reports_the_update_rate(page1, viewer, backend, tmp_path):
    page, cid = page1
    if viewer.playback_time(cid) is None:
        pytest.skip("runs after the slider test, which loads the run")
    page.get_by_role("combobox", name="Playback speed").click()
    page.get_by_role("option", name="1x", exact=True).click()
    frames0 = viewer.frame_count
    page.get_by_role("button", name="Play").click()
    # count, in the page, how often the pose text changes and how often the page paints
    stats = page.evaluate(
        """async (ms) => {
            const el = [...document.querySelectorAll('p, div')].find(e => e.childElementCount === 0 && e.textContent.includes('head NED'));
            let last = el.textContent, changes = 0, frames = 0;
            const t0 = performance.now();
            await new Promise(done => {
              function step() {
                frames++;
                if (el.textContent !== last) { changes++; last = el.textContent; }
                if (performance.now() - t0 < ms) requestAnimationFrame(step); else done();
              }
              requestAnimationFrame(step);
            });
            const s = (performance.now() - t0) / 1000;
            return {pose_updates_per_s: changes / s, animation_frames_per_s: frames / s};
        }""",
        2000,
    )
    drawn = viewer.frame_count - frames0
    (tmp_path / "playback_rate.json").write_text(json.dumps({**stats, "server_frames": drawn}))
    print(f"headless Chromium playback: {stats}, server drew {drawn} frames")
    assert stats["pose_updates_per_s"] > 0.5  # the pose changed while playing (not a speed check)
    wait_for(lambda: not viewer._client(cid).playing, timeout_s=20.0, what="the playback to reach the end")
    page.get_by_role("button", name="Play").wait_for()  # the button says Play again at the end


def test_stop_leaves_no_threads(backend):
    before = set(threading.enumerate())
    v = Viewer(backend, build_model(eely500()), port=0).start()
    assert any(t.name == "seasnake-playback" for t in threading.enumerate())
    v.stop()
    wait_for(lambda: not (set(threading.enumerate()) - before), timeout_s=10.0, what="viewer threads to end")


def test_taken_port_fails_fast(backend):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        v = Viewer(backend, build_model(eely500()), port=port)
        with pytest.raises(ViewerError, match=str(port)):
            v.start()
    assert v.server is None
