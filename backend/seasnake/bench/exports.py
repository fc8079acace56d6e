"""Export figures: median wall times of the CSV and MCAP exports of a synthetic recording."""

from __future__ import annotations

import math
import time

import numpy as np

from seasnake.mission.exports import csv_bytes, mcap_bytes
from seasnake.mission.recording import Recording


def synthetic_recording(n: int = 15_000, period_s: float = 0.2) -> Recording:
    """A recording of ``n`` rows filling every column (for benches): the head on a straight
    line, swimming joints, a NaN stretch in the stand-off error."""
    from seasnake.mission.recording import COLUMNS

    rng = np.random.default_rng(0)
    t = np.arange(n) * period_s
    data = {}
    for c in COLUMNS:
        data[c.name] = rng.standard_normal((n, c.width)) if c.components else rng.standard_normal(n)
    data["t"] = t
    data["segment"] = np.floor(t / (t[-1] + period_s) * 3)
    data["p_n"] = np.column_stack([0.5 * t, 0.1 * t, np.full(n, 10.0)])
    yaw = 0.3
    data["quat_nb"] = np.tile([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)], (n, 1))
    data["q_joints"] = 0.3 * np.sin(0.5 * t[:, None] + np.arange(8)[None, :])
    data["standoff_error"][: n // 3] = np.nan
    return Recording(data)


def bench(n: int = 15_000, repeats: int = 3) -> dict[str, float]:
    """Median wall times of the CSV and MCAP exports of a synthetic ``n``-row recording."""
    from seasnake.robot import build_model, eely500

    rec = synthetic_recording(n)
    robot = build_model(eely500())
    out: dict[str, list[float]] = {"csv_export_s": [], "mcap_export_s": []}
    sizes = {}
    for _ in range(repeats):
        t0 = time.perf_counter()
        b = csv_bytes(rec)
        out["csv_export_s"].append(time.perf_counter() - t0)
        sizes["csv_size_mb"] = len(b) / 1e6
        t0 = time.perf_counter()
        b = mcap_bytes(rec, robot=robot)
        out["mcap_export_s"].append(time.perf_counter() - t0)
        sizes["mcap_size_mb"] = len(b) / 1e6
    res = {k: float(np.median(v)) for k, v in out.items()}
    res.update(rows=float(n), flat_columns=float(len(rec.flat())), **sizes)
    return res
