"""Issue 11 items 1 and 7 against the real server: no web page can drive ``seasnake serve``.

Each case is the request a foreign page (or a DNS-rebinding one) would make, sent to the live
server on loopback; each asserts the status, that the error names the header, that the
server still answers and that nothing was written (the data directory's files and the API's
lists). Cases (``C01`` ... in the test names):

REST, foreign pages
  C01 foreign Origin, text/plain YAML POST /api/missions (a "simple" request, no preflight): 403
  C02 foreign Origin, JSON POST /api/missions: 403
  C03 foreign Origin, multipart terrain upload: 403, no file in the data directory
  C04 foreign Origin DELETE of a terrain and of a mission: 403, both still there
  C05 foreign Origin POST /api/runs (start a run): 403, no run
  C06 Origin: null (sandboxed frame, file: page) POST: 403
  C07 look-alike origins (http://127.0.0.1:PORT.evil.example, https://127.0.0.1:PORT, another
      local port): 403
  C08 two Origin headers, ours and a foreign one: 403
  C09 foreign Origin GET /api/missions (a cross-origin read) and OPTIONS preflight: 403, no
      Access-Control-Allow-Origin
  C10 Sec-Fetch-Site: cross-site without Origin, POST mission and multipart upload: 403
  C11 Sec-Fetch-Site: cross-site without Origin, GET /api/missions: 403
REST, DNS rebinding
  C12 Host: evil.example:PORT on GET /api/missions: 421
  C13 Host: evil.example:PORT on POST /api/missions (with the rebound page's Origin): 421
  C14 Host: evil.example (no port), Host: 0.0.0.0:PORT: 421
REST, allowed
  C15 the dashboard's own origins (127.0.0.1, localhost, the viewer's) and Sec-Fetch-Site
      same-origin: accepted
  C16 no Origin, no Sec-Fetch-Site (curl, the CLI), Host 127.0.0.1 / localhost / [::1]: accepted;
      the same text/plain YAML as C01 creates the mission (the attack body is a real one)
  C17 responses forbid framing by other sites (CSP frame-ancestors, X-Frame-Options)
Viewer (viser websocket and page)
  C18 websocket handshake with a foreign Origin: refused (403, body names Origin)
  C19 websocket handshake with Origin: null: refused
  C20 websocket handshake from a DNS-rebound page (Host and Origin evil.example:VPORT): 421
  C21 the viewer page with a rebound Host: 421
  C22 websocket handshake with the viewer's own origin, the dashboard's, and no Origin: accepted
  C23 the viewer page may be framed only by the dashboard (CSP frame-ancestors)
Viewer upload control (the real viser protocol, own origin)
  C24 an upload announced over the REST cap: refused before any part is kept, the message
      names the cap, the browser's transfer is released; nothing written
  C25 an upload whose parts exceed the size it announced: refused, nothing written
  C26 an upload in far more parts than its size needs: refused, nothing written
  C27 a valid small STL through the viewer: stored (the control works)
--allow-origin, --host
  C28 --allow-origin https://lab.example: its POST, its websocket and Host lab.example accepted;
      other origins still 403
  C29 --allow-origin '*' (and a path): serve refuses to start, naming --allow-origin
  C30 --host 0.0.0.0: stderr warns the API has no authentication; the banner prints
      0.0.0.0:PORT; another local address (127.0.0.2) is accepted as Host, evil.example is not
  C31 default loopback: no warning, the banner prints 127.0.0.1
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import httpx
import msgspec
import pytest
import trimesh
import viser
import websockets
import websockets.sync.client
import zstandard

FOREIGN = "https://evil.example"

MISSION_YAML = """\
version: 1
name: planted by another site
start:
  position_ned_m: [0.0, 0.0, 5.0]
segments:
  - type: waypoints
    points_ned_m: [[0.0, 0.0, 5.0], [5.0, 0.0, 5.0]]
