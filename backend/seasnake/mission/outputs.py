"""The files of a run, written the same way by ``seasnake run`` and by the server's worker:
recording.npz (columnar, every column with its unit), recording.csv, events.csv,
recording.mcap (Foxglove), summary.json, coverage.npz (per-face seen fraction, for the heat
map), PNG plots, and, when the mission has a geodetic origin and a waypoint path,
waypoints.geojson and waypoints.plan (QGroundControl). Every file goes through
``write_atomic``: a reader never sees half a file."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Callable

import numpy as np

from seasnake.mission.recording import plain_json, write_atomic


def summary_json(summary: dict, meta: dict | None = None) -> bytes:
    """summary.json: the summary plus the run facts; NaN/inf become null (valid JSON)."""
    doc = dict(summary)
    if meta is not None:
        doc["run"] = {k: meta[k] for k in ("mission", "seed", "status", "reason", "last_good_time_s", "terrain", "failed_thrusters") if k in meta}
    return json.dumps(plain_json(doc), indent=2, allow_nan=False).encode()


def write_run_outputs(
    result,
    out_dir: str | Path,
    *,
    robot,
    terrain_mesh=None,
    spec=None,
    plots: bool = True,
    mcap: bool = True,
    progress: Callable[[str], None] | None = None,
) -> list[Path]:
    """Write every output of a ``RunResult`` into ``out_dir``; returns the paths written."""
    from seasnake.mission.exports import write_csv, write_events_csv, write_mcap

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rec = result.recording
    say = progress or (lambda m: None)
    paths = [rec.save_npz(out / "recording.npz")]
    paths.append(write_atomic(out / "summary.json", summary_json(result.summary, rec.meta)))
    say("csv")
    paths.append(write_csv(rec, out / "recording.csv"))
    paths.append(write_events_csv(rec, out / "events.csv"))
    if result.face_seen is not None:
        buf = io.BytesIO()
        np.savez_compressed(buf, face_seen=np.asarray(result.face_seen, float))
        paths.append(write_atomic(out / "coverage.npz", buf.getvalue()))
    if mcap and len(rec):
        say("mcap")
        paths.append(write_mcap(rec, out / "recording.mcap", robot=robot, terrain_mesh=terrain_mesh))
    if plots and len(rec):
        from seasnake.mission.plots import write_plots

        say("plots")
        paths += write_plots(rec, out, terrain_mesh=terrain_mesh)
    if spec is not None and spec.geodetic_origin is not None:
        from seasnake.mission.geo import waypoints_to_geojson, waypoints_to_qgc_plan

        path = next((p for p in rec.meta.get("paths_ned", []) if p is not None and len(p) >= 2), None)
        if path is not None:
            P = np.asarray(path, float)
            paths.append(write_atomic(out / "waypoints.geojson", json.dumps(waypoints_to_geojson(P, spec.geodetic_origin, name=spec.name), indent=2).encode()))
            paths.append(write_atomic(out / "waypoints.plan", json.dumps(waypoints_to_qgc_plan(P, spec.geodetic_origin), indent=2).encode()))
    return paths
