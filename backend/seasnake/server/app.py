"""The FastAPI app: REST under /api (OpenAPI at /docs), the dashboard (``frontend/``) at /.

``create_app(data_dir, ...)`` builds the app; its lifespan owns the resources, in this order:
the Store (one per data directory; seeded with the example terrains and missions on the first
start), the RunWorker (runs in child processes), and the viser Viewer when ``viewer_port`` is
set. On exit they are closed in reverse order; runs still going are left for the next start to
show as interrupted.

Built by ``seasnake serve`` (``origin_policy`` given), every request passes
``origins.OriginGuard`` first: a ``Host`` that is not this server's is answered 421, a foreign
``Origin`` (or, without one, ``Sec-Fetch-Site: cross-site``) 403, before anything is read.

Errors are JSON ``{"detail": {"message", "problems": [{"path", "message", "value"}], "error"}}``
with 400 (bad input: mission field, terrain check), 404, 405, 409 (conflict), 413 (too large),
415 (content type), 422 (request shape), each documented on every operation of the OpenAPI
schema; bodies are cut to a few KB (``deps.detail``) and never hold a traceback or a server path.
Every request body is capped as it streams in (``BodyLimit``); mission bodies are parsed in the
threadpool (``routers.missions``), so /api/health answers while a bad one is refused.
"""

from __future__ import annotations

import logging
import re
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

import seasnake
from seasnake.errors import SeasnakeError
from seasnake.mission.resolve import MissionRefError
from seasnake.mission.spec import MissionError, cut
from seasnake.mission.store import MAX_TERRAIN_BYTES, ConflictError, NotFoundError, Store, TooLargeError
from seasnake.paths import FRONTEND_DIR, MISSIONS_DIR, REPO_DIR, TERRAIN_DIR
from seasnake.server.origins import OriginGuard, OriginPolicy
from seasnake.server.robots import RobotService
from seasnake.server.routers import health, missions, robots, runs, terrains
from seasnake.server.routers.deps import ERROR_RESPONSES, MAX_PROBLEMS, Settings, detail
from seasnake.server.worker import RunWorker
from seasnake.world.terrain import TerrainError

log = logging.getLogger("seasnake.server")

MAX_MISSION_BYTES = 1 * 2**20
UPLOAD_PATH = "/api/terrains"
_MULTIPART_OVERHEAD = 64 * 1024  # form fields and part headers besides the file itself


class BodyLimit:
    """ASGI middleware: a terrain upload (POST ``path``) whose body is over ``limit`` is answered
    413 before it is read (Content-Length), or as soon as the count passes the cap (chunked
    bodies), so an oversized upload never reaches the disk; every other request body (missions,
    runs) the same way at ``other_limit`` (None: uncapped), so a mission body is never read
    whole before its cap is checked."""

    class _Over(BaseException):
        """Past the cap. A BaseException, so the body parser's ``except Exception`` (which
        would answer 400 "error parsing the body") lets it through to this middleware."""

    def __init__(self, app, *, path: str, limit: int, other_limit: int | None = None):
        self.app, self.path, self.limit, self.other_limit = app, path, limit, other_limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        upload = scope["method"] == "POST" and scope["path"].rstrip("/") == self.path
        limit = self.limit if upload else self.other_limit
        if limit is None:
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        cl = headers.get(b"content-length")
        if cl is not None and cl.isdigit() and int(cl) > limit:
            return await self._reply(send, int(cl), upload)
        seen = 0
        started = False

        async def counted():
            nonlocal seen
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > limit:
                    raise BodyLimit._Over()
            return msg

        async def tracked_send(msg):
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, counted, tracked_send)
        except BodyLimit._Over:
            if not started:
                await self._reply(send, seen, upload, streamed=True)

    async def _reply(self, send, size: int, upload: bool = True, streamed: bool = False):
        if upload:
            cap = self.limit - _MULTIPART_OVERHEAD
            d = detail(f"upload: the request body ({size} bytes) is over the terrain upload cap of {cap} bytes "
                       f"({cap / 2**20:.1f} MiB)", [("file", "over the upload cap", size)], "TooLargeError")
        else:
            cap = self.other_limit
            d = detail(f"body: the request body ({'at least ' if streamed else ''}{size} bytes) is over the cap of "
                       f"{cap} bytes ({cap / 2**20:.1f} MiB) for a mission document or another API request",
                       [("body", "over the request body cap", size)], "TooLargeError")
        # Connection: close, so the server stops reading the rest (else uvicorn drains it)
        body = JSONResponse(status_code=413, content={"detail": d}, headers={"connection": "close"})
        await send({"type": "http.response.start", "status": 413, "headers": body.raw_headers})
        await send({"type": "http.response.body", "body": body.body})