"""


# ------------------------------------------------------------------------------ helpers


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def snapshot(srv) -> tuple[list[str], dict[str, list[str]]]:
    """What an attack could change: the data directory's files (but the SQLite files, which
    change on reads too) and the ids the API lists."""
    files = sorted(str(p.relative_to(srv.data_dir)) for p in srv.data_dir.rglob("*")
                   if p.is_file() and not p.name.startswith("seasnake."))
    ids = {k: sorted(x["id"] for x in srv.request("GET", f"/api/{k}").json()) for k in ("missions", "terrains", "runs")}
    return files, ids


def refused(r: httpx.Response, status: int, header: str) -> dict:
    """The response is ``status`` with the API's error body whose message and problem name ``header``."""
    assert r.status_code == status, r.text
    d = r.json()["detail"]
    assert f"{header} header" in d["message"], d
    assert d["problems"][0]["path"] == header, d
    assert "access-control-allow-origin" not in r.headers
    return d


def box_stl(extents=(4.0, 6.0, 2.0)) -> bytes:
    return trimesh.creation.box(extents=extents).export(file_type="stl")


@pytest.fixture
def unchanged(server):
    """Asserts at the end that the server answers and nothing was written."""
    before = snapshot(server)
    yield before
    assert server.alive()
    assert snapshot(server) == before


def ws_url(srv) -> str:
    return f"ws://127.0.0.1:{srv.viewer_port}/"


def viser_connect(srv, origin: str | None, **kw):
    return websockets.sync.client.connect(ws_url(srv), origin=origin, subprotocols=[f"viser-v{viser.__version__}"],
                                          max_size=None, open_timeout=20, proxy=None, **kw)


def raw_handshake(srv, host: str, origin: str | None) -> httpx.Response:
    """A websocket opening handshake sent as plain HTTP (to set any Host)."""
    headers = {"Host": host, "Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Version": "13",
               "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==", "Sec-WebSocket-Protocol": f"viser-v{viser.__version__}"}
    if origin is not None:
        headers["Origin"] = origin
    return httpx.get(f"http://127.0.0.1:{srv.viewer_port}/", headers=headers, timeout=10)


class ViserClient:
    """A browser tab as viser's client speaks to the server: the camera message that makes
    the server build the tab's GUI, then msgpack messages both ways (server frames: sizes,
    zstd-compressed msgpack, binary buffers)."""

    CAMERA = {"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [0.0, 0.0, 5.0], "fov": 1.0,
              "near": 0.01, "far": 1000.0, "image_height": 600, "image_width": 800, "look_at": [0.0, 0.0, 0.0],
              "up_direction": [0.0, 0.0, 1.0]}

    def __init__(self, ws):
        self.ws = ws
        self.seen: list[dict] = []
        self.send(self.CAMERA)

    def send(self, msg: dict) -> None:
        self.ws.send(msgspec.msgpack.encode(msg))

    def until(self, pred, timeout: float = 60.0) -> dict:
        """The first message, received so far or next, for which ``pred`` holds."""
        for m in self.seen:
            if pred(m):
                return m
        end = time.monotonic() + timeout
        while True:
            raw = self.ws.recv(timeout=max(0.01, end - time.monotonic()))
            n, c = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
            inner = zstandard.ZstdDecompressor().decompress(raw[16:16 + c], max_output_size=n)
            for m in msgspec.msgpack.decode(inner)["messages"]:
                self.seen.append(m)
                if pred(m):
                    return m

    def upload_button(self) -> str:
        """The upload control's id, once the server has enabled it (after its cap is in place)."""
        m = self.until(lambda m: m["type"] == "GuiUploadButtonMessage" and m["props"]["label"] == "Upload terrain")
        if m["props"].get("disabled"):
            self.until(lambda u: u["type"] == "GuiUpdateMessage" and u.get("uuid") == m["uuid"]
                       and u["updates"].get("disabled") is False)
        return m["uuid"]

    def start_upload(self, button: str, name: str, size: int, parts: int) -> str:
        tid = str(uuid.uuid4())
        self.send({"type": "FileTransferStartUpload", "source_component_uuid": button, "transfer_uuid": tid,
                   "filename": name, "mime_type": "", "part_count": parts, "size_bytes": size})
        return tid

    def part(self, button: str, tid: str, index: int, content: bytes) -> None:
        self.send({"type": "FileTransferPart", "source_component_uuid": button, "transfer_uuid": tid,
                   "part_index": index, "content": content})

    def notification(self, title: str) -> dict:
        return self.until(lambda m: m["type"] == "NotificationShowMessage" and m["props"]["title"] == title)["props"]

    def status_text(self, prefix: str) -> str:
        m = self.until(lambda m: m["type"] == "GuiUpdateMessage"
                       and str(m["updates"].get("_markdown", "")).startswith(prefix))
        return m["updates"]["_markdown"]


