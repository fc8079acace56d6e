"""/api/missions: create (a JSON mission document, ``{"text": "<YAML or JSON>"}``, or a YAML
body with content-type text/yaml or application/x-yaml), validate without saving, list, get,
update (PUT, same bodies), delete; the JSON Schema of the mission file. A bad mission is a 400
whose problems name the field path and the bad value; the store is left untouched."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel

from seasnake.mission.resolve import StoreResolver
from seasnake.mission.spec import (MissionError, MissionSpec, cut, dump_mission, json_schema, load_json, load_mission,
                                   parse_mission)
from seasnake.mission.store import Store
from seasnake.server.routers.deps import Settings, api_error, get_settings, get_store

router = APIRouter(prefix="/api/missions", tags=["missions"])

YAML_TYPES = ("text/yaml", "application/x-yaml", "application/yaml", "text/x-yaml", "text/plain")

_BODY = {
    "requestBody": {
        "required": True,
        "description": "a mission document (JSON, see GET /api/missions/schema), {\"text\": \"<YAML or JSON>\"}, "
        "or the YAML text itself",
        "content": {
            "application/json": {"schema": {"type": "object"}},
            "text/yaml": {"schema": {"type": "string"}},
            "application/x-yaml": {"schema": {"type": "string"}},
        },
    }
}


class MissionOut(BaseModel):
    id: str
    name: str
    terrain: str | None
    spec: dict[str, Any]
    yaml: str
    created_at: str
    updated_at: str


class ValidationOut(BaseModel):
    valid: bool
    spec: dict[str, Any]
    yaml: str


def mission_out(m: dict) -> dict:
    spec: MissionSpec = m["spec"]
    return {**m, "spec": spec.model_dump(mode="json"), "yaml": dump_mission(spec)}


def parse_body(ctype: str, body: bytes) -> MissionSpec:
    """The MissionSpec of a request body of content type ``ctype`` (see the module doc), read
    with the mission reader's limits (``mission.spec``: node budget with YAML aliases counted as
    expanded, nesting depth, integer size); MissionError names the field or the problem. CPU
    work: called in the threadpool, never on the event loop."""
    if ctype in ("application/json", ""):
        if not body.strip():
            raise MissionError("<body>", [("<body>", "empty: send a mission document", None)])
        data = load_json(body, "<body>")
        if isinstance(data, dict) and set(data) == {"text"}:
            if not isinstance(data["text"], str):
                raise MissionError("<body>", [("text", "must be a string (YAML or JSON)", type(data["text"]).__name__)])
            return load_mission(data["text"], text=True)
        return parse_mission(data, "<body>")
    if ctype in YAML_TYPES:
        try:
            text = body.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MissionError("<body>", [("<text>", f"not UTF-8 text: {exc.reason} at byte {exc.start}", None)]) from None
        if not text.strip():
            raise MissionError("<body>", [("<body>", "empty: send a mission document", None)])
        return load_mission(text, text=True)
    raise unsupported(ctype)


def unsupported(ctype: str):
    return api_error(415, f"content-type {cut(ctype, 100)!r}: send application/json or text/yaml",
                     [("content-type", "unsupported", ctype)])


async def spec_from_request(request: Request, cap: int) -> MissionSpec:
    """The MissionSpec of a request body: read on the event loop (the app's BodyLimit answers
    413 as soon as a body streams past ``cap``), parsed and validated in the threadpool, so a
    bad body never holds up other requests."""
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype not in ("application/json", "") and ctype not in YAML_TYPES:
        raise unsupported(ctype)  # before the body is read
    body = await request.body()
    if len(body) > cap:
        raise api_error(413, f"mission body: {len(body)} bytes is over the cap of {cap} bytes",
                        [("body", "over the mission cap", len(body))])
    return await run_in_threadpool(parse_body, ctype, body)


def _validated(spec: MissionSpec) -> dict:
    return {"valid": True, "spec": spec.model_dump(mode="json"), "yaml": dump_mission(spec)}


@router.get("", response_model=list[MissionOut], summary="List missions (oldest first)")
def list_missions(store: Store = Depends(get_store)):
    return [mission_out(m) for m in store.list_missions()]


@router.get("/schema", summary="JSON Schema of the mission file (version 1)")
def schema():
    return json_schema()


@router.post("", response_model=MissionOut, status_code=201, openapi_extra=_BODY, summary="Create a mission")
async def create_mission(request: Request, store: Store = Depends(get_store), settings: Settings = Depends(get_settings)):
    spec = await spec_from_request(request, settings.max_mission_bytes)
    spec = await run_in_threadpool(StoreResolver(store).check, spec)  # 422 naming terrain / robot
    return await run_in_threadpool(lambda: mission_out(store.add_mission(spec)))


@router.post("/validate", response_model=ValidationOut, openapi_extra=_BODY,
             summary="Validate a mission without saving it (400 with the problems if invalid)")
async def validate_mission(request: Request, store: Store = Depends(get_store), settings: Settings = Depends(get_settings)):
    spec = await spec_from_request(request, settings.max_mission_bytes)
    spec = await run_in_threadpool(StoreResolver(store).check, spec)
    return await run_in_threadpool(_validated, spec)


@router.get("/{mission_id}", response_model=MissionOut, summary="A mission (spec as JSON and as YAML)")
def get_mission(mission_id: str, store: Store = Depends(get_store)):
    return mission_out(store.get_mission(mission_id))


@router.put("/{mission_id}", response_model=MissionOut, openapi_extra=_BODY, summary="Replace a mission's spec")
async def update_mission(mission_id: str, request: Request, store: Store = Depends(get_store),
                         settings: Settings = Depends(get_settings)):
    await run_in_threadpool(store.get_mission, mission_id)  # 404 before a 400 for a missing mission
    spec = await spec_from_request(request, settings.max_mission_bytes)
    spec = await run_in_threadpool(StoreResolver(store).check, spec)
    return await run_in_threadpool(lambda: mission_out(store.update_mission(mission_id, spec)))


@router.delete("/{mission_id}", status_code=204, summary="Delete a mission (its finished runs stay)")
def delete_mission(mission_id: str, store: Store = Depends(get_store)):
    store.delete_mission(mission_id)
