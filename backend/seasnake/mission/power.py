"""The planning power model (issue 10): ideal propulsive power of each thruster, electrical
power with a thruster efficiency and a hotel load, and the energies of a recorded run.

Momentum (actuator-disk) theory, a propeller of disk area A = pi D^2 / 4 giving thrust T at
zero advance speed: the far-wake jet leaves at twice the induced velocity v_i = sqrt(|T| /
(2 rho A)), and the power put into the water is

    P_j = |T_j| v_i = |T_j|^1.5 / sqrt(2 rho A)        [W; T in N, rho in kg/m^3, A in m^2]

the least any propeller of that size can use (a real one's figure of merit is below 1; the
advance speed, small for this robot, is ignored). The robot file's ``[power]`` section gives
the rest, as stated assumptions:

    P_el = sum_j P_j / eta + P_hotel                    [W]

with eta the overall thruster efficiency (ideal disk power / electrical power: figure of merit,
motor, drive) and P_hotel the electronics, sensors, camera and lights. Energies are trapezoidal
integrals over the samples, so E_el = E_prop / eta + P_hotel (t_end - t_start) exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from seasnake.robot.spec import Power

J_PER_WH = 3600.0


def disk_area_m2(propeller_diameter_m: float) -> float:
    """A = pi D^2 / 4, m^2."""
    return math.pi * 0.25 * propeller_diameter_m**2


def disk_power_w(thrust_n: np.ndarray, propeller_diameter_m: float, water_density_kg_m3: float) -> np.ndarray:
    """Ideal actuator-disk power P = |T|^1.5 / sqrt(2 rho A) of each thrust, W; any shape in,
    the same shape out. Even in T (reverse thrust costs the same) and zero at T = 0."""
    T = np.abs(np.asarray(thrust_n, float))
    return T**1.5 / math.sqrt(2.0 * water_density_kg_m3 * disk_area_m2(propeller_diameter_m))


def electrical_power_w(thrust_n: np.ndarray, power: Power, water_density_kg_m3: float) -> np.ndarray:
    """P_el = sum_j P_j / eta + P_hotel, W: thrust_n (n, r) per sample and thruster -> (n,)."""
    P = disk_power_w(thrust_n, power.propeller_diameter_m, water_density_kg_m3).sum(axis=-1)
    return P / power.thruster_efficiency + power.hotel_load_w


def _trapezoid(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n,) cumulative trapezoidal integral of y over t, starting at 0."""
    if len(t) < 2:
        return np.zeros(len(t))
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])


@dataclass(frozen=True)
class EnergyBudget:
    """The energies of a run under a Power model. battery_empty_s: the first time the
    cumulative electrical energy reaches the battery (interpolated between samples), None when
    the robot file gives no battery or the run stays within it."""

    duration_s: float
    propulsive_energy_j: float  # ideal actuator-disk energy, sum_j integral P_j dt
    hotel_energy_j: float
    electrical_energy_j: float  # propulsive / efficiency + hotel
    battery_empty_s: float | None

    @property
    def propulsive_power_mean_w(self) -> float | None:
        return self.propulsive_energy_j / self.duration_s if self.duration_s > 0 else None

    @property
    def electrical_power_mean_w(self) -> float | None:
        return self.electrical_energy_j / self.duration_s if self.duration_s > 0 else None


def energy_budget(t_s: np.ndarray, thrust_n: np.ndarray, power: Power, water_density_kg_m3: float) -> EnergyBudget:
    """Energies of the samples t_s (n,) s, thrust_n (n, r) N (trapezoidal; repeated times, as
    at segment joins, add nothing)."""
    t = np.asarray(t_s, float)
    prop = disk_power_w(thrust_n, power.propeller_diameter_m, water_density_kg_m3).sum(axis=1)  # (n,)
    e_prop = _trapezoid(t, prop)
    e_el = _trapezoid(t, prop / power.thruster_efficiency + power.hotel_load_w)
    duration = float(t[-1] - t[0]) if len(t) else 0.0
    empty = None
    if power.battery_wh is not None and len(t) and e_el[-1] > power.battery_wh * J_PER_WH:
        cap = power.battery_wh * J_PER_WH
        k = int(np.argmax(e_el > cap))  # k >= 1: e_el[0] = 0
        f = (cap - e_el[k - 1]) / (e_el[k] - e_el[k - 1])
        empty = float(t[k - 1] + f * (t[k] - t[k - 1]))
    return EnergyBudget(
        duration_s=duration,
        propulsive_energy_j=float(e_prop[-1]) if len(t) else 0.0,
        hotel_energy_j=power.hotel_load_w * duration,
        electrical_energy_j=float(e_el[-1]) if len(t) else 0.0,
        battery_empty_s=empty,
    )


def battery_warning(budget: EnergyBudget, power: Power) -> str | None:
    """The warning for a run that needs more electrical energy than the battery holds (both
    figures in Wh, with the assumptions they rest on), or None."""
    if budget.battery_empty_s is None or power.battery_wh is None:
        return None
    return (
        f"electrical energy {budget.electrical_energy_j / J_PER_WH:.4g} Wh exceeds the battery's {power.battery_wh:.4g} Wh"
        f" (empty at t = {budget.battery_empty_s:.0f} s; assumptions of the robot file: thruster efficiency"
        f" {power.thruster_efficiency:g}, hotel load {power.hotel_load_w:g} W, propellers {power.propeller_diameter_m:g} m)"
    )


def power_assumptions(power: Power, water_density_kg_m3: float) -> dict:
    """The figures the energies rest on, for the run summary (units in the key names)."""
    return {
        "thruster_efficiency": power.thruster_efficiency,
        "hotel_load_w": power.hotel_load_w,
        "propeller_diameter_m": power.propeller_diameter_m,
        "battery_wh": power.battery_wh,
        "water_density_kg_m3": water_density_kg_m3,
    }
