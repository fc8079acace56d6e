"""The 3D viewer's backend (``viewer.ViewerBackend``) over the Store and the RunWorker: the
viewer reads terrains and recordings and saves missions and starts runs through the same
store and validation as the REST API, never through files of its own."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from seasnake.mission.resolve import StoreResolver
from seasnake.mission.spec import parse_mission
from seasnake.mission.status import RunStatus
from seasnake.mission.store import Store
from seasnake.server.routers.runs import load_recording
from seasnake.server.viewer import Playback, RunProgress
from seasnake.server.worker import RunWorker


class StoreBackend:
    """``ViewerBackend`` for ``Viewer``: terrains, runs and missions of ``store``; runs are
    queued on ``worker``. ``upload_up``/``upload_scale``: the axis convention and scale given
    to meshes uploaded in the viewer (its upload control has no fields for them; the
    dashboard's form has)."""

    def __init__(self, store: Store, worker: RunWorker, *, upload_up: str = "z_up", upload_scale: float = 1.0,
                 max_upload_bytes: int | None = None):
        self.store = store
        self.worker = worker
        self.upload_up = upload_up
        self.upload_scale = upload_scale
        self.max_upload_bytes = max_upload_bytes

    def list_terrains(self) -> list[tuple[str, str]]:
        return [(t["id"], f"{t['name']} ({t['stats']['triangles']} triangles)") for t in self.store.list_terrains()]

    def terrain_mesh(self, terrain_id: str):
        return self.store.load_terrain(terrain_id).mesh

    def upload_terrain(self, filename: str, content: bytes) -> str:
        kw = {} if self.max_upload_bytes is None else {"max_bytes": self.max_upload_bytes}
        return self.store.add_terrain(content, filename, up=self.upload_up, scale=self.upload_scale, **kw)["id"]

    def list_runs(self) -> list[tuple[str, str]]:
        out = []
        for r in self.store.list_runs():
            if r["status"].active or "recording.npz" not in self.store.run_files(r["id"]):
                continue
            out.append((r["id"], f"{r['mission_name']} - {r['status']} ({r['id']})"))
        return out

    def run_playback(self, run_id: str) -> Playback:
        run = self.store.get_run(run_id)
        rec = load_recording(self.store.run_file(run_id, "recording.npz"))
        tid = run["terrain"] if run["terrain"] is not None and self.store.has_terrain(run["terrain"]) else None
        paths = [np.asarray(p, float) for p in rec.meta.get("paths_ned", []) or [] if p is not None and len(p) >= 2]
        path = np.concatenate(paths) if paths else None
        coverage = None
        if tid is not None and "coverage.npz" in self.store.run_files(run_id):
            with np.load(io.BytesIO(Path(self.store.run_file(run_id, "coverage.npz")).read_bytes())) as z:
                coverage = np.asarray(z["face_seen"], float)
            if len(coverage) != self.store.get_terrain(tid)["stats"]["triangles"]:
                coverage = None  # not this mesh's faces (cannot happen unless a file was replaced)
        return Playback(recording=rec, terrain_id=tid, path_ned=path, coverage_faces=coverage,
                        summary=run["summary"] or dict(rec.summary), label=f"{run['mission_name']} ({run_id})")

    def save_mission(self, doc: dict) -> str:
        spec = StoreResolver(self.store).check(parse_mission(doc, "mission drawn in the viewer"))  # as the API does
        return self.store.add_mission(spec)["id"]

    def start_run(self, mission_id: str) -> str:
        run = self.store.create_run(mission_id)
        self.worker.submit(run["id"])
        return run["id"]

    def run_status(self, run_id: str) -> RunProgress:
        r = self.store.get_run(run_id)
        if r["error"]:
            msg = f"{r['status']}: {r['error']}"
        elif r["status"] == RunStatus.RUNNING:
            msg = f"t = {r['sim_time_s'] or 0.0:.1f} s" + (f", about {r['eta_s']:.0f} s left" if r["eta_s"] is not None else "")
        else:
            msg = str(r["status"])
        return RunProgress(r["status"], float(r["progress"]), msg)
