"""Mission figures: whole missions through the runner, as real-time factors."""

from __future__ import annotations

import statistics

from seasnake.mission.runner import run_mission
from seasnake.mission.spec import load_mission, parse_mission
from seasnake.mission.world import resolve_terrain
from seasnake.paths import MISSIONS_DIR, REPO_DIR
from seasnake.robot import build_model, eely500


def bench(repeats: int = 3) -> dict[str, float]:
    """Whole-mission speed through the runner (planning, simulation, monitoring, recording):
    a 112 s thesis joystick case, and a 25 m waypoint leg over the pipeline terrain with the
    clearance monitored every 0.5 s, and the bundled inspection missions as ``seasnake run``
    flies them (demo wall mapping, pipeline inspection, seabed lawnmower: same sampling rates).
    Medians over ``repeats``; real-time factor = simulated time / wall time."""
    robot = build_model(eely500())
    joy = load_mission(MISSIONS_DIR / "thesis_straight_surge.yaml")
    wp = parse_mission({
        "version": 1, "terrain": "terrain/pipeline.ply", "start": {"position_ned_m": [-20.0, -5.0, 16.0]},
        "segments": [{"type": "waypoints", "points_ned_m": [[-20, -5, 16], [5, -5, 16]], "speed_m_s": 0.5}],
    })
    world = resolve_terrain(wp, REPO_DIR)
    cases = [("joystick", joy, None), ("waypoints_terrain", wp, world)]
    for key, name in (("demo_wall", "demo_wall_mapping"), ("pipeline", "pipeline_inspection"), ("lawnmower", "seabed_lawnmower")):
        spec = load_mission(MISSIONS_DIR / f"{name}.yaml")
        cases.append((key, spec, resolve_terrain(spec, REPO_DIR)))
    out = {}
    for key, spec, w in cases:
        rtf = []
        for _ in range(repeats):
            res = run_mission(spec, robot=robot, world=w)
            rtf.append(res.summary["real_time_factor"])
        out[f"mission_{key}_real_time_factor"] = statistics.median(rtf)
    return out