def _error_response(status: int, exc: Exception, problems: list[tuple[str, str, Any]] | None = None) -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": detail(str(exc), problems, type(exc).__name__)})


def _install_handlers(app: FastAPI) -> None:
    @app.exception_handler(MissionError)
    async def _mission(request: Request, exc: MissionError):
        resp = _error_response(400, exc, exc.problems)
        if exc.n_problems > len(exc.problems):  # MissionError keeps the first few, counts the rest
            d = detail(str(exc), exc.problems, type(exc).__name__)
            d["more_problems"] = exc.n_problems - len(exc.problems)
            resp = JSONResponse(status_code=400, content={"detail": d})
        return resp

    @app.exception_handler(TerrainError)
    async def _terrain(request: Request, exc: TerrainError):
        return _error_response(400, exc, [("file", f"failed check {exc.check!r}", exc.source)])

    @app.exception_handler(NotFoundError)
    async def _not_found(request: Request, exc: NotFoundError):
        return _error_response(404, exc, [(exc.kind, "not found", exc.id)])

    @app.exception_handler(MissionRefError)
    async def _reference(request: Request, exc: MissionRefError):
        # terrain / robot naming no stored terrain or bundled robot (mission.resolve): the
        # message echoes the value only, never a server path nor whether a path exists
        return _error_response(422, exc, exc.problems)

    @app.exception_handler(ConflictError)
    async def _conflict(request: Request, exc: ConflictError):
        return _error_response(409, exc)

    @app.exception_handler(TooLargeError)
    async def _too_large(request: Request, exc: TooLargeError):
        return _error_response(413, exc, [("file", "over the upload cap", None)])

    @app.exception_handler(SeasnakeError)
    async def _seasnake(request: Request, exc: SeasnakeError):
        return _error_response(400, exc)

    @app.exception_handler(RequestValidationError)
    async def _request(request: Request, exc: RequestValidationError):
        errors = exc.errors()
        problems = [(".".join(cut(str(p), 60) for p in e.get("loc", ())), e.get("msg", ""), e.get("input"))
                    for e in errors[:MAX_PROBLEMS]]
        msg = "invalid request: " + "; ".join(f"{p}: {m}" for p, m, _ in problems)
        if len(errors) > MAX_PROBLEMS:
            msg += f"; and {len(errors) - MAX_PROBLEMS} more"
        d = detail(msg, problems, "RequestValidationError")
        if len(errors) > MAX_PROBLEMS:
            d["more_problems"] = len(errors) - MAX_PROBLEMS
        return JSONResponse(status_code=422, content={"detail": d})

    @app.exception_handler(RecursionError)
    async def _recursion(request: Request, exc: RecursionError):
        return JSONResponse(status_code=400, content={"detail": detail(
            "the request nests too deeply", [("body", "nested too deeply", None)], "RecursionError")})

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        # a bug: logged with its traceback (uvicorn), answered without one and without paths
        log.error("%s %s: unhandled %s", request.method, request.url.path, type(exc).__name__)
        return JSONResponse(status_code=500, content={"detail": detail(
            "internal error: seasnake hit a bug handling this request; its log has the details", [],
            "InternalError")})

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        if isinstance(exc.detail, dict):
            d = exc.detail
        elif exc.status_code == 400 and str(exc.detail) == "There was an error parsing the body":
            # FastAPI's answer to a JSON body it could not decode (nested past the parser's
            # depth, an integer past Python's 4300 digits): say so, and name the body
            d = detail("the request body could not be read as JSON: nested too deeply, a number too long, or "
                       "not JSON at all", [("body", "not readable as JSON", None)], "BodyError")
        else:
            d = detail(str(exc.detail))
        return JSONResponse(status_code=exc.status_code, content={"detail": d}, headers=getattr(exc, "headers", None))