# ------------------------------------------------------------------------------ REST, foreign pages


def test_C01_foreign_origin_text_plain_yaml_post_creates_no_mission(server, unchanged):
    r = server.request("POST", "/api/missions", content=MISSION_YAML,
                       headers={"Origin": FOREIGN, "Content-Type": "text/plain"})
    d = refused(r, 403, "Origin")
    assert d["problems"][0]["value"] == FOREIGN and d["error"] == "OriginError"


def test_C02_foreign_origin_json_post_creates_no_mission(server, unchanged):
    r = server.request("POST", "/api/missions", content=json.dumps({"text": MISSION_YAML}),
                       headers={"Origin": FOREIGN, "Content-Type": "application/json"})
    refused(r, 403, "Origin")


def test_C03_foreign_origin_multipart_upload_writes_no_file(server, unchanged):
    terrains = sorted(p.name for p in (server.data_dir / "terrains").rglob("*"))
    r = server.request("POST", "/api/terrains", headers={"Origin": FOREIGN},
                       files={"file": ("planted.stl", box_stl(), "application/octet-stream")})
    refused(r, 403, "Origin")
    assert sorted(p.name for p in (server.data_dir / "terrains").rglob("*")) == terrains


@pytest.fixture
def own_terrain_and_mission(server):
    """A terrain no mission uses and a mission, made by the CLI-like client (no Origin)."""
    t = server.request("POST", "/api/terrains", files={"file": ("mine.stl", box_stl(), "application/octet-stream")})
    m = server.request("POST", "/api/missions", content=MISSION_YAML.replace("planted by another site", "mine"),
                       headers={"Content-Type": "text/yaml"})
    assert t.status_code == 201 and m.status_code == 201, (t.text, m.text)
    yield t.json()["id"], m.json()["id"]
    for path in (f"/api/terrains/{t.json()['id']}", f"/api/missions/{m.json()['id']}"):
        server.request("DELETE", path)


def test_C04_foreign_origin_delete_deletes_nothing(server, own_terrain_and_mission):
    tid, mid = own_terrain_and_mission
    before = snapshot(server)
    refused(server.request("DELETE", f"/api/terrains/{tid}", headers={"Origin": FOREIGN}), 403, "Origin")
    refused(server.request("DELETE", f"/api/missions/{mid}", headers={"Origin": FOREIGN}), 403, "Origin")
    assert server.alive()
    assert snapshot(server) == before
    assert server.request("GET", f"/api/terrains/{tid}").status_code == 200
    assert server.request("GET", f"/api/missions/{mid}").status_code == 200


def test_C05_foreign_origin_cannot_start_a_run(server, unchanged):
    mid = server.request("GET", "/api/missions").json()[0]["id"]
    r = server.request("POST", "/api/runs", content=json.dumps({"mission_id": mid}),
                       headers={"Origin": FOREIGN, "Content-Type": "text/plain"})
    refused(r, 403, "Origin")


def test_C06_null_origin_is_refused(server, unchanged):
    r = server.request("POST", "/api/missions", content=MISSION_YAML,
                       headers={"Origin": "null", "Content-Type": "text/plain"})
    refused(r, 403, "Origin")


def test_C07_look_alike_origins_are_refused(server, unchanged):
    other = free_port()
    for origin in (f"http://127.0.0.1:{server.port}.evil.example", f"http://localhost.evil.example:{server.port}",
                   f"https://127.0.0.1:{server.port}", f"http://127.0.0.1:{other}", f"http://127.0.0.1:{server.port}@evil.example"):
        r = server.request("POST", "/api/missions", content=MISSION_YAML,
                           headers={"Origin": origin, "Content-Type": "text/plain"})
        assert refused(r, 403, "Origin")["problems"][0]["value"] == origin


