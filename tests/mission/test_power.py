"""The planning power model against hand calculations (actuator-disk theory, efficiency, hotel
load, battery) and the scaling laws of P = |T|^1.5 / sqrt(2 rho A)."""

import numpy as np
import pytest

from seasnake.mission.power import battery_warning, disk_power_w, electrical_power_w, energy_budget
from seasnake.robot.spec import Power

RHO = 1025.0
POWER = Power(propeller_diameter_m=0.10, thruster_efficiency=0.4, hotel_load_w=100.0, battery_wh=None)


def test_disk_power_matches_a_hand_calculation():
    """T = 10 N, D = 0.10 m, rho = 1025 kg/m^3: A = pi 0.1^2 / 4 = 7.854e-3 m^2,
    sqrt(2 rho A) = sqrt(16.10 kg/m) = 4.013, |T|^1.5 = 31.62 -> P = 7.881 W."""
    assert disk_power_w(10.0, 0.10, RHO) == pytest.approx(7.881, rel=1e-3)
    # the same as thrust x induced velocity, v_i = sqrt(T / (2 rho A)) = 0.788 m/s
    assert disk_power_w(10.0, 0.10, RHO) == pytest.approx(10.0 * 0.7881, rel=1e-3)


def test_disk_power_scaling_laws():
    """Even in T, zero at T = 0, x 2^1.5 for twice the thrust, / 2 for twice the diameter,
    / sqrt(2) for twice the density; the shape of the input is kept."""
    T = np.array([[0.0, 5.0, -5.0], [20.0, -40.0, 50.0]])
    P = disk_power_w(T, 0.10, RHO)
    assert P.shape == T.shape and P[0, 0] == 0.0 and P[0, 1] == P[0, 2]
    np.testing.assert_allclose(disk_power_w(2 * T, 0.10, RHO), 2**1.5 * P)
    np.testing.assert_allclose(disk_power_w(T, 0.20, RHO), P / 2)
    np.testing.assert_allclose(disk_power_w(T, 0.10, 2 * RHO), P / np.sqrt(2))


def test_electrical_power_matches_a_hand_calculation():
    """Two thrusters at +10 N and -40 N: 7.881 W + 40^1.5 / 4.013 = 63.05 W of disk power,
    70.93 W / 0.4 = 177.3 W, + 100 W hotel = 277.3 W; no thrust leaves the hotel load."""
    P = electrical_power_w(np.array([[10.0, -40.0], [0.0, 0.0]]), POWER, RHO)
    assert P == pytest.approx([277.3, 100.0], rel=1e-3)


def test_energy_budget_of_a_constant_thrust_matches_a_hand_calculation():
    """10 N on one thruster for 100 s, sampled with a repeated time (a segment join): ideal
    788.1 J, hotel 100 W x 100 s = 10 kJ, electrical 788.1 / 0.4 + 10 kJ = 11 970 J (3.33 Wh),
    means 7.881 W and 119.7 W. A 2 Wh (7200 J) battery is empty at 7200 / 119.7 = 60.15 s."""
    t = np.array([0.0, 30.0, 50.0, 50.0, 100.0])
    T = np.tile([[10.0, 0.0]], (len(t), 1))
    b = energy_budget(t, T, POWER, RHO)
    assert b.duration_s == 100.0
    assert b.propulsive_energy_j == pytest.approx(788.1, rel=1e-3)
    assert b.hotel_energy_j == pytest.approx(10_000.0)
    assert b.electrical_energy_j == pytest.approx(11_970.0, rel=1e-3)
    assert b.propulsive_power_mean_w == pytest.approx(7.881, rel=1e-3)
    assert b.electrical_power_mean_w == pytest.approx(119.7, rel=1e-3)
    assert b.battery_empty_s is None and battery_warning(b, POWER) is None  # no battery given

    small = Power(0.10, 0.4, 100.0, battery_wh=2.0)
    b = energy_budget(t, T, small, RHO)
    assert b.battery_empty_s == pytest.approx(60.15, abs=0.01)
    msg = battery_warning(b, small)
    assert "electrical energy 3.325 Wh" in msg and "battery's 2 Wh" in msg
    big = Power(0.10, 0.4, 100.0, battery_wh=3.4)  # 12 240 J: enough
    assert energy_budget(t, T, big, RHO).battery_empty_s is None


def test_energy_budget_of_no_samples_is_zero():
    b = energy_budget(np.zeros(0), np.zeros((0, 12)), POWER, RHO)
    assert b.electrical_energy_j == 0.0 and b.duration_s == 0.0 and b.electrical_power_mean_w is None
