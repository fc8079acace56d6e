"""Bounds a mission must keep (issue 11): what one run may ask of the machine.

Checked when a mission is read (``mission.spec``, for the CLI and the API alike, the field
named in the error), again when it is planned against its terrain (``runner.plan_mission``:
the planned durations of the patterns whose size only the terrain gives, a wall's height or
a pipe's length), and listed in the mission's JSON Schema (``le``, ``max_length`` and the
descriptions). ``seasnake serve`` also runs every simulation in a child process with an
address-space limit (``server.worker``), so a run that needs more memory than these bounds
allow for ends as ``failed`` with the reason instead of taking the host down.

Simulated time. Each segment's duration is estimated from the spec alone (``segment_time_s``):
a joystick segment's ``duration_s``; a waypoint leg's length over its speed (the planner's
nominal time); a lawnmower's line length over its speed, the line length being the polygon's
area over the line spacing (footprint width x (1 - overlap) at the altitude, as
``guidance.patterns.lawnmower_seabed`` spaces them); a wall mapping's ``width_m`` over its
speed (one line: a lower bound, the wall's height comes from the terrain); 0 for a transit or a
pipeline (known once planned). A segment may last MAX_SEGMENT_DURATION_S, the mission
MAX_MISSION_DURATION_S in all.

Memory of a run (``run_memory_bytes``): rows x columns x 8 bytes of what a run holds at once:
the segment loops keep a row of ``control_row_floats`` (80 for the EELY500: time, q, nu,
commanded velocity and wrench, commanded and produced thrust, allocation error, joint torques)
per 0.02 s control step until the Recording is assembled, and the Recording a row of
``RECORDING_ROW_FLOATS`` (72) every record period (0.2 s): 34.9 kB per simulated second,
1.5 GB for a mission of MAX_MISSION_DURATION_S. A mission whose estimate passes
MAX_RUN_MEMORY_BYTES is refused (it binds before the time limit only for a robot with many more
links or thrusters, or a finer record period than the runner's default).

Pure numbers: this module imports nothing of seasnake (the spec, the runner and the worker
import it).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

MAX_COORDINATE_M = 10_000.0
"""Largest |north|, |east| or |down| of a position or a polygon corner, m (terrain frame)."""
MAX_LENGTH_M = 10_000.0
"""Largest distance parameter (stand-off, margins, lookahead, acceptance radius, height), m."""
MAX_SEGMENT_DURATION_S = 6 * 3600.0
"""Longest segment (and joystick command end, joint change time), s: 6 h."""
MAX_MISSION_DURATION_S = 12 * 3600.0
"""Longest mission, the segments' estimated (and, once planned, planned) durations summed, s: 12 h."""
MAX_PLANNING_TIME_S = 300.0
"""Largest OMPL planning budget of a transit, s."""
MAX_SEGMENTS = 100
MAX_WAYPOINTS = 1_000
"""Waypoints of one waypoints segment."""
MAX_POLYGON_VERTICES = 100
"""Corners of a lawnmower polygon."""
MAX_SCHEDULE_ENTRIES = 1_000
"""Commands of one joystick schedule; changes of the mission's joint schedule."""
MAX_SURVEY_AREA_M2 = 1.0e6
"""Area of a lawnmower polygon, m^2 (1 km^2): a first, cheap check; the time limit binds
before it in practice (at 4 m altitude, no overlap and 1 m/s, 0.12 km^2 of lines fill 6 h)."""
MAX_WALL_WIDTH_M = 1_000.0
"""``width_m`` of a wall mapping region, m."""
MAX_NAME_LENGTH = 200
MAX_REFERENCE_LENGTH = 256
"""Characters of a mission's ``terrain`` or ``robot`` reference."""
MAX_RUN_MEMORY_BYTES = 2 * 2**30
"""Cap of ``run_memory_bytes`` for one mission, bytes (2 GiB)."""

CONTROL_DT_S = 0.02
"""Control period of the segment loops (``physics.simulator.DEFAULT_CONTROL_DT_S``), s."""
RECORD_PERIOD_S = 0.2
"""Row spacing of the Recording (``runner.RunnerSettings.record_period_s``), s."""
RECORDING_ROW_FLOATS = 72
"""Floats per Recording row: the widths of ``recording.COLUMNS`` summed."""
CONTROL_ROW_FLOATS = 80
"""Floats per control step the loops keep for the EELY500 (``control_row_floats``)."""
CAMERA_HFOV_DEG = 70.0
"""Horizontal field of view of the head camera (``world.coverage.CameraModel``), deg: the
footprint width across a lawnmower's lines."""