def test_C08_a_second_foreign_origin_header_is_refused(server, unchanged):
    for pair in ((server.origin, FOREIGN), (FOREIGN, server.origin)):
        r = server.request("POST", "/api/missions", content=MISSION_YAML,
                           headers=[("Origin", pair[0]), ("Origin", pair[1]), ("Content-Type", "text/plain")])
        refused(r, 403, "Origin")


def test_C09_foreign_origin_read_and_preflight_are_refused(server, unchanged):
    refused(server.request("GET", "/api/missions", headers={"Origin": FOREIGN}), 403, "Origin")
    r = server.request("OPTIONS", "/api/missions", headers={
        "Origin": FOREIGN, "Access-Control-Request-Method": "DELETE"})
    refused(r, 403, "Origin")


def test_C10_cross_site_fetch_without_origin_cannot_write(server, unchanged):
    cross = {"Sec-Fetch-Site": "cross-site"}
    r = server.request("POST", "/api/missions", content=MISSION_YAML, headers={**cross, "Content-Type": "text/plain"})
    d = refused(r, 403, "Sec-Fetch-Site")
    assert d["problems"][0]["value"] == "cross-site"
    r = server.request("POST", "/api/terrains", headers=cross,
                       files={"file": ("planted.stl", box_stl(), "application/octet-stream")})
    refused(r, 403, "Sec-Fetch-Site")


def test_C11_cross_site_fetch_without_origin_cannot_read_the_api(server, unchanged):
    refused(server.request("GET", "/api/missions", headers={"Sec-Fetch-Site": "cross-site"}), 403, "Sec-Fetch-Site")
    # a link from another site to the dashboard itself still opens it
    assert server.request("GET", "/", headers={"Sec-Fetch-Site": "cross-site"}).status_code == 200


# ------------------------------------------------------------------------------ REST, DNS rebinding


def test_C12_rebound_host_cannot_read(server, unchanged):
    d = refused(server.request("GET", "/api/missions", headers={"Host": f"evil.example:{server.port}"}), 421, "Host")
    assert d["error"] == "HostError" and d["problems"][0]["value"] == f"evil.example:{server.port}"


def test_C13_rebound_host_cannot_write(server, unchanged):
    rebound = f"evil.example:{server.port}"
    r = server.request("POST", "/api/missions", content=MISSION_YAML,
                       headers={"Host": rebound, "Origin": f"http://{rebound}", "Content-Type": "text/plain"})
    refused(r, 421, "Host")


def test_C14_other_foreign_hosts_are_refused(server, unchanged):
    for host in ("evil.example", f"0.0.0.0:{server.port}", f"127.0.0.1:{server.port}@evil.example"):
        refused(server.request("GET", "/api/health", headers={"Host": host}), 421, "Host")


# ------------------------------------------------------------------------------ REST, allowed


def test_C15_the_dashboards_own_origins_are_accepted(server, unchanged):
    for origin in (server.origin, f"http://localhost:{server.port}", f"http://127.0.0.1:{server.viewer_port}"):
        r = server.request("POST", "/api/missions/validate", content=MISSION_YAML,
                           headers={"Origin": origin, "Content-Type": "text/plain", "Sec-Fetch-Site": "same-origin"})
        assert r.status_code == 200 and r.json()["valid"], (origin, r.text)
    r = server.request("GET", "/api/missions", headers={"Sec-Fetch-Site": "same-origin"})
    assert r.status_code == 200


def test_C16_clients_without_browser_headers_are_accepted(server):
    for host in (f"127.0.0.1:{server.port}", f"localhost:{server.port}", f"[::1]:{server.port}"):
        assert server.request("GET", "/api/health", headers={"Host": host}).status_code == 200, host
    r = server.request("POST", "/api/missions", content=MISSION_YAML, headers={"Content-Type": "text/plain"})
    assert r.status_code == 201, r.text
    assert r.json()["name"] == "planted by another site"  # the C01 body is a mission that works
    assert server.request("DELETE", f"/api/missions/{r.json()['id']}").status_code == 204
    assert server.alive()


