"""Viewer figures: display preparation of a large terrain."""

from __future__ import annotations

import time

import numpy as np

from seasnake.server import scene as S


def bench() -> dict[str, float]:
    """Display preparation of a 1M-triangle wall (decimation to 200k faces, shading, GLB),
    median of 3, ms."""
    from seasnake.world.collision import rough_wall

    mesh = rough_wall(1_000_000)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        dm = S.decimate(mesh.vertices, mesh.faces, 200_000)
        S.glb_bytes(dm.vertices, dm.faces, S.shaded_colors(dm.vertices, dm.faces, S.depth_colors(dm.vertices)), unlit=True)
        times.append(time.perf_counter() - t0)
    return {"viewer_display_prep_1m_faces_median_ms": 1e3 * float(np.median(times))}
