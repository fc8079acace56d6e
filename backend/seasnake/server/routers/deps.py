"""Services for the routers (owned by the app's lifespan, injected with ``Depends``) and the
one error shape of the API::

    {"detail": {"message": "...", "problems": [{"path": "...", "message": "...", "value": ...}],
                "error": "<exception class>"}}
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import HTTPException, Request

from seasnake.mission.store import Store
from seasnake.server.worker import RunWorker


@dataclass
class Settings:
    """What the routers need besides the store and the worker."""

    data_dir: Path
    max_upload_bytes: int
    max_mission_bytes: int
    viewer_port: int | None
    viewer_error: str | None = None


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_worker(request: Request) -> RunWorker:
    return request.app.state.worker


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_robots(request: Request):
    """The bundled robots and their envelope cache (``server.robots.RobotService``)."""
    return request.app.state.robots


def get_viewer(request: Request):
    return getattr(request.app.state, "viewer", None)


def notify_viewer(request: Request) -> None:
    """Tell the 3D viewer its terrain and run lists changed (after an upload or a delete)."""
    v = get_viewer(request)
    if v is not None:
        try:
            v.refresh()
        except Exception:
            logging.getLogger("seasnake.server").exception("viewer refresh")


def json_value(v: Any, depth: int = 0) -> Any:
    """A bad value as JSON: numbers (NaN/inf as strings, JSON has none), strings, short lists
    and dicts of those; anything else as its repr (cut at 200 characters)."""
    if v is None or isinstance(v, (bool, int, str)):
        return v if not isinstance(v, str) or len(v) <= 500 else v[:500] + "..."
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v).replace("nan", "NaN").replace("inf", "Infinity")
    if depth < 4 and isinstance(v, (list, tuple)) and len(v) <= 50:
        return [json_value(x, depth + 1) for x in v]
    if depth < 4 and isinstance(v, dict) and len(v) <= 50:
        return {str(k): json_value(x, depth + 1) for k, x in v.items()}
    r = repr(v)
    return r if len(r) <= 200 else r[:200] + "..."


def detail(message: str, problems: list[tuple[str, str, Any]] | None = None, error: str | None = None) -> dict:
    d: dict[str, Any] = {"message": message}
    d["problems"] = [{"path": p, "message": m, "value": json_value(v)} for p, m, v in (problems or [])]
    if error is not None:
        d["error"] = error
    return d


def api_error(status: int, message: str, problems: list[tuple[str, str, Any]] | None = None) -> HTTPException:
    """An HTTPException with the API's error body."""
    return HTTPException(status_code=status, detail=detail(message, problems))
