"""The run's figures, from its Recording and what each segment measured: one figure per
quantity (SI units in the key names)."""

from __future__ import annotations

import numpy as np

from seasnake.mission.power import EnergyBudget, energy_budget, power_assumptions
from seasnake.mission.recording import Recording
from seasnake.robot.model import RobotModel


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else None


def _max_abs(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if len(x) else None


def energy_of(robot: RobotModel, t: np.ndarray, thrust: np.ndarray) -> EnergyBudget:
    """The power model of the robot file over the recorded rows t (n,) s, thrust (n, n_thrusters)
    N (seasnake.mission.power)."""
    return energy_budget(t, thrust, robot.spec.power, robot.spec.environment.water_density_kg_m3)


def summarise(
    rec: Recording, outputs, robot: RobotModel, mission_name: str, status: str, reason: str | None, wall_s: float,
    budget: EnergyBudget | None = None,
) -> dict:
    """The run's figures of ``rec`` and the flown segments ``outputs`` ((planned segment, start
    s, FlownSegment), as ``mission.fly.Flight.segments``) (SI units in the key names). Energy (seasnake.mission.power, over the
    recorded rows): energy_J is the ideal actuator-disk (propulsive) energy, a lower bound;
    electrical_energy_J adds the thruster efficiency and the hotel load of the robot file, whose
    figures are listed in power_assumptions. budget: that model's result when already computed."""
    t = rec.t
    p = rec["p_n"]
    dt_rec = np.diff(t) if len(t) > 1 else np.zeros(0)
    thrust = rec["thrust"]
    if budget is None:
        budget = energy_of(robot, t, thrust)
    # trapezoidal integrals over the recorded rows (segment joins included)
    imp = np.abs(thrust).sum(axis=1)
    impulse = float(np.sum(0.5 * (imp[1:] + imp[:-1]) * dt_rec)) if len(t) > 1 else 0.0
    clear = rec["clearance"]
    collisions = sum(1 for e in rec.events if e.kind == "collision")
    segs = []
    for ps, t0, out in outputs:
        s = {"index": ps.index, "type": ps.kind, "duration_s": float(out.t[-1]) if len(out.t) else 0.0}
        s.update(out.figures)
        if np.any(np.isfinite(out.cross_track)):
            s["cross_track_rms_m"], s["cross_track_max_m"] = _rms(out.cross_track), _max_abs(out.cross_track)
        if len(out.clearance):
            s["min_clearance_m"] = float(np.nanmin(out.clearance))
        segs.append(s)
    cov = [s["coverage"] for s in segs if "coverage" in s]
    standoff = np.concatenate([out.standoff_error for _, _, out in outputs]) if outputs else np.zeros(0)
    warnings = [e.message for e in rec.events if e.kind == "warning"]
    sim_s = float(t[-1]) if len(t) else 0.0
    return {
        "mission": mission_name,
        "status": str(status),
        "reason": reason,
        "duration_s": sim_s,
        "distance_m": float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0,
        "energy_J": budget.propulsive_energy_j,  # ideal propulsive (actuator-disk) energy
        "propulsive_power_mean_W": budget.propulsive_power_mean_w,
        "electrical_energy_J": budget.electrical_energy_j,  # propulsive / efficiency + hotel
        "electrical_power_mean_W": budget.electrical_power_mean_w,
        "hotel_energy_J": budget.hotel_energy_j,
        "power_assumptions": power_assumptions(robot.spec.power, robot.spec.environment.water_density_kg_m3),
        "thrust_impulse_Ns": impulse,
        "coverage": float(min(cov)) if cov else None,  # the lowest of the segments' target coverages
        "min_clearance_m": float(np.nanmin(clear)) if np.any(np.isfinite(clear)) else None,
        "cross_track_rms_m": _rms(rec["cross_track"]),
        "cross_track_max_m": _max_abs(rec["cross_track"]),
        "standoff_rms_m": _rms(standoff),
        "standoff_max_m": _max_abs(standoff),
        "collisions": collisions,
        "saturation_events": sum(1 for e in rec.events if e.kind == "saturation"),
        "warnings": warnings,
        "segments": segs,
        "wall_time_s": wall_s,
        "real_time_factor": sim_s / wall_s if wall_s > 0 else None,
    }
