"""The flight envelope (issue 10, item 5): steady balance of drag, Munk moments and restoring
against the bounded allocation with a 10% margin, per direction relative to the level link 3."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from seasnake.control.envelope import (
    EnvelopeCache,
    SteadyBalance,
    flight_envelope,
    level_configuration,
    parse_shape,
    shape_from_joints,
    shape_joints,
)
from seasnake.physics import kernel
from seasnake.physics.simulator import Plant
from seasnake.robot import build_model, eely500
from seasnake.sim.station import hold_station

DIRS = np.arange(0.0, 360.0, 15.0)


@pytest.fixture(scope="module")
def straight(robot):
    return flight_envelope(robot, "straight", directions_deg=DIRS)


def test_physical_straight_robot_holds_half_a_metre_per_second_broadside_and_from_every_direction(straight):
    # issue 10: ">= 0.5 m/s broadside and a 0.5 m/s current from every horizontal direction"
    assert straight.profile == "physical" and straight.margin == pytest.approx(0.1)
    assert straight.speed_limit(90.0) >= 0.5 and straight.speed_limit(270.0) >= 0.5
    assert straight.min_current_m_s >= 0.5
    # slender body: cheapest along its axis, dearest broadside
    assert straight.speed_limit(0.0) > 2.0 * straight.speed_limit(90.0)
    assert np.argmin(straight.speed_m_s) in (list(DIRS).index(90.0), list(DIRS).index(270.0))


def test_straight_envelope_is_mirror_symmetric(straight):
    # the straight robot and its thruster set map onto themselves under a half turn about the
    # link axis (top <-> bottom, starboard <-> port, y -> -y): psi and -psi are the same problem
    for values in (straight.speed_m_s, straight.current_m_s):
        mirrored = np.array([np.interp((-d) % 360.0, straight.directions_deg, values, period=360.0) for d in DIRS])
        np.testing.assert_allclose(values, mirrored, atol=2e-3)


def test_current_held_is_the_speed_through_the_water_the_other_way(straight):
    np.testing.assert_allclose(straight.current_m_s, [straight.speed_limit(d + 180.0) for d in DIRS], atol=1e-12)


def test_at_rest_in_a_current_needs_the_wrench_of_moving_the_other_way(robot):
    # steady translation: the rigid body needs no force, so only the relative velocity matters
    b = SteadyBalance.create(robot, robot.u_shape())
    args = kernel.ChainArrays.from_model(robot).as_tuple()
    v = np.array([0.3, -0.4, 0.0])
    nv = robot.nv
    _, rhs, _, _ = kernel.eom_terms(b.q, np.zeros(nv), np.zeros(robot.spec.n_thrusters), np.zeros(nv - 6), -v, *args, True)
    np.testing.assert_allclose(b.wrench(v), -rhs[:6], rtol=1e-10, atol=1e-10)


def test_the_limit_is_the_edge_of_attainability(robot, straight):
    b = SteadyBalance.create(robot, robot.straight())
    for d in (0.0, 45.0, 90.0, 210.0):  # table directions (between them the table interpolates)
        s = straight.speed_limit(d)
        assert b.attainable_at(s, math.radians(d))
        assert not b.attainable_at(s + 0.01, math.radians(d))


def test_failing_thruster_7_never_raises_a_limit(robot, straight):
    for shape, base in (("straight", straight), ("U", flight_envelope(robot, "U", directions_deg=DIRS))):
        t7 = flight_envelope(robot, shape, (7,), directions_deg=DIRS)
        assert t7.failed == (7,)
        assert np.all(t7.speed_m_s <= base.speed_m_s + 1e-3)
        assert np.all(t7.current_m_s <= base.current_m_s + 1e-3)


def test_a_smaller_margin_never_lowers_a_limit(robot, straight):
    wide = flight_envelope(robot, "straight", directions_deg=DIRS, margin=0.0)
    assert np.all(wide.speed_m_s >= straight.speed_m_s - 1e-3)
    # quadratic drag: 10% more thrust is about sqrt(1/0.9) = 5.4% more speed broadside
    assert wide.speed_limit(90.0) / straight.speed_limit(90.0) == pytest.approx(math.sqrt(1 / 0.9), abs=0.01)


def test_u_shape_must_also_carry_its_restoring_pitch_moment(robot):
    # in U shape the unequal end links pitch the robot (thesis eq. 4.3): at rest the
    # thrusters already give a pitch moment, so the envelope is below the one without it
    b = SteadyBalance.create(robot, robot.u_shape())
    tau0 = b.wrench(np.zeros(3))
    assert abs(tau0[3:]).max() > 1.0  # N m, restoring moment on the BODY frame
    assert b.attainable(tau0)
    u = flight_envelope(robot, "U", directions_deg=DIRS)
    assert 0.0 < u.min_current_m_s < 1.0


def test_thesis_profile_envelope_is_far_smaller(robot, straight):
    thesis = flight_envelope(build_model(eely500().with_hydrodynamics_profile("thesis_eq260")), "straight", directions_deg=DIRS)
    assert thesis.profile == "thesis_eq260"
    # SPEC: "about 0.1 m/s broadside at most" with the thesis's damping
    assert thesis.speed_limit(90.0) < 0.1
    assert np.all(thesis.speed_m_s < straight.speed_m_s)


def test_frames_link3_is_level_and_zero_deg_is_forward(robot):
    for q_j in (robot.straight(), robot.u_shape(), shape_joints(robot, [60, 0, 0, 0, 0, 30, 0, 0])):
        q = level_configuration(robot, q_j, heading_rad=math.radians(30.0))
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        X = data.oMf[robot.link_frame_ids[2]]
        np.testing.assert_allclose(X.translation, 0.0, atol=1e-12)
        np.testing.assert_allclose(X.rotation, pin.rpy.rpyToMatrix(0.0, 0.0, math.radians(30.0)), atol=1e-12)


def test_interpolation_wraps_around_the_circle(straight):
    assert straight.current_limit(360.0) == pytest.approx(straight.current_limit(0.0))
    assert straight.current_limit(-90.0) == pytest.approx(straight.current_limit(270.0))
    mid = straight.current_limit(352.5)
    assert min(straight.current_m_s[0], straight.current_m_s[-1]) <= mid <= max(straight.current_m_s[0], straight.current_m_s[-1])


def test_shapes_parse_and_label():
    assert parse_shape("straight") == "straight" and parse_shape("u") == "U"
    assert parse_shape("0, -75,0,0,0,0,0,0") == (0.0, -75.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for bad in ("banana", "1,2,3", "1,2,3,4,5,6,7,nan"):
        with pytest.raises(ValueError, match="shape"):
            parse_shape(bad)


def test_cache_computes_once_per_key(robot):
    cache = EnvelopeCache()
    a = cache.get(robot, "straight", (7,), step_deg=30.0)
    assert cache.get(robot, shape_from_joints(robot, robot.straight()), [7], step_deg=30.0) is a
    assert cache.get(robot, "straight", (), step_deg=30.0) is not a
    assert len(cache) == 2


def test_station_keeping_at_the_envelope_edge_holds_position_for_120_s(robot, straight):
    # issue 10: "a simulation at the envelope's edge holds position within 0.5 m for 120 s":
    # straight, all thrusters, a broadside current at 0.98 x the envelope's limit, the pose PID
    # (not told the current) holding link 3
    plant = Plant.create(robot)
    q = level_configuration(robot, robot.straight())
    for d in (90.0, 270.0):
        v = 0.98 * straight.current_limit(d)
        run = hold_station(plant, q, 120.0, v * np.array([math.cos(math.radians(d)), math.sin(math.radians(d)), 0.0]))
        assert run.stop_reason is None and run.t[-1] == pytest.approx(120.0)
        err = run.position_error_m(run.p_link_n[0])
        assert err.max() < 0.5, f"current {v:.3f} m/s toward {d} deg: drifted {err.max():.3f} m"


def test_beyond_the_unmargined_limit_no_controller_holds(robot, straight):
    # 1.1 x the limit needs 1.21 x the margined thrust, over the full rating (0.9 x 1.21 > 1):
    # the robot is pushed off station
    plant = Plant.create(robot)
    q = level_configuration(robot, robot.straight())
    v = 1.1 * straight.current_limit(90.0)
    run = hold_station(plant, q, 60.0, np.array([0.0, v, 0.0]))
    assert run.position_error_m(run.p_link_n[0]).max() > 1.0