def control_row_floats(nq: int, nv: int, n_thrusters: int, n_joints: int) -> int:
    """Floats per control step of a segment loop: t, q (nq), zeta (nv), nu_cmd (6), tau_c (6),
    thrust_cmd and thrust (2 r), alloc_error (6), joint_torque (n_joints)."""
    return 1 + nq + nv + 6 + 6 + 2 * n_thrusters + 6 + n_joints


def run_memory_bytes(
    duration_s: float,
    *,
    control_floats: int = CONTROL_ROW_FLOATS,
    control_dt_s: float = CONTROL_DT_S,
    record_period_s: float = RECORD_PERIOD_S,
    n_segments: int = 1,
) -> int:
    """Bytes a run of ``duration_s`` simulated seconds holds at once (module doc): control-rate
    rows x control_floats x 8 + Recording rows x RECORDING_ROW_FLOATS x 8, each segment adding
    its first row."""
    d = max(0.0, float(duration_s))
    steps = math.ceil(d / control_dt_s) + n_segments
    rows = math.ceil(d / record_period_s) + n_segments
    return 8 * (steps * control_floats + rows * RECORDING_ROW_FLOATS)


def polygon_area_m2(points: Sequence[Sequence[float]]) -> float:
    """Area of a simple polygon (shoelace formula), m^2."""
    n = len(points)
    s = 0.0
    for i in range(n):
        (x0, y0), (x1, y1) = points[i][:2], points[(i + 1) % n][:2]
        s += x0 * y1 - x1 * y0
    return abs(0.5 * s)


def lawnmower_line_length_m(area_m2: float, altitude_m: float, overlap: float) -> float:
    """Line length of a lawnmower over ``area_m2``: area / spacing, spacing = footprint width
    (2 h tan(hfov/2) at altitude h) x (1 - overlap), m."""
    spacing = 2.0 * altitude_m * math.tan(math.radians(CAMERA_HFOV_DEG) / 2.0) * (1.0 - overlap)
    return area_m2 / spacing if spacing > 0.0 else math.inf


def segment_time_s(seg: Any) -> tuple[float, str]:
    """(estimated simulated time, s; the field that sets it) of a mission segment (module doc)."""
    kind = seg.type
    if kind == "joystick":
        return float(seg.duration_s), "duration_s"
    if kind == "waypoints":
        P = seg.points_ned_m
        return sum(math.dist(P[i], P[i - 1]) for i in range(1, len(P))) / seg.speed_m_s, "points_ned_m"
    if kind == "lawnmower":
        L = lawnmower_line_length_m(polygon_area_m2(seg.polygon_ne_m), seg.altitude_m, seg.overlap)
        return L / seg.speed_m_s, "polygon_ne_m"
    if kind == "wall_mapping":
        return seg.width_m / seg.speed_m_s, "width_m"
    return 0.0, "type"


def fmt_duration(t_s: float) -> str:
    """``'43200 s (12.0 h)'``; huge values in exponent form."""
    if not math.isfinite(t_s) or t_s >= 1e9:
        return f"{t_s:.3g} s"
    return f"{t_s:.0f} s ({t_s / 3600:.1f} h)"


def check_segment_time(seg: Any) -> Any:
    """``seg`` unchanged, or ValueError naming the field when its estimated time passes
    MAX_SEGMENT_DURATION_S (a segment model's validator)."""
    t, field = segment_time_s(seg)
    if t > MAX_SEGMENT_DURATION_S:
        raise ValueError(f"{field}: the {seg.type} segment would take about {fmt_duration(t)} of simulated "
                         f"time, over the limit of {fmt_duration(MAX_SEGMENT_DURATION_S)} per segment")
    return seg


def check_segments(segments: Sequence[Any]) -> Sequence[Any]:
    """``segments`` unchanged, or ValueError naming the segment and its field where the
    estimated time summed passes MAX_MISSION_DURATION_S, or when the memory estimate passes
    MAX_RUN_MEMORY_BYTES (module doc)."""
    total = 0.0
    for k, seg in enumerate(segments):
        t, field = segment_time_s(seg)
        total += t
        if total > MAX_MISSION_DURATION_S:
            raise ValueError(f"segments.{k}.{field}: the mission would take about {fmt_duration(total)} of simulated "
                             f"time up to this segment, over the limit of {fmt_duration(MAX_MISSION_DURATION_S)} "
                             "per mission")
    mem = run_memory_bytes(total, n_segments=len(segments))
    if mem > MAX_RUN_MEMORY_BYTES:
        raise ValueError(f"a run of about {fmt_duration(total)} would hold about {mem / 2**30:.2f} GiB "
                         f"(control-rate rows and the recording), over the cap of {MAX_RUN_MEMORY_BYTES / 2**30:.0f} GiB")
    return segments
