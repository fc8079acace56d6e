"""/api/runs: start a run of a mission (queued for the worker), list, status with progress,
cancel, summary, the run's files (recording.npz, recording.csv, recording.mcap, summary.json,
PNG plots) and the recording as decimated JSON columns for playback."""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict

from seasnake.mission.recording import Recording
from seasnake.mission.resolve import StoreResolver
from seasnake.mission.status import RunStatus
from seasnake.mission.store import Store
from seasnake.server.routers.deps import api_error, get_store, get_worker, notify_viewer
from seasnake.server.worker import RunWorker

router = APIRouter(prefix="/api/runs", tags=["runs"])

PLAYBACK_COLUMNS = ("t", "p_n", "quat_nb", "q_joints", "thrust", "cross_track", "standoff_error", "coverage", "clearance")
"""Columns of the playback JSON unless ``columns`` asks for others."""

MEDIA_TYPES = {".npz": "application/octet-stream", ".csv": "text/csv", ".mcap": "application/octet-stream",
               ".json": "application/json", ".png": "image/png", ".geojson": "application/geo+json",
               ".plan": "application/json"}


class RunStart(BaseModel):
    model_config = ConfigDict(extra="forbid")
    mission_id: str


class RunOut(BaseModel):
    model_config = ConfigDict(extra="allow")
    id: str
    mission_id: str | None
    mission_name: str
    terrain: str | None
    status: RunStatus
    progress: float
    sim_time_s: float | None
    eta_s: float | None
    error: str | None
    last_good_time_s: float | None
    summary: dict[str, Any] | None
    cancel_requested: bool
    created_at: str
    started_at: str | None
    finished_at: str | None


def run_out(r: dict, *, files: list[str] | None = None, spec: bool = False) -> dict:
    out = {k: v for k, v in r.items() if k != "spec"}
    if spec:
        out["spec"] = r["spec"].model_dump(mode="json")
    if files is not None:
        out["files"] = files
    return out


@router.post("", response_model=RunOut, status_code=202, summary="Start a run of a mission (queued)")
def start_run(body: RunStart, store: Store = Depends(get_store), worker: RunWorker = Depends(get_worker)):
    # 404 for a missing mission; 422 naming terrain / robot for one that names no stored terrain
    # or bundled robot (a mission kept before such references were refused)
    StoreResolver(store).check(store.get_mission(body.mission_id)["spec"])
    r = store.create_run(body.mission_id)
    worker.submit(r["id"])
    return run_out(store.get_run(r["id"]))


@router.get("", response_model=list[RunOut], summary="List runs (oldest first), optionally of one mission")
def list_runs(mission_id: str | None = None, store: Store = Depends(get_store)):
    return [run_out(r) for r in store.list_runs(mission_id)]


@router.get("/{run_id}", response_model=RunOut, summary="A run: status, progress (0..1), sim time, ETA, files")
def get_run(run_id: str, store: Store = Depends(get_store)):
    return run_out(store.get_run(run_id), files=store.run_files(run_id), spec=True)


@router.post("/{run_id}/cancel", response_model=RunOut, summary="Cancel a queued or running run")
def cancel_run(run_id: str, store: Store = Depends(get_store), worker: RunWorker = Depends(get_worker)):
    worker.cancel(run_id)
    return run_out(store.get_run(run_id))


@router.delete("/{run_id}", status_code=204, summary="Delete a finished run and its files")
def delete_run(run_id: str, request: Request, store: Store = Depends(get_store)):
    store.delete_run(run_id)
    notify_viewer(request)


@router.get("/{run_id}/summary", summary="The run's summary figures (null until it finished)")
def run_summary(run_id: str, store: Store = Depends(get_store)):
    r = store.get_run(run_id)
    return {"run_id": r["id"], "status": r["status"], "error": r["error"],
            "last_good_time_s": r["last_good_time_s"], "summary": r["summary"]}


@router.get("/{run_id}/files", summary="Names of the run's files")
def run_files(run_id: str, store: Store = Depends(get_store)):
    return store.run_files(run_id)


@router.get("/{run_id}/files/{name}", summary="Download one of the run's files")
def run_file(run_id: str, name: str, store: Store = Depends(get_store)):
    p = store.run_file(run_id, name)
    return FileResponse(p, filename=p.name, media_type=MEDIA_TYPES.get(p.suffix.lower(), "application/octet-stream"))


# -- playback --------------------------------------------------------------------------------

_cache: OrderedDict[tuple, Recording] = OrderedDict()
_cache_lock = threading.Lock()
_CACHE_SIZE = 4


def load_recording(path: Path) -> Recording:
    """Recording.load_npz, cached by (path, mtime, size) for the last few runs."""
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    with _cache_lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    rec = Recording.load_npz(path)
    with _cache_lock:
        _cache[key] = rec
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return rec


def _column_json(a: np.ndarray) -> list:
    """Rows as lists, NaN/inf as null (JSON has none), 6 significant digits are plenty."""
    a = np.asarray(a, dtype=float)
    obj = np.round(a, 6).astype(object)
    obj[~np.isfinite(a)] = None
    return obj.tolist()


def playback(rec: Recording, columns: tuple[str, ...], max_points: int) -> dict:
    """Decimated columns: every k-th row (k = ceil(n / max_points)) and always the last one."""
    n = len(rec)
    stride = max(1, math.ceil(n / max_points))
    idx = np.arange(0, n, stride)
    if n and idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    by_name = {c.name: c for c in rec.columns}
    missing = [c for c in columns if c not in by_name]
    if missing:
        raise api_error(400, f"columns {missing} are not in the recording; it has {list(by_name)}",
                        [("columns", "unknown column", m) for m in missing])
    return {
        "rows": int(n),
        "returned": int(len(idx)),
        "stride": int(stride),
        "columns": {c: {"unit": by_name[c].unit, "description": by_name[c].description,
                        "components": list(by_name[c].components)} for c in columns},
        "data": {c: _column_json(rec[c][idx]) for c in columns},
        "events": [e.as_dict() for e in rec.events],
        "meta": {k: v for k, v in rec.meta.items() if isinstance(v, (str, int, float, bool, type(None)))},
    }


@router.get("/{run_id}/recording", summary="The recording as JSON columns for playback (decimated)")
def run_recording(
    run_id: str,
    max_points: int = Query(2000, ge=2, le=200_000, description="at most this many rows (plus the last)"),
    columns: str | None = Query(None, description=f"comma-separated column names; default {','.join(PLAYBACK_COLUMNS)}"),
    store: Store = Depends(get_store),
):
    r = store.get_run(run_id)
    if "recording.npz" not in store.run_files(run_id):
        raise api_error(409 if r["status"].active else 404,
                        f"run {run_id} is {r['status']} and has no recording"
                        + (" yet (it is written when the run ends)" if r["status"].active else ""),
                        [("recording.npz", "missing", r["status"])])
    cols = PLAYBACK_COLUMNS if columns is None else tuple(c.strip() for c in columns.split(",") if c.strip())
    rec = load_recording(store.run_file(run_id, "recording.npz"))
    return {"run_id": run_id, "status": r["status"], **playback(rec, cols, max_points)}
