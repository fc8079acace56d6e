"""The default step is accurate: thesis-case trajectories within 1% of a 10x finer step
(measured errors and the choice of the step: docs/engine.md)."""

import numpy as np
import pinocchio as pin
import pytest

from seasnake.physics import kernel
from seasnake.physics.simulator import DEFAULT_INTEGRATION_DT_S, Plant
from seasnake.sim.joystick import ClosedLoopSettings, run_joystick, thesis_schedule
from seasnake.validation.cases import AXES, initial_configuration, shape_joints


@pytest.mark.parametrize("shape", ["straight", "U"])
@pytest.mark.parametrize("axis", AXES)
def test_default_step_matches_ten_times_finer(robot, shape, axis):
    """Same controller rate (50 Hz, commands held); the physics integrated at the default step
    or at a tenth of it. Shortened thesis schedule: 10 s command, 10 s rest, 10 s reverse.
    Position within 1% of the distance travelled, velocity within 1% of the peak speed."""
    schedule = thesis_schedule(AXES.index(axis), command_s=10.0, rest_s=10.0, lead_s=1.0)
    settings = ClosedLoopSettings(shape_joints(robot, shape))
    q0 = initial_configuration(robot, shape)
    coarse = run_joystick(Plant.create(robot), schedule, 32.0, settings, q0)
    assert Plant.create(robot).integration_dt == DEFAULT_INTEGRATION_DT_S
    fine = run_joystick(Plant.create(robot, integration_dt=DEFAULT_INTEGRATION_DT_S / 10), schedule, 32.0, settings, q0)
    travel = np.linalg.norm(fine.p_n - fine.p_n[0], axis=1).max()
    dev = np.linalg.norm(coarse.p_n - fine.p_n, axis=1).max()
    assert travel > 0.1
    assert dev <= 0.01 * travel
    speed = np.abs(fine.nu[:, AXES.index(axis)]).max()
    assert np.abs(coarse.nu - fine.nu)[:, :3].max() <= 0.01 * speed


def test_quaternion_stays_unit_and_rotation_is_exact_for_constant_rate(robot):
    """A constant body rate about a fixed axis (ideal case: no forces can act) integrates to
    exp(w t) exactly up to RK4 error; the quaternion norm stays 1 to machine precision."""
    q0 = robot.configuration()
    w = np.array([0.0, 0.0, 0.3])
    delta = np.zeros(robot.nv)
    q1 = np.empty_like(q0)
    out = np.empty(robot.nv)
    t = 2.0
    delta[3:6] = w * t
    kernel.chart_point(q0, delta, q1)
    assert abs(np.linalg.norm(q1[3:7]) - 1.0) < 1e-15
    expected = pin.exp3(w * t)
    R = pin.Quaternion(q1[6], *q1[3:6]).toRotationMatrix()
    np.testing.assert_allclose(R, expected, atol=1e-14)
    # the chart rate is the inverse right Jacobian of SO(3): check against pinocchio
    kernel._chart_rate(q1, delta, np.r_[0, 0, 0, 0.1, -0.2, 0.05, np.zeros(robot.n_joints)], out)
    np.testing.assert_allclose(out[3:6], pin.Jlog3(pin.exp3(delta[3:6])) @ np.array([0.1, -0.2, 0.05]), atol=1e-12)

