"""Thruster dynamics, saturation and failures (thesis eq. 3.24-3.25)."""

import copy

import numpy as np
import pytest

from seasnake.physics.simulator import Plant
from seasnake.physics.thrusters import ThrusterBank
from seasnake.robot import build_model
from seasnake.robot.spec import parse_robot

from conftest import eely500_dict


def test_first_order_shaft_speed_step(robot):
    """Omega(t) = Omega_cmd (1 - exp(-t / tau)) for a held command, to RK4 accuracy."""
    plant = Plant.create(robot)
    tb = plant.thrusters
    cmd = np.full(robot.spec.n_thrusters, 40.0)
    s = plant.initial_state(robot.configuration())
    for _ in range(10):
        s = plant.step(s, cmd)
    t = 10 * plant.dt
    expected = tb.shaft_speed_for(cmd) * (1 - np.exp(-t / tb.time_constant_s))
    np.testing.assert_allclose(s.Omega, expected, rtol=1e-5)
    assert np.all(plant.thrust(s) < 40.0)


def test_saturation_and_failure(robot):
    plant = Plant.create(robot, failed_thrusters=(7,))
    s = plant.initial_state(robot.configuration())
    cmd = np.full(robot.spec.n_thrusters, 1000.0)
    for _ in range(200):
        s = plant.step(s, cmd)
    T = plant.thrust(s)
    assert T[7] == 0.0 and s.Omega[7] == 0.0
    np.testing.assert_allclose(np.delete(T, 7), np.delete(robot.spec.max_thrust_n, 7), rtol=1e-6)
    # reverse thrust saturates at the (smaller) reverse rating
    for _ in range(400):
        s = plant.step(s, -cmd)
    T = plant.thrust(s)
    np.testing.assert_allclose(np.delete(T, 7), np.delete(robot.spec.min_thrust_n, 7), rtol=1e-6)
    assert np.all(robot.spec.min_thrust_n == -40.0) and np.all(robot.spec.max_thrust_n == 50.0)


def test_yoerger_model_settles_on_the_commanded_thrust():
    d = copy.deepcopy(eely500_dict())
    d["thruster_dynamics"].update(model="yoerger", yoerger_alpha=0.5, yoerger_beta=2.0, yoerger_ct=0.5)
    robot = build_model(parse_robot(d, "yoerger (test)"))
    tb = ThrusterBank.from_spec(robot.spec)
    cmd = np.linspace(-38, 48, robot.spec.n_thrusters)  # within the 40 N reverse, 50 N forward limits
    # Omega_dot = beta u - alpha Omega |Omega| is zero at the steady shaft speed
    np.testing.assert_allclose(tb.shaft_acceleration(tb.shaft_speed_for(cmd), cmd), 0.0, atol=1e-9)
    plant = Plant.create(robot)
    s = plant.initial_state(robot.configuration())
    for _ in range(2000):
        s = plant.step(s, cmd)
    np.testing.assert_allclose(plant.thrust(s), cmd, atol=1e-3)


def test_bad_failed_thruster_index(robot):
    with pytest.raises(ValueError, match="failed thruster index 12"):
        Plant.create(robot, failed_thrusters=(12,))


@pytest.mark.parametrize("model", ["first_order", "yoerger"])
def test_kernel_shaft_rate_matches_the_thruster_bank(model):
    """The compiled thruster model in the integrator equals ThrusterBank's (two codings of
    eq. 3.24 and of the first-order lag)."""
    from seasnake.physics import kernel

    d = copy.deepcopy(eely500_dict())
    d["thruster_dynamics"].update(model=model, yoerger_alpha=0.4, yoerger_beta=1.5)
    spec = parse_robot(d, f"{model} (test)")
    tb = ThrusterBank.from_spec(spec, failed=(3,))
    rng = np.random.default_rng(0)
    Omega = rng.normal(size=spec.n_thrusters) * 8
    cmd = tb.saturate(rng.uniform(-100, 100, spec.n_thrusters))
    out = np.empty(spec.n_thrusters)
    kernel._shaft_rate(Omega, cmd, tb.alive, 1 if model == "yoerger" else 0, tb.time_constant_s, tb.alpha, tb.beta, tb.ct, out)
    np.testing.assert_allclose(out, tb.shaft_acceleration(Omega, cmd), rtol=1e-12, atol=1e-12)
    assert out[3] == 0.0
