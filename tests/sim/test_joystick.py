"""Closed-loop joystick surge against the physical damping profile (issue 10): the thrust a
steady 0.5 m/s needs is the axial drag of SPEC.md, and the command saturation follows the
drag law."""

from dataclasses import replace

import numpy as np
import pytest

from seasnake.control.speed import attainable_command, drag_exponent
from seasnake.physics.simulator import Plant
from seasnake.robot import build_model
from seasnake.sim.joystick import ClosedLoopSettings, JoystickSegment, run_joystick


@pytest.fixture(scope="module")
def surge(robot):
    plant = Plant.create(robot)
    run = run_joystick(plant, (JoystickSegment(0.0, 80.0, (1.0, 0.0, 0.0, 0.0)),), 80.0, ClosedLoopSettings(robot.straight()))
    return plant, run


def test_steady_surge_at_0_5_m_s_needs_the_axial_drag(robot, surge):
    """SPEC.md, physical profile: X = -sum_i X_uu,i |u| u, about 13.7 N for the straight robot
    at 0.5 m/s. The net surge force of the thrusters (B6 u, BODY x) over the last 10 s of an
    80 s full-surge command equals it within 1.5 N."""
    plant, run = surge
    assert robot.spec.hydrodynamics.profile == "physical"
    last = run.t >= 70.0
    u = run.nu[last, 0]
    assert np.all(np.abs(u - 0.5) < 0.01), (u.min(), u.max())
    _, _, B6 = plant.control_terms(run.q[-1], np.zeros(6))
    X = (run.thrust[last] @ B6.T)[:, 0]
    assert abs(X.mean() - 13.7) < 1.5, X.mean()
    # and nothing else: the other BODY force components are near zero
    assert np.abs((run.thrust[last] @ B6.T)[:, 1:3].mean(axis=0)).max() < 0.5


def test_drag_exponent_is_two_for_quadratic_drag_and_one_for_linear():
    f = np.array([3.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    assert drag_exponent(4 * f, f) == pytest.approx(2.0)
    assert drag_exponent(2 * f, f) == pytest.approx(1.0)
    # with quadratic drag an attainable scale s of the wrench means sqrt(s) of the speed
    nu = np.array([0.5, 0, 0, 0, 0, 0])
    out, factor = attainable_command(nu, 4 * f, 0.25, margin=1.0, exponent=2.0)
    assert factor == pytest.approx(0.5) and out[0] == pytest.approx(0.25)


def test_sway_command_is_saturated_to_what_the_thrusters_hold(robot, plant):
    """Command 1.5 m/s broadside (beyond the envelope's ~0.53 m/s): the saturated command
    settles where the steady drag needs 90% of the attainable wrench, below the limit, and
    the robot reaches it with the thrusters inside their ratings."""
    spec = robot.spec
    rm = build_model(spec.with_changes(control=replace(spec.control, k_js_m_s=1.5)))
    p = Plant.create(rm)
    run = run_joystick(p, (JoystickSegment(0.0, 60.0, (0.0, 1.0, 0.0, 0.0)),), 40.0, ClosedLoopSettings(rm.straight()))
    v_cmd = run.nu_cmd[-1, 1]
    assert 0.3 < v_cmd < 0.53
    assert abs(run.nu[-1, 1] - v_cmd) < 0.02
    assert np.all(run.thrust <= rm.spec.max_thrust_n + 1e-9) and np.all(run.thrust >= rm.spec.min_thrust_n - 1e-9)
