"""Assembling: what was flown (``mission.fly.Flight``) -> the Recording and its summary.

Rows: every ``record_period_s`` of each segment and its last state; monitor samples (clearance,
coverage, stand-off) held from their last sample. Events: segment starts and ends, planning
warnings, the segments' own events, collisions (clearance < 0), thruster saturation episodes,
the battery warning and how the run ended.
"""

from __future__ import annotations

import numpy as np

from seasnake.mission.fly import Flight, FlightContext
from seasnake.mission.plan import MissionPlan
from seasnake.mission.power import battery_warning
from seasnake.mission.recording import COLUMNS, Event, Recording
from seasnake.mission.status import RunStatus
from seasnake.mission.summary import energy_of, summarise
from seasnake.robot.quaternion import head_wxyz


def _hold(t_mon: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Sample-and-hold of monitor samples onto times t (NaN before the first)."""
    if len(t_mon) == 0:
        return np.full(len(t), np.nan)
    k = np.searchsorted(t_mon, t + 1e-9, side="right") - 1
    out = np.where(k >= 0, values[np.clip(k, 0, None)], np.nan)
    return out


def rising_edges(flag: np.ndarray) -> np.ndarray:
    """Indices where the bool series ``flag`` (n,) becomes True (index 0 if it starts True)."""
    f = np.concatenate([[False], np.asarray(flag, bool)]).astype(np.int8)
    return np.flatnonzero(np.diff(f) == 1)


def episodes(t: np.ndarray, flag: np.ndarray, value: np.ndarray, merge_s: float) -> list[tuple[float, float, float]]:
    """[(start, end, max value)] of the runs of True in ``flag`` at times t, runs less than
    ``merge_s`` apart merged into one (a controller riding its limits gives one event, not
    hundreds)."""
    out: list[list[float]] = []
    j = 0
    n = len(flag)
    while j < n:
        if not flag[j]:
            j += 1
            continue
        k = j
        while k + 1 < n and flag[k + 1]:
            k += 1
        peak = float(np.max(value[j : k + 1]))
        if out and t[j] - out[-1][1] < merge_s:
            out[-1][1], out[-1][2] = float(t[k]), max(out[-1][2], peak)
        else:
            out.append([float(t[j]), float(t[k]), peak])
        j = k + 1
    return [tuple(e) for e in out]


def assemble(ctx: FlightContext, plan: MissionPlan, flight: Flight, wall_s: float) -> tuple[Recording, np.ndarray | None]:
    """The Recording (rows every record_period_s and each segment's last state, events, meta,
    summary) of what was flown, and the per-face seen fraction of the targets (F,) (NaN off
    them; None without a target). Computed once, from ``flight`` only."""
    outputs, status, reason = flight.segments, flight.status, flight.reason
    dt = ctx.plant.dt
    every = ctx.settings.record_every(dt)
    cols: dict[str, list] = {c.name: [] for c in COLUMNS}
    events: list[Event] = []
    face_seen = None
    for ps, t0, out in outputs:
        events.append(Event(t0, "segment_start", f"{ps.name} starts", ps.index))
        for k, msg in plan.warnings:
            if k == ps.index:
                events.append(Event(t0, "warning", f"{ps.name}: {msg}", ps.index))
        for kind, msg in out.events:
            events.append(Event(t0, kind, f"{ps.name}: {msg}", ps.index))
        if len(out.t) == 0:
            continue
        idx = ctx.settings.record_rows(len(out.t), dt)
        t = out.t[idx]
        q = out.q[idx]
        cols["t"].append(t0 + t)
        cols["segment"].append(np.full(len(idx), float(ps.index)))
        cols["p_n"].append(q[:, :3])
        cols["quat_nb"].append(head_wxyz(q))
        cols["q_joints"].append(q[:, 7:])
        cols["nu_lin"].append(out.zeta[idx, :3])
        cols["nu_ang"].append(out.zeta[idx, 3:6])
        cols["q_joints_dot"].append(out.zeta[idx, 6:])
        cols["nu_cmd_lin"].append(out.nu_cmd[idx, :3])
        cols["nu_cmd_ang"].append(out.nu_cmd[idx, 3:6])
        cols["thrust_cmd"].append(out.thrust_cmd[idx])
        cols["thrust"].append(out.thrust[idx])
        cols["alloc_error_force"].append(out.alloc_error[idx, :3])
        cols["alloc_error_moment"].append(out.alloc_error[idx, 3:])
        cols["cross_track"].append(out.cross_track[idx])
        cols["vertical_track"].append(out.vertical_track[idx])
        cols["standoff_error"].append(_hold(out.t_mon, out.standoff_error, t))
        cols["clearance"].append(_hold(out.t_mon, out.clearance, t))
        cols["coverage"].append(_hold(out.t_mon, out.coverage, t))
        # events from the series: a collision at the start of each contact, saturation episodes
        for j in rising_edges(out.clearance < 0.0):
            events.append(Event(float(t0 + out.t_mon[j]), "collision",
                                f"{ps.name}: collision with the terrain (clearance {out.clearance[j]:.2f} m)", ps.index))
        tb = ctx.plant.thrusters
        cmd = out.thrust_cmd[idx]
        share = ((cmd >= 0.99 * tb.max_thrust_n) | (cmd <= 0.99 * tb.min_thrust_n))[:, tb.alive].mean(axis=1)
        for a, b, peak in episodes(t, share >= ctx.settings.saturation_share, share, ctx.settings.saturation_merge_s):
            events.append(Event(float(t0 + a), "saturation", f"{ps.name}: up to {peak:.0%} of the live thrusters at their limit for {b - a:.1f} s", ps.index))
        if out.face_seen is not None:
            face_seen = out.face_seen if face_seen is None else np.fmax(face_seen, out.face_seen)
        events.append(Event(float(t0 + out.t[-1]), "segment_end", f"{ps.name} ends", ps.index))
    data = {}
    for c in COLUMNS:
        parts = cols[c.name]
        if parts:
            data[c.name] = np.concatenate(parts).astype(float)
        else:
            data[c.name] = np.zeros((0,) if not c.components else (0, c.width))
    if status != RunStatus.COMPLETED:
        events.append(Event(float(data["t"][-1]) if len(data["t"]) else 0.0, str(status), reason or str(status)))
    budget = energy_of(ctx.robot, data["t"], data["thrust"])
    battery = battery_warning(budget, ctx.robot.spec.power)
    if battery is not None:
        events.append(Event(budget.battery_empty_s, "warning", battery))
    events.sort(key=lambda e: (e.t_s, e.kind != "segment_start"))
    last_good = float(data["t"][-1]) if len(data["t"]) else 0.0
    spec = ctx.spec
    meta = {
        "mission": spec.name, "seed": spec.seed, "status": str(status), "reason": reason, "last_good_time_s": last_good,
        "robot": ctx.robot.spec.name,
        "terrain": ctx.world.label or spec.terrain, "failed_thrusters": list(spec.failed_thrusters),
        "control_period_s": dt, "record_period_s": every * dt,
        "segments": [{"index": ps.index, "type": ps.kind, "name": ps.name, "planned_duration_s": ps.duration_s} for ps in plan.segments],
        "paths_ned": [None if out.path_ned is None else np.asarray(out.path_ned).tolist() for _, _, out in outputs],
    }
    rec = Recording(data, COLUMNS, tuple(events), meta, {})
    summary = summarise(rec, outputs, ctx.robot, spec.name, status, reason, wall_s, budget)
    return Recording(data, COLUMNS, tuple(events), meta, summary), face_seen