_HTTP_METHODS = {"get", "put", "post", "delete", "patch", "head", "options"}


def _methods_for(app: FastAPI, path: str) -> list[str]:
    """The methods the OpenAPI schema lists for ``path`` (for a 405's Allow; empty: no such
    path). The path templates are compiled once."""
    table = getattr(app.state, "route_methods", None)
    if table is None:
        table = []
        for template, ops in app.openapi().get("paths", {}).items():
            rx = re.compile("^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template)) + "$")
            methods = {m.upper() for m in ops if m in _HTTP_METHODS}
            table.append((rx, methods | ({"HEAD"} if "GET" in methods else set())))
        app.state.route_methods = table
    allowed: set[str] = set()
    for rx, methods in table:
        if rx.match(path):
            allowed |= methods
    return sorted(allowed)


def _start_viewer(app: FastAPI, store: Store, worker: RunWorker, host: str, port: int):
    """The viser viewer over the store and the worker (``backend.StoreBackend``)."""
    from seasnake.robot import build_model, eely500
    from seasnake.server.backend import StoreBackend
    from seasnake.server.viewer import Viewer

    robot = build_model(eely500())
    cap = app.state.settings.max_upload_bytes
    backend = StoreBackend(store, worker, max_upload_bytes=cap)
    viewer = Viewer(backend, robot, host=host, port=port, max_upload_bytes=cap,
                    origin_policy=app.state.origin_policy).start()
    worker.on_finish = lambda run_id: viewer.refresh()  # the run shows in the viewer's list
    return viewer


def _install_docs(app: FastAPI) -> None:
    """Swagger UI at /docs with its scripts from an installed package (the Swagger UI 5 files
    that fastapi-offline ships; version 5 reads the OpenAPI 3.1 that FastAPI writes), not a CDN:
    a browser without internet access (a ship, a lab network) still gets the API page."""
    import fastapi_offline
    from fastapi.openapi.docs import get_swagger_ui_html

    assets = Path(fastapi_offline.__file__).resolve().parent / "static"
    app.mount("/docs-assets", StaticFiles(directory=assets), name="docs-assets")

    @app.get("/docs", include_in_schema=False)
    async def _docs():
        return get_swagger_ui_html(
            openapi_url=app.openapi_url, title=f"{app.title} API",
            swagger_js_url="/docs-assets/swagger-ui-bundle.js", swagger_css_url="/docs-assets/swagger-ui.css",
            swagger_favicon_url="/docs-assets/favicon.png",
        )


def create_app(
    data_dir: str | Path,
    *,
    viewer_port: int | None = 8080,
    viewer_host: str = "127.0.0.1",
    seed: bool = True,
    max_workers: int = 1,
    max_upload_bytes: int = MAX_TERRAIN_BYTES,
    start_method: str = "forkserver",
    plots: bool = True,
    frontend_dir: str | Path | None = FRONTEND_DIR,
    origin_policy: OriginPolicy | None = None,
    recover: bool = False,
    cancel_grace_s: float = 10.0,
) -> FastAPI:
    """The seasnake API and dashboard over the data directory ``data_dir`` (created if missing).

    viewer_port: port of the viser 3D viewer (None: no viewer). seed: add the example terrains
    and missions on the first start. max_workers: runs simulated at once (the rest queue).
    max_upload_bytes: terrain upload cap. start_method: 'forkserver' or 'spawn' for the run
    processes. plots: write each run's PNG plots. frontend_dir: the static dashboard (None: none).
    origin_policy: the Host and Origin checks of the API and the viewer's websocket (None: none;
    ``seasnake serve`` always gives one). recover: open the store with ``recover=True`` (rebuild
    the index from the files on disk; ``mission.recovery``). cancel_grace_s: how long a cancelled
    run may take to stop before its process is killed (``RunWorker``).
    """
    data_dir = Path(data_dir).expanduser()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        try:
            store = Store(data_dir, terrain_dirs=[REPO_DIR], recover=recover)
        except BaseException as exc:
            app.state.startup_error = exc  # for serve(), which reports it after uvicorn gave up
            raise
        worker = viewer = None
        app.state.settings.viewer_port, app.state.settings.viewer_error = viewer_port, None
        try:
            if store.interrupted_at_open:
                log.warning("runs %s were in progress when seasnake last stopped; marked interrupted",
                            ", ".join(store.interrupted_at_open))
            if seed and TERRAIN_DIR.is_dir() and MISSIONS_DIR.is_dir():
                done = store.seed_examples(TERRAIN_DIR, MISSIONS_DIR)
                if done["terrains"] or done["missions"]:
                    log.info("seeded %s with %d example terrains and %d missions", data_dir,
                             len(done["terrains"]), len(done["missions"]))
            if store.recovery is not None:  # --recover: say what was indexed and what was set apart
                for line in store.recovery.summary().splitlines():
                    log.warning("%s", line)
            worker = RunWorker(store, max_workers=max_workers, start_method=start_method, plots=plots,
                               cancel_grace_s=cancel_grace_s).start()
            app.state.store, app.state.worker = store, worker
            app.state.viewer = None
            if viewer_port is not None:
                try:
                    viewer = _start_viewer(app, store, worker, viewer_host, viewer_port)
                except ImportError as exc:  # the viewer module is not installed in this checkout
                    app.state.settings.viewer_error = f"the 3D viewer is not available: {exc}"
                    log.error(app.state.settings.viewer_error)
                app.state.viewer = viewer
                if viewer is not None:
                    app.state.settings.viewer_port = viewer.port  # the port viser got (port 0: any free one)
                    app.state.origin_policy = viewer.origin_policy  # with that port
        except BaseException as exc:
            app.state.startup_error = exc
            raise
        else:
            yield
        finally:
            if viewer is not None:
                try:
                    viewer.stop()
                except Exception:
                    log.exception("stopping the viewer")
            if worker is not None:
                worker.close()
            store.close()

    app = FastAPI(
        title="seasnake",
        version=seasnake.__version__,
        description="Guidance and inspection missions for underwater snake robots: terrains, missions, runs.",
        lifespan=lifespan,
        docs_url=None,  # served below from the swagger-ui-bundle package: /docs works offline
    )
    _install_docs(app)
    app.state.startup_error = None
    app.state.origin_policy = origin_policy
    app.state.settings = Settings(
        data_dir=data_dir,
        max_upload_bytes=int(max_upload_bytes),
        max_mission_bytes=MAX_MISSION_BYTES,
        viewer_port=viewer_port,
    )
    app.state.robots = RobotService()  # bundled robots, flight envelopes cached in memory
    _install_handlers(app)
    for r in (health.router, terrains.router, missions.router, runs.router, robots.router):
        app.include_router(r, responses=ERROR_RESPONSES)

    @app.api_route("/api/{path:path}", methods=["GET", "POST", "PUT", "DELETE", "PATCH"], include_in_schema=False)
    async def _no_route(path: str, request: Request):
        if path.endswith("/") and path.strip("/"):  # /api/terrains/ -> /api/terrains
            return RedirectResponse(request.url.replace(path=f"/api/{path.rstrip('/')}"), status_code=307)
        allowed = _methods_for(app, f"/api/{path}")
        if allowed:
            return JSONResponse(status_code=405, headers={"Allow": ", ".join(allowed)}, content={"detail": detail(
                f"{request.method} is not allowed on /api/{path}; allowed: {', '.join(allowed)}",
                [("method", "not allowed", request.method)])})
        return JSONResponse(status_code=404, content={"detail": detail(f"no API route /api/{path}", [("path", "unknown", f"/api/{path}")])})

    app.add_middleware(BodyLimit, path=UPLOAD_PATH, limit=int(max_upload_bytes) + _MULTIPART_OVERHEAD,
                       other_limit=MAX_MISSION_BYTES)
    if frontend_dir is not None and Path(frontend_dir).is_dir():
        app.mount("/", StaticFiles(directory=Path(frontend_dir), html=True), name="frontend")
    else:
        @app.get("/", include_in_schema=False)
        async def _no_frontend():
            return JSONResponse({"message": f"seasnake API; no dashboard at {frontend_dir}; see /docs"})
    # added last: the outermost middleware, so a refused request is answered before any other reads it
    app.add_middleware(OriginGuard, policy=lambda: app.state.origin_policy)
    return app
