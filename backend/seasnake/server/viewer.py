"""The viser 3D viewer: terrain, robot playback and mission drawing, one state per browser.

The viewer only receives data, through a backend object the server passes in
(:class:`ViewerBackend`); it never opens the store or the FastAPI app. Each browser tab is a
viser client with its own GUI, its own drawing (waypoints) and its own playback: nothing
drawn in one tab shows in another, and nothing one tab does overwrites another's unsaved
work. All scene nodes hang under the per-client node ``/ned`` (Z-up view of the NED world,
see :mod:`seasnake.server.scene`); click rays come back to NED in
``scene.ray_viewer_to_ned``.

Threads: viser's own (event loop, callback pool), one playback thread for all clients (ticks
at ``playback_hz``, <= 30 Hz, and polls live run progress), and one worker that builds the
terrain ray casters for clicking. ``stop()`` ends all of them.

Guards (issue 11): given an ``origins.OriginPolicy``, every HTTP request and websocket
handshake to viser passes its Host and Origin checks (a foreign page's handshake is refused
with 403, a rebound Host with 421; see ``_handshake_hook``), and viser's pages may be framed
only by this server's dashboard. The upload control keeps the REST upload's cap while the file
streams in (``_Client._cap_uploads``): an over-size upload is refused before any part is kept.

Layout and labels (the browser tests find these): the control panel is docked right with two
tabs. Tab "Mission": dropdown "Terrain" (and the markdown "N of M faces shown"), buttons
"Refresh lists" and "Upload terrain", checkbox "Click adds waypoints", dropdowns "Pattern"
(waypoints / lawnmower area / wall region) and "Offset mode", numbers "Offset (m)" and
"Speed (m/s)", text "Mission name", markdown "**N waypoints** (pattern)" with the list, number
"Selected waypoint", button group "Edit" ("Move up", "Move down", "Delete last", "Clear"),
buttons "Save mission" and "Start run", a status markdown ("Saved mission `id`" or the
error) and a progress bar. Tab "Playback": dropdown "Run", button "Play" (reads "Pause" while
playing), slider "Time (s)", dropdown "Playback speed" (0.5x-20x), checkboxes "Follow camera"
and "Coverage heat map", the pose markdown "t = 12.40 s, head NED = (n, e, d) m" and the
summary table. A second panel, docked left, holds tab "Plots": cross-track, stand-off error,
|thrust| per link and coverage against time, with a vertical line at the playback time.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import inspect
import logging
import math
import socket
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np
import trimesh
import viser
import viser.uplot as uplot
from viser._messages import FileTransferPart, FileTransferPartAck, FileTransferStartUpload

from seasnake.errors import SeasnakeError
from seasnake.mission.status import RunStatus
from seasnake.robot.model import RobotModel
from seasnake.server import scene as S
from seasnake.server.origins import OriginPolicy, parse_host
from seasnake.world.coverage import CameraModel
from seasnake.world.raycast import RayCaster

log = logging.getLogger(__name__)

SPEEDS = {"0.5x": 0.5, "1x": 1.0, "2x": 2.0, "5x": 5.0, "10x": 10.0, "20x": 20.0}
PATTERNS = {"waypoints": "waypoints", "lawnmower area": "lawnmower", "wall region": "wall_mapping"}
OFFSET_MODES = {"stand-off along normal": "standoff", "altitude (straight up)": "altitude"}
NO_TERRAIN = "(no terrain)"
NO_RUN = "(no runs)"
CHOOSE_RUN = "(choose a run)"
MAX_PLAYBACK_HZ = 30.0
MAX_UPLOAD_BYTES = 256 * 2**20  # the REST terrain upload's default cap (store.MAX_TERRAIN_BYTES)
MIN_UPLOAD_PART_BYTES = 4096  # viser's browser client sends 512 KiB parts; far smaller ones are refused


class ViewerError(SeasnakeError, RuntimeError):
    """The viewer cannot start or was given inconsistent data; the message says which."""


# ------------------------------------------------------------------------- data in


@dataclass(frozen=True)
class RunProgress:
    """A run's state for the live progress bar: the store's status (``RunStatus``), progress in
    [0, 1], message (reason or last event)."""

    status: RunStatus
    progress: float
    message: str = ""

    @property
    def finished(self) -> bool:
        return RunStatus(self.status).finished

    @property
    def succeeded(self) -> bool:
        """Completed: a recording to play."""
        return self.status == RunStatus.COMPLETED


@dataclass(frozen=True, eq=False)
class Playback:
    """What the viewer needs to replay a run.

    recording: ``seasnake.mission.recording.Recording``; terrain_id: the terrain it ran on (or
    None); path_ned: (K, 3) m planned path (or None); coverage_faces: (F,) seen fraction in
    [0, 1] per face of that terrain's full mesh, NaN off the target surface (or None);
    summary: the run's figures (shown as a table); label: the run's name in the GUI.
    """

    recording: Any
    terrain_id: str | None = None
    path_ned: np.ndarray | None = None
    coverage_faces: np.ndarray | None = None
    summary: Mapping[str, Any] = field(default_factory=dict)
    label: str = ""

    def __post_init__(self):
        if len(self.recording) == 0:
            raise ViewerError("Playback.recording: has no rows")
        if self.path_ned is not None:
            p = np.asarray(self.path_ned, dtype=float)
            if p.ndim != 2 or p.shape[1] != 3:
                raise ViewerError(f"Playback.path_ned: expected shape (K, 3), got {p.shape}")
        if self.coverage_faces is not None and np.asarray(self.coverage_faces).ndim != 1:
            raise ViewerError(f"Playback.coverage_faces: expected shape (F,), got {np.shape(self.coverage_faces)}")


@runtime_checkable
class ViewerBackend(Protocol):
    """How the viewer reads and writes the server's data. Ids are strings; labels are what
    the dropdowns show. Methods that take user input raise ``ValueError`` (a ``SeasnakeError``
    is one) with a message the GUI shows as is."""

    def list_terrains(self) -> list[tuple[str, str]]:
        """[(terrain_id, label)], newest last."""
        ...

    def terrain_mesh(self, terrain_id: str) -> trimesh.Trimesh:
        """The full-resolution terrain mesh, NED metres (as physics uses it)."""
        ...

    def upload_terrain(self, filename: str, content: bytes) -> str:
        """Validate and store an uploaded mesh file; returns its terrain id."""
        ...

    def list_runs(self) -> list[tuple[str, str]]:
        """[(run_id, label)] of runs that can be played back, newest last."""
        ...

    def run_playback(self, run_id: str) -> Playback: ...

    def save_mission(self, doc: dict) -> str:
        """Validate (MissionSpec) and store a mission document; returns its mission id."""
        ...

    def start_run(self, mission_id: str) -> str:
        """Queue a run of a stored mission; returns the run id."""
        ...

    def run_status(self, run_id: str) -> RunProgress: ...


@dataclass(frozen=True)
class Drawing:
    """A snapshot of one client's drawing on the terrain it shows: terrain_id, pattern
    (scene.PATTERNS), points_ned (k, 3) m waypoints, hits_ned (k, 3) m the terrain points they
    were clicked on, selected (0-based)."""

    terrain_id: str | None
    pattern: str
    points_ned: np.ndarray
    hits_ned: np.ndarray
    selected: int


# ------------------------------------------------------------------------- terrain cache


class _Terrain:
    """A terrain prepared for display once and shared by every client: the decimated mesh and
    its GLB, the full mesh for picking (ray caster built in the background)."""

    def __init__(self, terrain_id: str, mesh: trimesh.Trimesh, cap: int, pool: concurrent.futures.Executor,
                 baked: bool = True):
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise ViewerError(f"terrain {terrain_id!r}: the backend returned {type(mesh).__name__} without faces")
        self.id = terrain_id
        self.mesh = mesh
        v = np.asarray(mesh.vertices, dtype=float)
        self.n_faces = len(mesh.faces)
        self.bounds = np.array([v.min(axis=0), v.max(axis=0)])
        self.depth_range = (float(self.bounds[0, 2]), float(self.bounds[1, 2]))
        self.display = S.decimate(v, np.asarray(mesh.faces), cap)
        self.baked = baked
        self.glb = self._glb(S.depth_colors(self.display.vertices))
        self._picker = pool.submit(self._build_picker)
        self._heat: tuple[int, bytes] | None = None

    def _glb(self, colors: np.ndarray) -> bytes:
        dm = self.display
        if self.baked:
            colors = S.shaded_colors(dm.vertices, dm.faces, colors)
        return S.glb_bytes(dm.vertices, dm.faces, colors, unlit=self.baked)

    def _build_picker(self):
        caster = RayCaster(self.mesh)
        normals = np.asarray(self.mesh.face_normals, dtype=float)
        caster.first_hits(self.bounds.mean(axis=0) - [0, 0, 1e3], [0.0, 0.0, 1.0])  # builds the BVH now
        return caster, normals

    def pick(self, origin_ned: np.ndarray, dir_ned: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """First hit (3,) NED and the face's unit normal (3,), or None if the ray misses."""
        caster, normals = self._picker.result()
        hits = caster.first_hits(origin_ned[None, :], dir_ned[None, :])
        if hits.face[0] < 0:
            return None
        return hits.point[0], normals[hits.face[0]]

    def heat_glb(self, values: np.ndarray) -> bytes:
        values = np.asarray(values, dtype=float)
        if values.shape != (self.n_faces,):
            raise ViewerError(f"coverage_faces: {values.shape[0]} values for terrain {self.id!r} with {self.n_faces} faces")
        if self._heat is not None and self._heat[0] == id(values):
            return self._heat[1]
        glb = self._glb(S.coverage_vertex_colors(self.display, values))
        self._heat = (id(values), glb)
        return glb

    def view(self) -> tuple[np.ndarray, np.ndarray]:
        """A camera (position, look_at), NED, that frames the terrain from the side its faces
        look toward (area-weighted mean normal, tilted up), aimed at a surface point so a
        click at the canvas centre lands on the terrain."""
        dm = self.display
        tri = dm.vertices[dm.faces]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0)
        n = n / (np.linalg.norm(n) or 1.0)
        if np.dot(n, S.UP_NED) < 0 and abs(n[2]) > 0.9:
            n = -n  # a seabed wound downward: look from above
        direction = n + 0.6 * S.UP_NED
        direction /= np.linalg.norm(direction)
        centre = self.bounds.mean(axis=0)
        diag = float(np.linalg.norm(self.bounds[1] - self.bounds[0]))
        position = centre + direction * 0.9 * diag
        # aim at the first display vertex near the line of sight to the centre (the picker's
        # BVH may still be building: this must not wait for it)
        u = (centre - position) / np.linalg.norm(centre - position)
        rel = dm.vertices - position
        along = rel @ u
        perp = np.linalg.norm(rel - along[:, None] * u, axis=1)
        near = np.flatnonzero(perp < max(0.01 * diag, 2.0 * dm.cell_m))
        look = dm.vertices[near[np.argmin(along[near])]] if len(near) else centre
        return position, look


