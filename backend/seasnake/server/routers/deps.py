"""Services for the routers (owned by the app's lifespan, injected with ``Depends``) and the
one error shape of the API::

    {"detail": {"message": "...", "problems": [{"path": "...", "message": "...", "value": ...}],
                "error": "<exception class>"}}
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import HTTPException, Request
from pydantic import BaseModel, Field

from seasnake.mission.spec import cut, short_repr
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


MAX_PROBLEMS = 10
"""Problems an error body lists; with the cuts below a body stays under about 7 KB whatever the
input (a message of 2500 characters, problems of 120 + 200 + about 300)."""


def json_value(v: Any, depth: int = 0) -> Any:
    """A bad value as JSON, kept short: numbers (NaN/inf as strings, JSON has none), strings cut
    at 200 characters, lists and dicts of those while their JSON stays under 300 characters;
    anything else (or anything longer) as its repr cut to about 80 characters."""
    if v is None or isinstance(v, bool):
        return v
    if isinstance(v, int):
        return v if v.bit_length() <= 64 else short_repr(v)
    if isinstance(v, str):
        return cut(v, 200)
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v).replace("nan", "NaN").replace("inf", "Infinity")
    if depth < 2 and isinstance(v, (list, tuple, dict)) and len(v) <= 10:
        out = ({cut(str(k), 60): json_value(x, depth + 1) for k, x in v.items()} if isinstance(v, dict)
               else [json_value(x, depth + 1) for x in v])
        if depth > 0 or len(json.dumps(out)) <= 300:
            return out
    return short_repr(v)


def detail(message: str, problems: list[tuple[str, str, Any]] | None = None, error: str | None = None) -> dict:
    """The API's error body: the message cut at 2500 characters, at most MAX_PROBLEMS problems
    (``more_problems`` counts the rest) with path and message cut short and values by
    ``json_value``."""
    problems = list(problems or [])
    d: dict[str, Any] = {"message": cut(str(message), 2500)}
    d["problems"] = [{"path": cut(str(p), 120), "message": cut(str(m), 200), "value": json_value(v)}
                     for p, m, v in problems[:MAX_PROBLEMS]]
    if len(problems) > MAX_PROBLEMS:
        d["more_problems"] = len(problems) - MAX_PROBLEMS
    if error is not None:
        d["error"] = error
    return d


class Problem(BaseModel):
    path: str = Field(description="the field (dotted path), parameter or file at fault")
    message: str
    value: Any = Field(None, description="the bad value, cut short")


class ErrorDetail(BaseModel):
    message: str
    problems: list[Problem] = []
    more_problems: int | None = Field(None, description="problems left out of the list")
    error: str | None = Field(None, description="the kind of error")


class ErrorOut(BaseModel):
    """The body of every 4xx (and of the 500 that should never happen)."""

    detail: ErrorDetail


ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    status: {"model": ErrorOut, "description": text} for status, text in (
        (400, "Bad input: a mission field, a terrain check, a body that cannot be parsed; the problems name it"),
        (403, "Refused: the request came from a foreign origin or host"),
        (404, "No such resource or route"),
        (405, "Method not allowed on this path"),
        (409, "Conflict with the resource's state"),
        (413, "Request body over its cap"),
        (415, "Unsupported content type"),
        (421, "Misdirected: the Host header names none of the server's addresses"),
        (422, "A missing or ill-typed parameter or field, or a reference to nothing stored"),
    )
}
"""Documented on every operation (``include_router(..., responses=ERROR_RESPONSES)``), so a
schema-driven client finds no status the schema does not list."""


def api_error(status: int, message: str, problems: list[tuple[str, str, Any]] | None = None) -> HTTPException:
    """An HTTPException with the API's error body."""
    return HTTPException(status_code=status, detail=detail(message, problems))
