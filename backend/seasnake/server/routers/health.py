"""/api/health and /api/viewer."""

from __future__ import annotations

from fastapi import APIRouter, Depends, Request

import seasnake
from seasnake.server.routers.deps import Settings, get_settings, get_viewer, get_worker
from seasnake.server.worker import RunWorker

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health", summary="Liveness: answers without touching the database")
async def health(worker: RunWorker = Depends(get_worker)):
    st = worker.status()
    return {"status": "ok", "version": seasnake.__version__, "runs_running": len(st["running"]),
            "runs_queued": len(st["queued"]), "max_workers": st["max_workers"]}


@router.get("/viewer", summary="Where the 3D viewer (viser) listens, for the dashboard's iframe")
async def viewer(request: Request, settings: Settings = Depends(get_settings), v=Depends(get_viewer)):
    if v is None or settings.viewer_port is None:
        return {"enabled": False, "url": None, "port": settings.viewer_port, "error": settings.viewer_error}
    # the browser reaches the viewer on the host it reached the API with
    host = request.url.hostname or "127.0.0.1"
    if ":" in host and not host.startswith("["):
        host = f"[{host}]"
    return {"enabled": True, "url": f"http://{host}:{settings.viewer_port}/",
            "port": settings.viewer_port, "error": None}