# ------------------------------------------------------------------------------ guards


def upload_problem(filename: str, size: Any, parts: Any, cap: int, *, in_flight: int = 0) -> str | None:
    """Why an upload of ``size`` bytes in ``parts`` parts (None: not known) is refused under
    ``cap`` with ``in_flight`` bytes of other uploads still arriving; None when it may go on."""
    if not isinstance(size, int) or size < 0 or (parts is not None and (not isinstance(parts, int) or parts < 0)):
        return f"{filename!r}: the upload announced no valid size ({size!r} bytes in {parts!r} parts)"
    if size > cap:
        return (f"{filename!r} is {size} bytes ({size / 2**20:.1f} MiB), over the terrain upload cap of {cap} bytes "
                f"({cap / 2**20:.1f} MiB)")
    if in_flight and in_flight + size > cap:
        return f"{filename!r}: another upload is still arriving; wait for it to finish"
    if parts is not None and parts > max(1, math.ceil(size / MIN_UPLOAD_PART_BYTES)):
        return f"{filename!r}: {parts} parts for {size} bytes, more than an upload of that size is sent in"
    return None


def _header(headers, name: str) -> str | None:
    """One header of a websockets request; repeated values joined (so they fail the checks)."""
    values = headers.get_all(name)
    return ", ".join(values) if values else None


_HOOK_LOCK = threading.Lock()


@contextlib.contextmanager
def _handshake_hook(process_request):
    """While viser starts inside this block, the websockets server it builds runs
    ``process_request(connection, request, inner)`` on every request, ``inner`` being viser's
    own (which serves its static files). viser 1.1 has no option for this: its
    ``infra.WebsockServer`` calls ``websockets.asyncio.server.serve(handler, host, port,
    process_request=viser_http_server, ...)`` on its own thread before ``ViserServer()``
    returns, so ``serve`` is wrapped for that call only (a lock keeps two viewers from starting
    at once). Yields a list that holds True once the hook is in; the caller refuses to run
    without it."""
    import websockets.asyncio.server as ws_server

    hooked: list[bool] = []
    with _HOOK_LOCK:
        original = ws_server.serve

        def serve(*args, **kwargs):
            inner = kwargs.pop("process_request", None)

            async def checked(connection, request):
                response = process_request(connection, request, inner)
                return await response if inspect.isawaitable(response) else response

            hooked.append(True)
            return original(*args, process_request=checked, **kwargs)

        ws_server.serve = serve
        try:
            yield hooked
        finally:
            ws_server.serve = original


