"""Mission check 1 (issue guidance): LOS on a 4-waypoint path in a 0.2 m/s cross current, full
dynamics: cross-track below 0.3 m after the first 30 m of each leg with ILOS, while plain LOS
keeps the steady offset Delta v_c / sqrt(U^2 - v_c^2) on the cross-current legs."""

import numpy as np
import pinocchio as pin
import pytest

from seasnake.guidance.los import LOSParams, WaypointPath, steady_cross_track_plain_los
from seasnake.physics.current import CurrentParams
from seasnake.physics.simulator import Plant
from seasnake.sim.guided import GuidedSettings, run_waypoints

WAYPOINTS = np.array([[0.0, 0.0, 20.0], [60.0, 0.0, 20.0], [60.0, 60.0, 20.0], [0.0, 60.0, 20.0]])
CURRENT = CurrentParams(mean_speed_m_s=0.2, beta_rad=np.pi / 2)  # toward east: across legs 0 and 2
LOOKAHEAD, SPEED = 3.0, 0.5

# both tests read the two runs of one module fixture: one pytest-xdist worker makes them once
pytestmark = pytest.mark.xdist_group("sim_guided")


@pytest.fixture(scope="module")
def runs(robot):
    plant = Plant.create(robot)
    path = WaypointPath(WAYPOINTS, segment="waypoints[0]")
    q0 = robot.configuration(p_n=[0.0, -3.0, 20.0])
    out = {}
    for name, sigma in (("los", 0.0), ("ilos", 0.08)):
        los = LOSParams(lookahead_m=LOOKAHEAD, cruise_speed_m_s=SPEED, sigma_per_s=sigma, acceptance_radius_m=3.0)
        out[name] = run_waypoints(plant, path, 900.0, GuidedSettings(robot.straight(), los, CURRENT, seed=1), q0)
    return out


def after_30m(run, leg):
    m = (run.leg == leg) & (run.along_track > 30.0)
    assert m.sum() > 100
    return run.cross_track[m]


def test_ilos_cross_track_below_0_3_m_after_30_m_of_each_leg(runs):
    run = runs["ilos"]
    assert run.finished
    worst = [np.abs(after_30m(run, leg)).max() for leg in range(3)]
    assert max(worst) < 0.3, worst


def speed_through_water(run, leg) -> float:
    """Mean surge speed relative to the water over the last 200 steps after 30 m of a leg
    (the U of the analytic offset: the path controller holds the speed over ground)."""
    idx = np.flatnonzero((run.leg == leg) & (run.along_track > 30.0))[-200:]
    u_r = []
    for i in idx:
        q = run.q[i]
        R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        u_r.append(run.zeta[i, 0] - R[:, 0] @ np.array([0.0, 0.2, 0.0]))
    return float(np.mean(u_r))


def test_plain_los_keeps_the_analytic_offset_that_ilos_removes(runs):
    for leg in (0, 2):  # legs across the current
        e_ss = steady_cross_track_plain_los(LOOKAHEAD, speed_through_water(runs["los"], leg), 0.2)
        plain_end = after_30m(runs["los"], leg)[-200:].mean()
        ilos_end = after_30m(runs["ilos"], leg)[-200:].mean()
        assert abs(abs(plain_end) - e_ss) < 0.02 * e_ss
        assert abs(ilos_end) < 0.05
    # along the current (leg 1) plain LOS has no steady offset
    assert abs(after_30m(runs["los"], 1)[-200:].mean()) < 0.1


@pytest.mark.parametrize(
    "params",
    [
        LOSParams(lookahead_m=3.0, sigma_per_s=0.08, sigma_vertical_per_s=0.05, acceptance_radius_m=2.0),
        LOSParams(lookahead_m=4.0, lookahead_min_m=1.0, lookahead_decay_per_m2=0.2, max_pitch_deg=30.0, carry_integral=False),
    ],
)
def test_compiled_los_step_matches_los_step(params):
    """guidance.los.los_step_nb (the engine's) against los_step along a wandering track over
    a path with a vertical leg: every output, leg switches and the finish included."""
    from seasnake.guidance.los import LOSState, los_arrays, los_step, los_step_nb

    path = WaypointPath(np.array([[0.0, 0, 10], [20, 0, 10], [20, 0, 16], [20, 20, 12], [0, 20, 12]]))
    arrays = los_arrays(params, path)
    rng = np.random.default_rng(7)
    ref, st, out = LOSState.initial(), np.zeros(3), np.empty(9)
    track = np.concatenate([np.linspace(path.points_n[k], path.points_n[k + 1], 40) for k in range(path.n_legs)])
    legs = set()
    for p in track + rng.normal(0.0, 1.5, track.shape):
        o, ref = los_step(params, ref, path, p, 0.1)
        los_step_nb(*arrays, st, p, 0.1, out)
        np.testing.assert_allclose(out, [o.U_d, *o.quat_d_wxyz, o.s_m, o.e_m, o.e_v_m, float(o.finished)], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(st, [ref.leg, ref.e_int, ref.v_int], rtol=1e-12, atol=1e-15)
        legs.add(ref.leg)
    assert legs == set(range(path.n_legs + 1))  # every leg flown, then finished
