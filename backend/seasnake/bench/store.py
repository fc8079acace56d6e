"""Store figures: the cost of the calls a run makes often."""

from __future__ import annotations

import statistics
import tempfile
import time

from seasnake.mission.spec import parse_mission
from seasnake.mission.store import Store


def bench(repeats: int = 200) -> dict[str, float]:
    """Cost of the calls a run makes often: a progress update (the runner, 1-10 Hz) and a
    listing of 100 runs (the dashboard). Median over ``repeats``, in a temporary store."""
    with tempfile.TemporaryDirectory() as d, Store(d) as s:
        m = s.add_mission(parse_mission({"version": 1, "segments": [{"type": "joystick", "duration_s": 1.0}]}))
        runs = [s.create_run(m["id"])["id"] for _ in range(100)]
        s.start_run(runs[0])
        up, ls = [], []
        for i in range(repeats):
            t0 = time.perf_counter()
            s.update_progress(runs[0], i / repeats, float(i), 1.0)
            up.append(time.perf_counter() - t0)
        for _ in range(max(repeats // 20, 5)):
            t0 = time.perf_counter()
            s.list_runs()
            ls.append(time.perf_counter() - t0)
    return {
        "store_update_progress_median_us": statistics.median(up) * 1e6,
        "store_list_100_runs_median_ms": statistics.median(ls) * 1e3,
    }