# ------------------------------------------------------------------------------ viewer


class Viewer:
    """The viser server and one drawing/playback state per browser client.

    Args:
        backend: data source and sink (:class:`ViewerBackend`).
        robot: the robot to draw (``build_model(eely500())``).
        host, port: where viser listens (loopback by default; port 0 picks a free one).
        camera: head-camera model for the frustum (default ``CameraModel()``).
        display_face_cap: terrains with more faces are decimated for display (picking and
            physics keep the full mesh).
        playback_hz: scene update rate during playback (at most 30).
        plot_hz: how often the plots' time cursor moves during playback (each move redraws
            every plot in the browser, the costliest GUI update); seeking moves it at once.
        frustum_depth_m: depth drawn for the camera frustum (default the camera's max range).
        shadows: let the default light cast shadows (off: they triple the per-frame cost,
            which software-rendered browsers feel).
        baked_terrain_shading: draw the terrain unlit with Lambert shading baked into its
            colours (3x the frame rate of lit terrain in headless Chromium's software GL);
            False lights it with the scene's lights.
        max_upload_bytes: cap of the upload control (the server passes the REST upload's).
        origin_policy: Host and Origin checks of viser's HTTP requests and websocket
            handshakes (None: none; ``seasnake serve`` always gives one).
    """

    def __init__(
        self,
        backend: ViewerBackend,
        robot: RobotModel,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        camera: CameraModel | None = None,
        display_face_cap: int = 200_000,
        playback_hz: float = MAX_PLAYBACK_HZ,
        plot_hz: float = 2.0,
        frustum_depth_m: float | None = None,
        shadows: bool = False,
        baked_terrain_shading: bool = True,
        max_upload_bytes: int = MAX_UPLOAD_BYTES,
        origin_policy: OriginPolicy | None = None,
    ):
        if not 0 < playback_hz <= MAX_PLAYBACK_HZ:
            raise ViewerError(f"playback_hz: must be in (0, {MAX_PLAYBACK_HZ}], got {playback_hz}")
        self.backend = backend
        self.robot = robot
        self.host = host
        self._port = int(port)
        self.camera = camera or CameraModel()
        self.display_face_cap = int(display_face_cap)
        self.playback_hz = float(playback_hz)
        self.plot_hz = float(plot_hz)
        self.frustum_depth_m = float(frustum_depth_m or self.camera.max_range_m)
        self.shadows = bool(shadows)
        self.baked_terrain_shading = bool(baked_terrain_shading)
        self.max_upload_bytes = int(max_upload_bytes)
        self.origin_policy = origin_policy
        t_max = max(t.max_thrust_n for t in robot.spec.thrusters)
        self.arrow_m_per_n = 0.8 / t_max  # full thrust draws a 0.8 m arrow
        self.server: viser.ViserServer | None = None
        self._clients: dict[int, _Client] = {}
        self._clients_lock = threading.Lock()
        self._terrains: OrderedDict[str, _Terrain] = OrderedDict()
        self._terrains_lock = threading.Lock()
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frame_count = 0  # playback frames drawn (all clients), for benchmarks

    # -- lifecycle ----------------------------------------------------------------------

    @property
    def port(self) -> int:
        return self.server.get_port() if self.server is not None else self._port

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def start(self) -> "Viewer":
        """Start viser (raises ViewerError if the port is taken) and the playback thread."""
        if self.server is not None:
            raise ViewerError("viewer: already started")
        if self._port != 0:
            with socket.socket(socket.AF_INET6 if ":" in self.host else socket.AF_INET) as s:
                try:
                    s.bind((self.host, self._port))
                except OSError as exc:
                    raise ViewerError(f"viewer: cannot listen on {self.host}:{self._port} ({exc.strerror}); pick another --viewer-port") from None
        if self.origin_policy is None:
            server = viser.ViserServer(host=self.host, port=self._port, label="seasnake", verbose=False)
        else:
            with _handshake_hook(self._process_request) as hooked:
                server = viser.ViserServer(host=self.host, port=self._port, label="seasnake", verbose=False)
            if not hooked:  # fail closed: no viewer rather than one any web page can drive
                server.stop()
                raise ViewerError("viewer: could not install the websocket Origin check (viser no longer serves "
                                  "through websockets.asyncio.server.serve); not starting an unguarded viewer")
        if self._port != 0 and server.get_port() != self._port:
            server.stop()
            raise ViewerError(f"viewer: port {self._port} on {self.host} was taken while starting")
        self.server = server
        if self.origin_policy is not None:
            self.origin_policy = self.origin_policy.with_viewer_port(self.port)  # port 0: the one viser got
        self._stop.clear()
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="seasnake-picker")
        server.scene.set_up_direction("+z")
        # cascaded shadow maps cost three extra passes per frame: too slow for software GL
        server.scene.configure_default_lights(True, cast_shadow=self.shadows)
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)
        self._thread = threading.Thread(target=self._loop, name="seasnake-playback", daemon=True)
        self._thread.start()
        return self

    def _process_request(self, connection, request, inner):
        """``process_request`` of viser's websockets server: every HTTP request and websocket
        handshake passes ``origin_policy.check`` (refused: 421 for the Host, 403 for the Origin,
        with the reason as text), then viser's own (``inner``: its static files); its pages may
        be framed only by the dashboard (CSP ``frame-ancestors``)."""
        h = request.headers
        host, origin = _header(h, "Host"), _header(h, "Origin")
        refusal = self.origin_policy.check(port=self.port, method="GET", path=request.path, host=host, origin=origin,
                                           fetch_site=_header(h, "Sec-Fetch-Site"))
        what = "websocket handshake" if _header(h, "Upgrade") else f"GET {request.path[:100]}"
        if refusal is not None:
            log.warning("viewer: refused %s: %s", what, refusal.message)
            return connection.respond(refusal.status, f"seasnake viewer: {refusal.message}\n")
        response = inner(connection, request) if inner is not None else None
        if response is not None and not inspect.isawaitable(response):
            response.headers["Content-Security-Policy"] = f"frame-ancestors {self._frame_ancestors(host)}"
        return response

    def _frame_ancestors(self, host: str | None) -> str:
        """'self', the dashboard on the name this page was reached by, the allowed origins."""
        p = self.origin_policy
        name = (parse_host(host or "") or ("127.0.0.1", None))[0]
        dashboard = [] if ":" in name else [f"http://{name}:{p.api_port}"]  # CSP has no IPv6 literals
        return " ".join(["'self'", *dashboard, *p.allow_origins])

    def stop(self) -> None:
        """Stop the playback thread, the picker worker and the viser server."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self.server is not None:
            self.server.stop()
            self.server = None
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        with self._clients_lock:
            self._clients.clear()

    def __enter__(self) -> "Viewer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- server hooks (the lead's routes call these) ------------------------------------

    def refresh(self) -> None:
        """Re-read the terrain and run lists for every client (after an upload, a delete or a
        finished run)."""
        for c in self._client_list():
            c.refresh_lists()

    def show_terrain(self, terrain_id: str, client_id: int | None = None) -> None:
        """Show a terrain in one client or all; returns once the scene message is queued."""
        for c in self._client_list(client_id):
            c.select_terrain(terrain_id)

    def show_run(self, run_id: str, client_id: int | None = None) -> None:
        for c in self._client_list(client_id):
            c.refresh_lists()
            c.select_run(run_id)

    def forget_terrain(self, terrain_id: str) -> None:
        """Drop a cached terrain (after the store deleted or replaced it)."""
        with self._terrains_lock:
            self._terrains.pop(terrain_id, None)

    # -- introspection (tests, dashboard) ------------------------------------------------

    def client_ids(self) -> list[int]:
        """Connected clients whose GUI is built, in connection order."""
        with self._clients_lock:
            return [k for k, c in self._clients.items() if c.ready.is_set()]

    def drawing(self, client_id: int) -> Drawing:
        return self._client(client_id).snapshot()

    def playback_time(self, client_id: int) -> float | None:
        c = self._client(client_id)
        return c.t if c.playback is not None else None

    def shown_terrain(self, client_id: int) -> str | None:
        return self._client(client_id).terrain_id

    # -- internals ------------------------------------------------------------------------

    def _client(self, client_id: int) -> "_Client":
        with self._clients_lock:
            try:
                return self._clients[client_id]
            except KeyError:
                raise ViewerError(f"viewer: no client {client_id}; connected: {list(self._clients)}") from None

    def _client_list(self, client_id: int | None = None) -> list["_Client"]:
        if client_id is not None:
            return [self._client(client_id)]
        with self._clients_lock:
            return [c for c in self._clients.values() if c.ready.is_set()]

    def terrain(self, terrain_id: str) -> _Terrain:
        """The prepared terrain (decimated display mesh, GLB, picker), cached (3 most recent:
        a 1M-face terrain's picker holds a few hundred MB)."""
        with self._terrains_lock:
            t = self._terrains.get(terrain_id)
            if t is not None:
                self._terrains.move_to_end(terrain_id)
                return t
        mesh = self.backend.terrain_mesh(terrain_id)
        assert self._pool is not None, "viewer not started"
        t = _Terrain(terrain_id, mesh, self.display_face_cap, self._pool, baked=self.baked_terrain_shading)
        with self._terrains_lock:
            self._terrains[terrain_id] = t
            while len(self._terrains) > 3:
                self._terrains.popitem(last=False)
        return t

    def _on_connect(self, client: viser.ClientHandle) -> None:
        c = _Client(self, client)
        with self._clients_lock:
            self._clients[client.client_id] = c
        try:
            c.build()
        except Exception:
            log.exception("viewer: building the GUI of client %s failed", client.client_id)
            raise

    def _on_disconnect(self, client: viser.ClientHandle) -> None:
        with self._clients_lock:
            self._clients.pop(client.client_id, None)

    def _loop(self) -> None:
        period = 1.0 / self.playback_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += period
            now = time.monotonic()
            for c in self._client_list():
                try:
                    c.tick(now)
                except Exception:
                    log.exception("viewer: playback tick of client %s failed", c.client.client_id)
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t = time.monotonic()
                delay = 0.0
            self._stop.wait(delay)


# ------------------------------------------------------------------------------ a client


class _Client:
    """One browser tab: its GUI handles, drawing and playback. Callbacks run on viser's pool
    and the playback thread, so every state change holds ``lock``."""

    def __init__(self, viewer: Viewer, client: viser.ClientHandle):
        self.v = viewer
        self.client = client
        self.lock = threading.RLock()
        self.ready = threading.Event()
        # drawing
        self.points: list[np.ndarray] = []
        self.hits: list[np.ndarray] = []
        self.wp_nodes: list[Any] = []
        self.wp_generation = 0
        self.stash: dict[str, tuple[list, list]] = {}  # unsaved drawings of other terrains
        self.mission_id: str | None = None
        # terrain
        self.terrain_id: str | None = None
        self.terrain_options: dict[str, str] = {}
        self.run_options: dict[str, str] = {}
        # playback
        self.playback: Playback | None = None
        self.run_id: str | None = None
        self.t = 0.0
        self.playing = False
        self.last_tick = 0.0
        self.last_plot = -1.0
        self.data = viewer.robot.model.createData()
        self.robot_nodes: dict[str, Any] = {}
        self.heat_key: tuple | None = None  # (run, terrain) the heat-map node shows
        self.plots: list[tuple[Any, np.ndarray, list[np.ndarray], tuple[float, float]]] = []
        self.active_run: str | None = None
        self.last_poll = 0.0

    # -- building ---------------------------------------------------------------------------

    def build(self) -> None:
        gui, sc = self.client.gui, self.client.scene
        sc.add_frame("/ned", wxyz=S.NED_NODE_WXYZ, show_axes=False)
        # controls docked right (tabs Mission / Playback), the plots docked left
        gui.main_panel.dock_right()
        gui.main_panel.set_width(340)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Mission"):
            self.g_terrain = gui.add_dropdown("Terrain", (NO_TERRAIN,))
            self.g_terrain_info = gui.add_markdown("")
            self.g_refresh = gui.add_button("Refresh lists")
            # disabled until its cap is in place (``_cap_uploads`` enables it): a client could
            # otherwise start an upload in the moment between the button and the cap
            self.g_upload = gui.add_upload_button("Upload terrain", mime_type="*/*", disabled=True)
            self.g_upload.on_upload(self._on_upload)
            self._cap_uploads()
            self.g_click = gui.add_checkbox("Click adds waypoints", True)
            self.g_pattern = gui.add_dropdown("Pattern", tuple(PATTERNS))
            self.g_mode = gui.add_dropdown("Offset mode", tuple(OFFSET_MODES))
            self.g_offset = gui.add_number("Offset (m)", 2.5, min=0.0, max=100.0, step=0.1,
                                           hint="waypoint stand-off from the surface (or altitude); lawnmower altitude; wall stand-off")
            self.g_speed = gui.add_number("Speed (m/s)", 0.3, min=0.05, max=1.0, step=0.05)
            self.g_name = gui.add_text("Mission name", "drawn mission")
            self.g_list = gui.add_markdown("**0 waypoints**")
            self.g_selected = gui.add_number("Selected waypoint", 1, min=1, step=1)
            self.g_edit = gui.add_button_group("Edit", ("Move up", "Move down", "Delete last", "Clear"))
            self.g_save = gui.add_button("Save mission")
            self.g_run = gui.add_button("Start run", disabled=True)
            self.g_status = gui.add_markdown("")
            self.g_progress = gui.add_progress_bar(0.0, visible=False)
        with tabs.add_tab("Playback"):
            self.g_runs = gui.add_dropdown("Run", (NO_RUN,))
            self.g_play = gui.add_button("Play", disabled=True)
            self.g_time = gui.add_slider("Time (s)", 0.0, 1.0, 0.1, 0.0, disabled=True)
            self.g_rate = gui.add_dropdown("Playback speed", tuple(SPEEDS), initial_value="1x")
            self.g_follow = gui.add_checkbox("Follow camera", False)
            self.g_heat = gui.add_checkbox("Coverage heat map", True)
            self.g_pose = gui.add_markdown("_no run loaded_")
            self.g_summary = gui.add_markdown("")
        panel = gui.add_panel()
        self.g_plots = panel.add_tab("Plots")
        panel.dock_left()
        panel.set_width(320)
        panel.minimize()  # opens when a run is loaded
        self.g_panel = panel

        self.g_terrain.on_update(self._guard(lambda e: self.select_terrain(self.terrain_options.get(e.target.value))))
        self.g_refresh.on_click(lambda e: self.refresh_lists())
        self.g_pattern.on_update(lambda e: self._redraw_waypoints())
        self.g_selected.on_update(self._guard(lambda e: self._redraw_waypoints()))
        self.g_edit.on_click(lambda e: self._edit(e.target.value))
        self.g_save.on_click(lambda e: self.save())
        self.g_run.on_click(lambda e: self.start_run())
        self.g_runs.on_update(self._guard(lambda e: self.select_run(self.run_options.get(e.target.value))))
        self.g_play.on_click(lambda e: self.toggle_play())
        self.g_time.on_update(self._guard(lambda e: self.seek(float(e.target.value))))
        self.g_heat.on_update(lambda e: self._show_heat())
        self.client.scene.on_click()(self._on_scene_click)

        self.refresh_lists()
        if self.terrain_options:
            self.select_terrain(next(iter(self.terrain_options.values())))
        self.ready.set()

    @staticmethod
    def _guard(fn):
        """Wrap a GUI callback to act on the browser's changes only: viser runs callbacks
        synchronously, with ``event.client`` None, when the server assigns a value itself."""

        def cb(event):
            if event.client is None:
                return
            fn(event)

        return cb

    @staticmethod
    def _set_quietly(handle, value) -> None:
        """Assign a GUI value from the server (guarded callbacks ignore it)."""
        handle.value = value

    def _say(self, text: str) -> None:
        # error messages list their problems on separate lines: keep them (markdown breaks)
        self.g_status.content = text.replace("\n", "  \n")

    def _dirty(self) -> None:
        """The drawing changed: a saved mission no longer matches it."""
        if self.mission_id is not None:
            self.mission_id = None
            self.g_run.disabled = True
            self._say("_changed since the last save_")

    # -- lists --------------------------------------------------------------------------------

    @staticmethod
    def _options(items: list[tuple[str, str]]) -> dict[str, str]:
        labels = [lbl for _, lbl in items]
        out = {}
        for ident, lbl in items:
            key = lbl if labels.count(lbl) == 1 else f"{lbl} [{ident}]"
            out[key] = ident
        return out

    def refresh_lists(self) -> None:
        with self.lock:
            self.terrain_options = self._options(self.v.backend.list_terrains())
            self.run_options = self._options(self.v.backend.list_runs())
            self.g_terrain.options = tuple(self.terrain_options) or (NO_TERRAIN,)
            self.g_terrain.disabled = not self.terrain_options
            current = self._label_of(self.terrain_options, self.terrain_id)
            if current:
                self._set_quietly(self.g_terrain, current)
            self.g_runs.options = (CHOOSE_RUN, *self.run_options) if self.run_options else (NO_RUN,)
            self.g_runs.disabled = not self.run_options
            current = self._label_of(self.run_options, self.run_id)
            if current:
                self._set_quietly(self.g_runs, current)

    @staticmethod
    def _label_of(options: dict[str, str], ident: str | None) -> str | None:
        for k, v in options.items():
            if v == ident:
                return k
        return None

    # -- terrain ------------------------------------------------------------------------------

    def select_terrain(self, terrain_id: str | None) -> None:
        if terrain_id is None:
            return
        terrain = self.v.terrain(terrain_id)
        with self.lock:
            previous = self.terrain_id
            changed = terrain_id != previous
            self.terrain_id = terrain_id
            label = self._label_of(self.terrain_options, terrain_id)
            if label:
                self._set_quietly(self.g_terrain, label)
            sc = self.client.scene
            if changed or sc.get_handle_by_name("/ned/terrain") is None:
                sc.add_glb("/ned/terrain", terrain.glb, cast_shadow=False, receive_shadow=False)
            dm = terrain.display
            shown = f"{len(dm.faces):,} of {terrain.n_faces:,} faces shown" + (
                f" (decimated, {dm.cell_m:.2f} m cells)" if dm.decimated else "")
            self.g_terrain_info.content = shown
            if changed:
                # a drawing belongs to its terrain: keep it while another terrain is shown
                if previous is not None:
                    self.stash[previous] = (self.points, self.hits)
                self.points, self.hits = self.stash.pop(terrain_id, ([], []))
                self._set_quietly(self.g_selected, max(1, len(self.points)))
                self._redraw_waypoints()
                pos, look = terrain.view()
                cam = self.client.camera
                cam.far = max(1000.0, 20.0 * float(np.linalg.norm(terrain.bounds[1] - terrain.bounds[0])))
                cam.up_direction = (0.0, 0.0, 1.0)
                cam.position = S.ned_to_viewer(pos)
                cam.look_at = S.ned_to_viewer(look)
            self._show_heat()

    def _cap_uploads(self) -> None:
        """Keep this client's uploads under ``Viewer.max_upload_bytes`` while they stream in.
        viser 1.1 keeps every part of an upload in memory until the last one arrives, with no cap
        of its own, so its two transfer handlers on this client's connection are wrapped: a
        start over the cap (:func:`upload_problem`) is refused before any part is kept, and a
        part past the announced size ends the transfer; the reason goes to the status line and
        a notification. Without the wrap (viser changed) the control is disabled."""
        gui = self.client.gui
        try:
            iface, states = gui._websock_interface, gui._current_file_upload_states
            start, part = gui._handle_file_transfer_start, gui._handle_file_transfer_part
            iface.unregister_handler(FileTransferStartUpload, start)
            iface.unregister_handler(FileTransferPart, part)
        except (AttributeError, AssertionError, ValueError, KeyError):
            log.error("viewer: cannot cap uploads in this viser version; the upload control is off")
            self.g_upload.disabled = True
            self.g_upload.hint = "uploads are off in this viewer; use the dashboard's upload"
            return
        cap = self.v.max_upload_bytes

        def on_start(client_id, msg):
            problem = upload_problem(msg.filename, msg.size_bytes, msg.part_count, cap,
                                     in_flight=sum(s["total_bytes"] for s in states.values()))
            if problem is None:
                return start(client_id, msg)
            # the browser keeps the button disabled until the transfer is acknowledged in full
            size = msg.size_bytes if isinstance(msg.size_bytes, int) and msg.size_bytes >= 0 else 0
            iface.queue_message(FileTransferPartAck(source_component_uuid=msg.source_component_uuid,
                                                    transfer_uuid=msg.transfer_uuid, transferred_bytes=size,
                                                    total_bytes=size))
            self._refuse_upload(problem)

        def on_part(client_id, msg):
            st = states.get(msg.transfer_uuid)
            if st is not None and st["transferred_bytes"] + len(msg.content) > st["total_bytes"]:
                states.pop(msg.transfer_uuid, None)
                return self._refuse_upload(f"{st['filename']!r}: more bytes arrived than the {st['total_bytes']} announced")
            return part(client_id, msg)

        iface.register_handler(FileTransferStartUpload, on_start)
        iface.register_handler(FileTransferPart, on_part)
        self.g_upload.disabled = False

    def _refuse_upload(self, problem: str) -> None:
        log.warning("viewer: upload refused: %s", problem)
        self._say(f"**Upload refused:** {problem}")
        self.client.add_notification("Upload refused", problem, color="red")

    def _on_upload(self, event) -> None:
        f = event.target.value
        problem = upload_problem(f.name, len(f.content), None, self.v.max_upload_bytes)
        if problem is not None:
            self._refuse_upload(problem)
            return
        try:
            tid = self.v.backend.upload_terrain(f.name, f.content)
        except ValueError as exc:
            self._say(f"**Upload failed:** {exc}")
            return
        except Exception as exc:  # shown, and logged with its traceback
            log.exception("viewer: terrain upload failed")
            self._say(f"**Upload failed (internal error):** {exc!r}")
            return
        self.refresh_lists()
        self.select_terrain(tid)
        self._say(f"Uploaded terrain `{tid}` ({f.name})")

    # -- drawing ------------------------------------------------------------------------------

    @property
    def pattern(self) -> str:
        return PATTERNS[self.g_pattern.value]

    def snapshot(self) -> Drawing:
        with self.lock:
            return Drawing(
                self.terrain_id,
                self.pattern,
                np.array(self.points, dtype=float).reshape(-1, 3),
                np.array(self.hits, dtype=float).reshape(-1, 3),
                int(self.g_selected.value) - 1,
            )

    def _on_scene_click(self, event) -> None:
        if not self.g_click.value or self.terrain_id is None:
            return
        o, d = S.ray_viewer_to_ned(event.ray_origin, event.ray_direction)
        terrain = self.v.terrain(self.terrain_id)
        hit = terrain.pick(o, d)
        if hit is None:
            self._say("_the click missed the terrain_")
            return
        point = S.offset_point(hit[0], hit[1], d, OFFSET_MODES[self.g_mode.value], float(self.g_offset.value))
        self.add_point(point, hit[0])

    def add_point(self, point_ned: np.ndarray, hit_ned: np.ndarray | None = None) -> None:
        with self.lock:
            self.points.append(np.asarray(point_ned, dtype=float))
            self.hits.append(np.asarray(point_ned if hit_ned is None else hit_ned, dtype=float))
            self._dirty()
            self._set_quietly(self.g_selected, len(self.points))
            self._redraw_waypoints()

    def _edit(self, action: str) -> None:
        {"Move up": lambda: self.move_selected(-1), "Move down": lambda: self.move_selected(+1),
         "Delete last": self.delete_last, "Clear": self.clear}[action]()

    def move_selected(self, step: int) -> None:
        with self.lock:
            i = int(self.g_selected.value) - 1
            j = i + step
            if not (0 <= i < len(self.points) and 0 <= j < len(self.points)):
                return
            for lst in (self.points, self.hits):
                lst[i], lst[j] = lst[j], lst[i]
            self._dirty()
            self._set_quietly(self.g_selected, j + 1)
            self._redraw_waypoints()

    def delete_last(self) -> None:
        with self.lock:
            if self.points:
                self.points.pop()
                self.hits.pop()
                self._dirty()
            self._set_quietly(self.g_selected, max(1, len(self.points)))
            self._redraw_waypoints()

    def clear(self) -> None:
        with self.lock:
            if self.points:
                self._dirty()
            self.points.clear()
            self.hits.clear()
            self._set_quietly(self.g_selected, 1)
            self._redraw_waypoints()

    def _on_drag(self, i: int, generation: int, event) -> None:
        with self.lock:
            if generation != self.wp_generation or i >= len(self.points):
                return
            new = np.asarray(event.target.position, dtype=float)
            self.hits[i] = self.hits[i] + (new - self.points[i])
            self.points[i] = new
            self._dirty()
            self._redraw_line()
            self._write_list()

    def _redraw_waypoints(self) -> None:
        """Rebuild the waypoint gizmos, balls, labels and the connecting line."""
        with self.lock, self.client.atomic():
            sc = self.client.scene
            for node in self.wp_nodes:
                node.remove()
            self.wp_nodes = []
            self.wp_generation += 1
            sel = int(self.g_selected.value) - 1
            for i, p in enumerate(self.points):
                name = f"/ned/draw/wp{i}"
                tc = sc.add_transform_controls(name, scale=1.2, position=p, disable_rotations=True)
                # a gizmo is waypoint i until the next rebuild; later drags of it are stale
                tc.on_update(lambda e, i=i, gen=self.wp_generation: self._on_drag(i, gen, e))
                sc.add_icosphere(f"{name}/ball", radius=0.25, color=(255, 40, 40) if i == sel else (255, 90, 170))
                sc.add_label(f"{name}/label", f"{i + 1}", position=(0.0, 0.0, -0.5))
                self.wp_nodes.append(tc)
            self._redraw_line()
            self._write_list()

    def _redraw_line(self) -> None:
        p = np.array(self.points, dtype=float).reshape(-1, 3)
        if self.pattern == "lawnmower" and len(p) >= 3:
            p = np.vstack([p, p[:1]])
        seg = S.polyline_segments(p)
        sc = self.client.scene
        if len(seg):
            sc.add_line_segments("/ned/draw_line", seg, colors=(255, 90, 170), thickness=0.06)
        else:
            handle = sc.get_handle_by_name("/ned/draw_line")
            if handle is not None:
                handle.remove()

    def _write_list(self) -> None:
        k = len(self.points)
        lines = [f"**{k} waypoint{'s' if k != 1 else ''}** ({self.g_pattern.value})"]
        for i, p in enumerate(self.points):
            lines.append(f"{i + 1}. ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m")
        self.g_list.content = "\n".join(lines)
        self.g_selected.max = max(1, k)

    def mission_document(self) -> dict:
        d = self.snapshot()
        depth = self.v.terrain(self.terrain_id).depth_range if self.terrain_id else None
        return S.mission_document(
            d.pattern, d.points_ned, terrain_id=self.terrain_id, name=self.g_name.value,
            offset_m=float(self.g_offset.value), speed_m_s=float(self.g_speed.value),
            hits_ned=d.hits_ned, terrain_depth_range_m=depth,
        )

    def save(self) -> None:
        try:
            doc = self.mission_document()
            mid = self.v.backend.save_mission(doc)
        except ValueError as exc:
            self._say(f"**Not saved:** {exc}")
            return
        except Exception as exc:
            log.exception("viewer: saving a mission failed")
            self._say(f"**Not saved (internal error):** {exc!r}")
            return
        with self.lock:
            self.mission_id = mid
            self.g_run.disabled = False
        self._say(f"Saved mission `{mid}`")

    def start_run(self) -> None:
        if self.mission_id is None:
            self._say("_save the mission first_")
            return
        try:
            rid = self.v.backend.start_run(self.mission_id)
        except ValueError as exc:
            self._say(f"**Run not started:** {exc}")
            return
        except Exception as exc:
            log.exception("viewer: starting a run failed")
            self._say(f"**Run not started (internal error):** {exc!r}")
            return
        with self.lock:
            self.active_run = rid
            self.g_progress.value = 0.0
            self.g_progress.visible = True
        self._say(f"Run `{rid}` queued")

    def _poll_run(self, now: float) -> None:
        if self.active_run is None or now - self.last_poll < 0.5:
            return
        self.last_poll = now
        rid = self.active_run
        try:
            st = self.v.backend.run_status(rid)
        except Exception as exc:
            log.exception("viewer: run status of %s failed", rid)
            self.active_run = None
            self.g_progress.visible = False
            self._say(f"**Lost track of run `{rid}`:** {exc}")
            return
        self.g_progress.value = float(np.clip(st.progress, 0.0, 1.0)) * 100.0
        self._say(f"Run `{rid}`: {st.status} {100 * st.progress:.0f}%" + (f" - {st.message}" if st.message else ""))
        if st.finished:
            self.active_run = None
            self.g_progress.visible = False
            self.refresh_lists()
            if st.succeeded:
                self.select_run(rid)

    # -- playback -------------------------------------------------------------------------------

    def select_run(self, run_id: str | None) -> None:
        if run_id is None:
            return
        try:
            pb = self.v.backend.run_playback(run_id)
        except Exception as exc:
            log.exception("viewer: loading run %s failed", run_id)
            self.g_pose.content = f"**Cannot load run `{run_id}`:** {exc}"
            return
        if pb.terrain_id is not None and pb.terrain_id != self.terrain_id:
            self.select_terrain(pb.terrain_id)
        with self.lock:
            self.playback, self.run_id = pb, run_id
            label = self._label_of(self.run_options, run_id)
            if label:
                self._set_quietly(self.g_runs, label)
            rec = pb.recording
            t = rec.t
            self.playing = False
            self.g_play.label = "Play"
            self.g_play.disabled = False
            step = float(np.median(np.diff(t))) if len(t) > 1 else 0.1
            self.g_time.disabled = len(t) < 2
            self.g_time.min = float(t[0])
            self.g_time.max = float(t[-1]) if len(t) > 1 else float(t[0]) + step
            self.g_time.step = step
            self._set_quietly(self.g_time, float(t[0]))
            self.t = float(t[0])
            self._frame_robot()
            self._build_run_scene(pb)
            self._build_plots(pb)
            self.g_panel.expand()
            self.g_summary.content = S.summary_markdown(pb.summary or getattr(rec, "summary", {}) or {})
            self._show_heat()
            self.draw(force_plots=True)

    def _build_run_scene(self, pb: Playback) -> None:
        sc = self.client.scene
        with self.client.atomic():
            pose = self._pose(self.t)
            cv, cf = S.cylinder_mesh()
            li = S.link_instances(pose)
            self.robot_nodes["links"] = sc.add_batched_meshes_simple(
                "/ned/robot/links", cv, cf, li.wxyz, li.positions, batched_scales=li.scales,
                batched_colors=(255, 140, 0), lod="off", cast_shadow=False)
            sphere = trimesh.creation.icosphere(subdivisions=2)
            n_j = len(pose.joint_positions)
            self.robot_nodes["joints"] = sc.add_batched_meshes_simple(
                "/ned/robot/joints", sphere.vertices * (0.95 * pose.radius_m), sphere.faces,
                np.tile([1.0, 0, 0, 0], (n_j, 1)), pose.joint_positions, batched_colors=(70, 70, 70), lod="off", cast_shadow=False)
            ti = S.thruster_instances(pose)
            self.robot_nodes["pods"] = sc.add_batched_meshes_simple(
                "/ned/robot/pods", cv, cf, ti.wxyz, ti.positions, batched_scales=ti.scales,
                batched_colors=(40, 40, 40), lod="off", cast_shadow=False)
            av, af = S.arrow_mesh()
            ai = S.thrust_arrow_instances(pose, np.zeros(len(ti.positions)), self.v.arrow_m_per_n)
            self.robot_nodes["thrust"] = sc.add_batched_meshes_simple(
                "/ned/robot/thrust", av, af, ai.wxyz, ai.positions, batched_scales=ai.scales,
                batched_colors=(230, 60, 200), lod="off", cast_shadow=False)
            fr = S.camera_frustum(pose, self.v.camera.hfov_deg, self.v.camera.vfov_deg, self.v.frustum_depth_m)
            self.robot_nodes["camera"] = sc.add_camera_frustum(
                "/ned/robot/camera", fr.fov, fr.aspect, scale=fr.scale, color=(60, 200, 255),
                wxyz=fr.wxyz, position=fr.position, thickness=0.02)
            for name in ("/ned/path/planned", "/ned/path/driven"):
                h = sc.get_handle_by_name(name)
                if h is not None:
                    h.remove()
            if pb.path_ned is not None and len(pb.path_ned) >= 2:
                sc.add_line_segments("/ned/path/planned", S.polyline_segments(pb.path_ned), colors=(255, 255, 255), thickness=0.05)
            rec = pb.recording
            idx = S.decimate_series(len(rec), 4000)
            track = rec["p_n"][idx]
            track = track[np.all(np.isfinite(track), axis=1)]
            if len(track) >= 2:
                sc.add_line_segments("/ned/path/driven", S.polyline_segments(track), colors=(60, 220, 120), thickness=0.03)

    def _show_heat(self) -> None:
        sc = self.client.scene
        pb = self.playback
        handle = sc.get_handle_by_name("/ned/heat")
        terrain_node = sc.get_handle_by_name("/ned/terrain")
        show = (pb is not None and pb.coverage_faces is not None and pb.terrain_id == self.terrain_id
                and self.terrain_id is not None and self.g_heat.value)
        if show:
            glb = self.v.terrain(self.terrain_id).heat_glb(pb.coverage_faces)
            if handle is None or self.heat_key != (self.run_id, self.terrain_id):
                handle = sc.add_glb("/ned/heat", glb, cast_shadow=False, receive_shadow=False)
                self.heat_key = (self.run_id, self.terrain_id)
            handle.visible = True
        elif handle is not None:
            handle.visible = False
        if terrain_node is not None:
            terrain_node.visible = not show

    def _build_plots(self, pb: Playback) -> None:
        for h, *_ in self.plots:
            h.remove()
        self.plots = []
        rec = pb.recording
        idx = S.decimate_series(len(rec), 300)
        t = rec.t[idx]
        thrusters = self.v.robot.spec.thrusters
        links = sorted({th.link for th in thrusters})
        T = np.abs(np.nan_to_num(rec["thrust"][idx]))
        per_link = [T[:, [k for k, th in enumerate(thrusters) if th.link == ln]].sum(axis=1) for ln in links]
        specs = [
            ("Cross-track (m)", [("cross-track", rec["cross_track"][idx], "#e8590c")]),
            ("Stand-off error (m)", [("stand-off", rec["standoff_error"][idx], "#1c7ed6")]),
            ("|thrust| per link (N)", [(f"link {ln}", y, c) for ln, y, c in zip(links, per_link, ("#2f9e44", "#f08c00", "#9c36b5", "#1098ad", "#e03131"))]),
            ("Coverage (%)", [("coverage", 100.0 * rec["coverage"][idx], "#37b24d")]),
        ]
        with self.g_plots:
            for title, series in specs:
                ys = [s[1] for s in series]
                yr = S.y_range(ys)
                data = S.cursor_plot_data(t, ys, self.t, yr)
                cfg = (uplot.Series(label="t (s)"),) + tuple(
                    uplot.Series(label=lbl, stroke=col, width=1.5) for lbl, _, col in series
                ) + (uplot.Series(label="now", stroke="#868e96", width=1.5, points={"show": False}),)
                h = self.client.gui.add_uplot(
                    data, cfg, title=title, aspect=2.2,
                    scales={"x": uplot.Scale(time=False, range=(float(t[0]), float(t[-1]) if t[-1] > t[0] else float(t[0]) + 1.0)),
                            "y": uplot.Scale(range=yr)},
                    legend=uplot.Legend(show=False),
                )
                self.plots.append((h, t, ys, yr))

    def _pose(self, t: float) -> S.RobotPose:
        smp = S.sample_at(self.playback.recording, t)
        return S.robot_pose(self.v.robot, self.data, S.configuration(smp.p_n, smp.quat_wxyz, smp.q_joints))

    def seek(self, t: float) -> None:
        with self.lock:
            if self.playback is None:
                return
            self.t = t
            self.draw(force_plots=True)

    def toggle_play(self) -> None:
        with self.lock:
            if self.playback is None:
                return
            t = self.playback.recording.t
            if not self.playing and self.t >= t[-1]:
                self.t = float(t[0])  # play again from the start
            self.playing = not self.playing
            self.last_tick = time.monotonic()
            self.g_play.label = "Pause" if self.playing else "Play"

    def tick(self, now: float) -> None:
        self._poll_run(now)
        with self.lock:
            if not self.playing or self.playback is None:
                return
            t_end = float(self.playback.recording.t[-1])
            self.t = min(t_end, self.t + (now - self.last_tick) * SPEEDS[self.g_rate.value])
            self.last_tick = now
            if self.t >= t_end:
                self.playing = False
                self.g_play.label = "Play"
            self.draw(force_plots=not self.playing)
            self.v.frame_count += 1

    def draw(self, force_plots: bool = False) -> None:
        """Put the robot, thrust arrows, frustum, pose text, slider and plot cursors at self.t."""
        pb = self.playback
        if pb is None:
            return
        smp = S.sample_at(pb.recording, self.t)
        pose = S.robot_pose(self.v.robot, self.data, S.configuration(smp.p_n, smp.quat_wxyz, smp.q_joints))
        with self.client.atomic():
            li = S.link_instances(pose)
            n = self.robot_nodes
            n["links"].batched_positions = li.positions
            n["links"].batched_wxyzs = li.wxyz
            n["joints"].batched_positions = pose.joint_positions
            ti = S.thruster_instances(pose)
            n["pods"].batched_positions = ti.positions
            n["pods"].batched_wxyzs = ti.wxyz
            ai = S.thrust_arrow_instances(pose, smp.thrust, self.v.arrow_m_per_n)
            n["thrust"].batched_positions = ai.positions
            n["thrust"].batched_wxyzs = ai.wxyz
            n["thrust"].batched_scales = ai.scales
            fr = S.camera_frustum(pose, self.v.camera.hfov_deg, self.v.camera.vfov_deg, self.v.frustum_depth_m)
            n["camera"].position = fr.position
            n["camera"].wxyz = fr.wxyz
            self.g_pose.content = S.head_text(smp.t, pose.head)
            self._set_quietly(self.g_time, round(float(np.clip(round(smp.t / self.g_time.step) * self.g_time.step, self.g_time.min, self.g_time.max)), 6))
            if self.g_follow.value:
                self._follow(pose.head)
            now = time.monotonic()
            if force_plots or now - self.last_plot >= 1.0 / self.v.plot_hz:
                self.last_plot = now
                for h, t, ys, yr in self.plots:
                    h.data = S.cursor_plot_data(t, ys, smp.t, yr)

    def _frame_robot(self, distance_m: float = 15.0) -> None:
        """Aim the camera at the head at self.t from ``distance_m``, keeping the view direction."""
        head = S.ned_to_viewer(self._pose(self.t).head)
        cam = self.client.camera
        try:
            back = np.asarray(cam.position) - np.asarray(cam.look_at)
        except AssertionError:  # no camera message from the browser yet
            return
        back = back / (np.linalg.norm(back) or 1.0)
        cam.position = head + distance_m * back
        cam.look_at = head

    def _follow(self, head_ned: np.ndarray) -> None:
        cam = self.client.camera
        try:
            offset = np.asarray(cam.position) - np.asarray(cam.look_at)
        except AssertionError:  # no camera message from the browser yet
            return
        target = S.ned_to_viewer(head_ned)
        cam.position = target + offset
        cam.look_at = target