def test_C17_responses_forbid_framing_by_other_sites(server):
    r = server.request("GET", "/")
    assert r.status_code == 200
    assert r.headers["content-security-policy"] == "frame-ancestors 'self'"
    assert r.headers["x-frame-options"] == "SAMEORIGIN"


# ------------------------------------------------------------------------------ viewer


def test_C18_viewer_websocket_with_a_foreign_origin_is_refused(server, unchanged):
    with pytest.raises(websockets.exceptions.InvalidStatus) as e:
        viser_connect(server, FOREIGN)
    assert e.value.response.status_code == 403
    assert b"Origin header 'https://evil.example'" in e.value.response.body


def test_C19_viewer_websocket_with_a_null_origin_is_refused(server, unchanged):
    with pytest.raises(websockets.exceptions.InvalidStatus) as e:
        viser_connect(server, "null")
    assert e.value.response.status_code == 403 and b"Origin header" in e.value.response.body


def test_C20_viewer_websocket_from_a_rebound_page_is_refused(server, unchanged):
    rebound = f"evil.example:{server.viewer_port}"
    r = raw_handshake(server, rebound, f"http://{rebound}")
    assert r.status_code == 421 and f"Host header '{rebound}'" in r.text


def test_C21_viewer_page_with_a_rebound_host_is_refused(server, unchanged):
    r = httpx.get(f"http://127.0.0.1:{server.viewer_port}/", headers={"Host": f"evil.example:{server.viewer_port}"},
                  timeout=10)
    assert r.status_code == 421 and "Host header" in r.text


def test_C22_viewer_websocket_from_its_own_pages_is_accepted(server, unchanged):
    for origin in (f"http://127.0.0.1:{server.viewer_port}", f"http://localhost:{server.viewer_port}",
                   server.origin, None):
        with viser_connect(server, origin) as ws:
            assert ViserClient(ws).upload_button()  # the GUI of a tab arrives


def test_C23_viewer_page_may_be_framed_only_by_the_dashboard(server):
    r = httpx.get(f"http://127.0.0.1:{server.viewer_port}/", timeout=10)
    assert r.status_code == 200
    assert r.headers["content-security-policy"] == f"frame-ancestors 'self' http://127.0.0.1:{server.port}"
    r = httpx.get(f"http://localhost:{server.viewer_port}/", timeout=10)
    assert r.headers["content-security-policy"] == f"frame-ancestors 'self' http://localhost:{server.port}"


# ------------------------------------------------------------------------------ viewer upload control


CAP = 256 * 2**20  # the REST upload's default cap (store.MAX_TERRAIN_BYTES)


