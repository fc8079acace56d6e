"""Gauss-Markov current (thesis eq. 2.72-2.73)."""

import math

import numpy as np
import pytest

from seasnake.physics.current import CurrentParams, CurrentState, current_step, current_velocity_ned


def simulate(params, n, dt, seed):
    rng = np.random.default_rng(seed)
    s = CurrentState.initial(params)
    out = np.empty(n)
    for i in range(n):
        s = current_step(params, s, dt, rng)
        out[i] = s.speed_m_s
    return out


def test_direction_of_eq_2_72():
    p = CurrentParams(mean_speed_m_s=0.2, beta_rad=math.pi / 2)
    np.testing.assert_allclose(current_velocity_ned(p, 0.2), [0.0, 0.2, 0.0], atol=1e-15)
    p = CurrentParams(mean_speed_m_s=0.2, alpha_rad=math.radians(30))
    v = current_velocity_ned(p, 0.2)
    assert np.isclose(np.linalg.norm(v), 0.2) and v[2] > 0


def test_stationary_statistics_and_correlation_time():
    """Mean, standard deviation and lag-tau autocorrelation e^-1 of the exact discretisation."""
    p = CurrentParams(mean_speed_m_s=0.5, std_m_s=0.05, time_constant_s=5.0, max_speed_m_s=5.0)
    x = simulate(p, 200_000, 0.1, seed=3)
    n_eff = x.size * 0.1 / (2 * 5.0)  # independent samples in a correlated series
    assert abs(x.mean() - 0.5) < 4 * 0.05 / math.sqrt(n_eff)
    assert abs(x.std() - 0.05) < 0.05 * 0.05
    lag = 50  # tau / dt
    d = x - x.mean()
    rho = (d[:-lag] * d[lag:]).mean() / d.var()
    assert abs(rho - math.exp(-1)) < 0.05


def test_reproducible_and_bounded():
    p = CurrentParams(mean_speed_m_s=0.1, std_m_s=0.5, time_constant_s=1.0, min_speed_m_s=0.0, max_speed_m_s=0.3)
    a, b = simulate(p, 5000, 0.1, 11), simulate(p, 5000, 0.1, 11)
    assert np.array_equal(a, b)
    assert a.min() >= 0.0 and a.max() <= 0.3
    assert not np.array_equal(a, simulate(p, 5000, 0.1, 12))


@pytest.mark.parametrize(
    "kw, field",
    [({"std_m_s": -1.0}, "std_m_s"), ({"time_constant_s": 0.0}, "time_constant_s"),
     ({"mean_speed_m_s": 3.0}, "mean_speed_m_s"), ({"beta_rad": float("nan")}, "beta_rad")],
)
def test_bad_parameters_are_named(kw, field):
    with pytest.raises(ValueError, match=field):
        CurrentParams(**kw)


def test_current_drifts_the_robot_and_is_reproducible(robot):
    """A closed-loop run at rest (zero joystick) in an eastward current (broadside to the
    north-facing robot) is pushed east, identically for the same seed."""
    from seasnake.physics.simulator import Plant
    from seasnake.sim.joystick import ClosedLoopSettings, run_joystick

    p = CurrentParams(mean_speed_m_s=0.2, std_m_s=0.02, time_constant_s=10.0, beta_rad=np.pi / 2)
    settings = ClosedLoopSettings(robot.straight(), current=p, seed=5)
    plant = Plant.create(robot)
    a = run_joystick(plant, (), 5.0, settings)
    b = run_joystick(plant, (), 5.0, settings)
    assert np.array_equal(a.q, b.q)
    assert a.p_n[-1, 1] > 0.05  # speed controller holds nu = 0 only through its feedback
