"""/api/terrains: upload (multipart, validated by the world's terrain loader), list, get with
stats, download, delete. A failed upload leaves neither a file nor a row (the store writes
only after the mesh passed)."""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, Depends, File, Form, Request, UploadFile
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict

from seasnake.mission.store import UP_CONVENTIONS, Store, TooLargeError
from seasnake.server.routers.deps import Settings, api_error, get_settings, get_store, notify_viewer

router = APIRouter(prefix="/api/terrains", tags=["terrains"])


class TerrainOut(BaseModel):
    model_config = ConfigDict(extra="allow")
    id: str
    name: str
    filename: str
    format: str
    up: str
    scale: float
    kind: str
    has_sidecar: bool
    stats: dict[str, Any]
    size_bytes: int
    created_at: str


def _read_capped(f: UploadFile, cap: int, what: str) -> bytes:
    """The upload's bytes, refused past ``cap`` (the body limit middleware stops most of these
    before they are read; this covers a multipart body whose file part alone is over)."""
    data = f.file.read(cap + 1)
    if len(data) > cap:
        raise TooLargeError(f"{what} {f.filename!r}: more than {cap} bytes ({cap / 2**20:.1f} MiB), the upload cap")
    return data


@router.get("", response_model=list[TerrainOut], summary="List terrains (oldest first)")
def list_terrains(store: Store = Depends(get_store)):
    return store.list_terrains()


@router.post("", response_model=TerrainOut, status_code=201, summary="Upload a terrain mesh (STL, PLY, OBJ, GLB)")
def upload_terrain(
    request: Request,
    file: Annotated[UploadFile, File(description="the mesh file (STL binary/ASCII, PLY, OBJ or GLB)")],
    up: Annotated[str, Form(description=f"axis convention of the file: one of {list(UP_CONVENTIONS)}")] = "z_up",
    scale: Annotated[float, Form(description="file units to metres (e.g. 0.001 for mm)")] = 1.0,
    name: Annotated[str | None, Form(description="display name (default: the file name)")] = None,
    sidecar: Annotated[UploadFile | None, File(description="optional JSON facts of a generated terrain (NED)")] = None,
    store: Store = Depends(get_store),
    settings: Settings = Depends(get_settings),
):
    if up not in UP_CONVENTIONS:
        raise api_error(400, f"up must be one of {list(UP_CONVENTIONS)}, got {up!r}",
                        [("up", f"must be one of {list(UP_CONVENTIONS)}", up)])
    filename = file.filename or "terrain"
    data = _read_capped(file, settings.max_upload_bytes, "terrain")
    side = None
    if sidecar is not None and sidecar.filename:
        raw = _read_capped(sidecar, 4 * 2**20, "sidecar")
        try:
            side = json.loads(raw)
        except (ValueError, RecursionError) as exc:  # not JSON, not UTF-8, too deep, a huge integer
            raise api_error(400, f"sidecar {sidecar.filename!r}: not valid JSON: {exc}",
                            [("sidecar", "not valid JSON", sidecar.filename)]) from None
    t = store.add_terrain(data, filename, name=name or None, up=up, scale=scale,
                          max_bytes=settings.max_upload_bytes, sidecar=side)
    notify_viewer(request)
    return t


@router.get("/{terrain_id}", response_model=TerrainOut, summary="A terrain with its stats")
def get_terrain(terrain_id: str, store: Store = Depends(get_store)):
    return store.get_terrain(terrain_id)


@router.get("/{terrain_id}/file", summary="Download the stored mesh file (the uploaded bytes)")
def terrain_file(terrain_id: str, store: Store = Depends(get_store)):
    p = store.terrain_file(terrain_id)
    return FileResponse(p, filename=p.name, media_type="application/octet-stream")


@router.get("/{terrain_id}/sidecar", summary="The sidecar facts (wall face, pipe centreline) or null")
def terrain_sidecar(terrain_id: str, store: Store = Depends(get_store)):
    return store.terrain_sidecar(terrain_id)


@router.delete("/{terrain_id}", status_code=204, summary="Delete a terrain (refused while a mission uses it)")
def delete_terrain(terrain_id: str, request: Request, store: Store = Depends(get_store)):
    store.delete_terrain(terrain_id)
    notify_viewer(request)