def test_C24_viewer_upload_over_the_cap_is_refused_before_it_is_kept(server, unchanged):
    with viser_connect(server, f"http://127.0.0.1:{server.viewer_port}") as ws:
        c = ViserClient(ws)
        button = c.upload_button()
        size = CAP + 1
        tid = c.start_upload(button, "huge.stl", size, parts=-(-size // (512 * 1024)))
        c.part(button, tid, 0, b"\0" * 512 * 1024)  # the browser goes on sending: dropped
        note = c.notification("Upload refused")
        assert f"{size} bytes" in note["body"] and f"upload cap of {CAP} bytes" in note["body"]
        assert c.status_text("**Upload refused:**").endswith(note["body"])
        ack = [m for m in c.seen if m["type"] == "FileTransferPartAck" and m["transfer_uuid"] == tid]
        assert ack and ack[-1]["transferred_bytes"] == ack[-1]["total_bytes"]  # the button is enabled again


def test_C25_viewer_upload_larger_than_announced_is_refused(server, unchanged):
    with viser_connect(server, f"http://127.0.0.1:{server.viewer_port}") as ws:
        c = ViserClient(ws)
        button = c.upload_button()
        tid = c.start_upload(button, "liar.stl", 100, parts=1)
        c.part(button, tid, 0, box_stl())
        assert "more bytes arrived than the 100 announced" in c.notification("Upload refused")["body"]


def test_C26_viewer_upload_in_too_many_parts_is_refused(server, unchanged):
    with viser_connect(server, f"http://127.0.0.1:{server.viewer_port}") as ws:
        c = ViserClient(ws)
        button = c.upload_button()
        c.start_upload(button, "dust.stl", 10_000, parts=10_000)
        assert "10000 parts for 10000 bytes" in c.notification("Upload refused")["body"]


def test_C27_viewer_upload_of_a_valid_mesh_is_stored(server):
    data = box_stl()
    before = snapshot(server)[1]["terrains"]
    with viser_connect(server, f"http://127.0.0.1:{server.viewer_port}") as ws:
        c = ViserClient(ws)
        button = c.upload_button()
        tid = c.start_upload(button, "viewer-box.stl", len(data), parts=1)
        c.part(button, tid, 0, data)
        assert "viewer-box.stl" in c.status_text("Uploaded terrain")
    added = sorted(set(snapshot(server)[1]["terrains"]) - set(before))
    assert len(added) == 1
    assert server.request("GET", f"/api/terrains/{added[0]}").json()["filename"] == "viewer-box.stl"
    assert server.request("DELETE", f"/api/terrains/{added[0]}").status_code == 204
    assert server.alive()


# ------------------------------------------------------------------------------ --allow-origin, --host


def test_C28_allow_origin_is_accepted_and_others_still_refused(fresh_server):
    srv = fresh_server("--allow-origin", "https://lab.example")
    lab = {"Origin": "https://lab.example", "Content-Type": "text/plain"}
    r = srv.request("POST", "/api/missions/validate", content=MISSION_YAML, headers=lab)
    assert r.status_code == 200 and r.json()["valid"], r.text
    assert srv.request("GET", "/api/health", headers={"Host": "lab.example"}).status_code == 200  # its proxy
    before = snapshot(srv)
    refused(srv.request("POST", "/api/missions", content=MISSION_YAML, headers={**lab, "Origin": FOREIGN}), 403, "Origin")
    with viser_connect(srv, "https://lab.example") as ws:
        assert ViserClient(ws).upload_button()
    with pytest.raises(websockets.exceptions.InvalidStatus) as e:
        viser_connect(srv, FOREIGN)
    assert e.value.response.status_code == 403
    assert srv.alive() and snapshot(srv) == before


@pytest.mark.parametrize("value", ["*", "https://lab.example/path"])
def test_C29_a_bad_allow_origin_stops_serve_before_it_starts(tmp_path, value):
    r = subprocess.run([sys.executable, "-m", "seasnake.cli", "serve", "--port", str(free_port()), "--viewer-port",
                        str(free_port()), "--data-dir", str(tmp_path / "d"), "--allow-origin", value],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert f"--allow-origin {value!r}" in r.stderr
    assert not (tmp_path / "d").exists()


def test_C30_non_loopback_host_warns_and_prints_the_bound_address(fresh_server):
    # the last --host wins over the fixture's 127.0.0.1; every request still goes to loopback
    srv = fresh_server("--host", "0.0.0.0")
    log = srv.log()
    assert "WARNING: --host 0.0.0.0 listens on every interface" in log
    assert "no authentication" in log
    assert f"dashboard and API 0.0.0.0:{srv.port}, 3D viewer 0.0.0.0:{srv.viewer_port}" in log
    before = snapshot(srv)
    assert srv.request("GET", "/api/health", headers={"Host": f"127.0.0.2:{srv.port}"}).status_code == 200
    refused(srv.request("GET", "/api/missions", headers={"Host": f"evil.example:{srv.port}"}), 421, "Host")
    refused(srv.request("GET", "/api/missions", headers={"Host": f"0.0.0.0:{srv.port}"}), 421, "Host")
    assert srv.alive() and snapshot(srv) == before


def test_C31_loopback_host_prints_no_warning(server):
    log = server.log()
    assert "WARNING" not in log and "no authentication" not in log
    assert f"seasnake: dashboard http://127.0.0.1:{server.port}/ (API docs http://127.0.0.1:{server.port}/docs, " \
           f"3D viewer http://127.0.0.1:{server.viewer_port}/)" in log
