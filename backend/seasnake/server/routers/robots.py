"""/api/robots: the bundled robots and their flight envelopes (table as JSON, or the polar
PNG with ``format=png``). A robot name is matched case-insensitively ("eely500", "EELY500");
an unknown one is a 404, a bad shape, thruster or step a 422 naming the query field."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Query
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response
from pydantic import BaseModel

from seasnake.control.envelope import parse_shape
from seasnake.errors import SeasnakeError
from seasnake.server.robots import RobotService, UnknownRobotError
from seasnake.server.routers.deps import api_error, get_robots

router = APIRouter(prefix="/api/robots", tags=["robots"])


class EnvelopeRow(BaseModel):
    direction_deg: float
    speed_m_s: float
    current_m_s: float


class EnvelopeOut(BaseModel):
    robot: str
    shape: str | list[float]
    failed_thrusters: list[int]
    profile: str
    margin: float
    cap_m_s: float
    frame: str
    min_current_m_s: float
    rows: list[EnvelopeRow]
    compute_time_s: float
    cached: bool


def _failed(values: list[str], n: int) -> list[int]:
    out = []
    for v in values:
        for part in str(v).split(","):
            part = part.strip()
            if not part:
                continue
            try:
                k = int(part)
            except ValueError:
                raise api_error(422, f"failed: {part!r} is not a thruster index", [("query.failed", "not an integer", part)]) from None
            if not 0 <= k < n:
                raise api_error(422, f"failed: thruster {k} is not in 0..{n - 1}", [("query.failed", f"not in 0..{n - 1}", k)])
            out.append(k)
    return out


@router.get("", summary="The bundled robots")
def list_robots(robots: RobotService = Depends(get_robots)) -> list[dict[str, Any]]:
    out = []
    for name in robots.names:
        s = robots.spec(name)
        out.append({"name": s.name, "links": s.n_links, "thrusters": s.n_thrusters, "profile": s.hydrodynamics.profile})
    return out


@router.get(
    "/{name}/envelope",
    response_model=EnvelopeOut,
    summary="Flight envelope: highest speed through the water and current held, per direction relative to link 3",
    responses={200: {"content": {"image/png": {}}, "description": "the table (JSON) or, with format=png, the polar plot"}},
)
async def envelope(
    name: str,
    shape: Annotated[str, Query(description="'straight', 'U' or 8 comma-separated joint angles, deg")] = "straight",
    failed: Annotated[list[str], Query(description="failed thrusters, repeated (failed=7&failed=3) or comma-separated")] = [],
    profile: Annotated[Literal["physical", "thesis_eq260"] | None, Query(description="damping profile; default the robot file's")] = None,
    margin: Annotated[float, Query(ge=0.0, lt=1.0, description="share of the thrust limits kept for control")] = 0.1,
    step_deg: Annotated[float, Query(ge=1.0, le=90.0, description="direction step, deg (must divide 360)")] = 10.0,
    format: Annotated[Literal["json", "png"], Query(description="json: the table; png: the polar plot")] = "json",
    robots: RobotService = Depends(get_robots),
):
    try:
        spec = robots.spec(name)
    except UnknownRobotError as exc:
        raise api_error(404, str(exc), [("path.name", "unknown robot", name)]) from None
    try:
        sh = parse_shape(shape, spec.n_joints)
    except ValueError as exc:
        raise api_error(422, str(exc), [("query.shape", str(exc), shape)]) from None
    if abs(360.0 / step_deg - round(360.0 / step_deg)) > 1e-9:
        raise api_error(422, f"step_deg: {step_deg:g} does not divide 360", [("query.step_deg", "must divide 360", step_deg)])
    dead = _failed(failed, spec.n_thrusters)
    try:
        if format == "png":
            png = await run_in_threadpool(robots.envelope_png, name, sh, dead, profile, margin, step_deg)
            return Response(png, media_type="image/png")
        res = await run_in_threadpool(robots.envelope, name, sh, dead, profile, margin, step_deg)
    except SeasnakeError as exc:  # joint angles beyond the limits
        raise api_error(422, f"shape: {exc}", [("query.shape", str(exc), shape)]) from None
    return {**res.envelope.as_dict(), "compute_time_s": res.compute_time_s, "cached": res.cached}
