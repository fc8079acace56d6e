"""Planning against the flight envelope (issue 10, item 5): a current the robot cannot hold in
a segment's shape and heading is refused at planning, naming the segment, the current and the
envelope's limit; within 20% of the limit a warning reaches the run's events and summary."""

from __future__ import annotations

import math

import pytest

from seasnake.control.envelope import DEFAULT_CACHE
from seasnake.mission.envelope_check import WARN_SHARE, check_currents, design_current
from seasnake.mission.errors import MissionRunError
from seasnake.mission.plan import plan_mission
from seasnake.mission.runner import run_mission
from seasnake.mission.world import resolve_terrain
from seasnake.paths import REPO_DIR
from seasnake.mission.spec import load_mission, parse_mission


@pytest.fixture(scope="module")
def demo():
    spec = load_mission(REPO_DIR / "missions" / "demo_wall_mapping.yaml")
    return spec, resolve_terrain(spec, REPO_DIR)


def with_current(spec, **current):
    return spec.model_copy(update={"current": spec.current.model_copy(update=current)})


def inward_deg(world) -> float:
    n = world.sidecar.wall.outward_normal_ned
    return math.degrees(math.atan2(-n[1], -n[0])) % 360.0


def test_demo_wall_with_0_2_m_s_across_the_wall_plans_without_error(robot, demo):
    spec, world = demo
    s = with_current(spec, speed_m_s=0.2, direction_horizontal_deg=inward_deg(world))
    plan = plan_mission(s, world, robot)
    assert plan.warnings == ()
    (check,) = check_currents(s, plan.segments, robot)
    # link 3 runs along the wall, so a current toward the wall is broadside (from port)
    assert check.relative_deg == pytest.approx(90.0, abs=1.0)
    assert check.level == "ok" and check.limit_m_s > 0.5


def test_1_5_m_s_across_the_wall_is_refused_with_the_envelope_figure(robot, demo):
    spec, world = demo
    s = with_current(spec, speed_m_s=1.5, direction_horizontal_deg=inward_deg(world))
    (check,) = check_currents(s, plan_mission(with_current(spec, speed_m_s=0.0), world, robot).segments, robot)
    with pytest.raises(MissionRunError) as exc:
        plan_mission(s, world, robot)
    msg = str(exc.value)
    assert msg.startswith("segments[0] (wall_mapping):")
    assert "1.50 m/s" in msg and f"{check.limit_m_s:.2f} m/s" in msg
    assert check.level == "error" and check.limit_m_s < 1.5


def test_design_current_is_mean_plus_two_std_horizontal(demo):
    spec, _ = demo
    s = with_current(spec, speed_m_s=0.3, std_m_s=0.05, direction_horizontal_deg=-90.0, direction_vertical_deg=60.0)
    speed, direction = design_current(s)
    assert speed == pytest.approx(0.4 * 0.5) and direction == pytest.approx(270.0)


def joystick(current: dict, **kw) -> dict:
    return {
        "version": 1, "sensor_noise": False, "start": {"position_ned_m": [0, 0, 20], "yaw_deg": 30.0}, "current": current,
        "segments": [{"type": "joystick", "duration_s": 2.0}], **kw,
    }


def test_a_current_near_the_limit_is_a_warning_in_the_run_events_and_summary(robot):
    env = DEFAULT_CACHE.get(robot, "straight", ())
    # broadside to the start heading (link 3 = head heading 30 deg in the straight shape)
    limit = env.current_limit(90.0)
    spec = parse_mission(joystick({"speed_m_s": 0.9 * limit, "direction_horizontal_deg": 120.0}))
    res = run_mission(spec, robot=robot)
    assert res.ok, res.reason
    assert len(res.plan.warnings) == 1 and res.plan.warnings[0][0] == 0
    warns = [e for e in res.recording.events if e.kind == "warning"]
    assert len(warns) == 1 and warns[0].t_s == 0.0 and warns[0].segment == 0
    assert "within 20%" in warns[0].message and f"{limit:.2f} m/s" in warns[0].message
    assert warns[0].message in res.summary["warnings"]
    # below 80% of the limit: no warning; the same current from ahead (axial) is far inside
    quiet = parse_mission(joystick({"speed_m_s": (WARN_SHARE - 0.05) * limit, "direction_horizontal_deg": 120.0}))
    assert plan_mission(quiet, resolve_terrain(quiet), robot).warnings == ()
    ahead = parse_mission(joystick({"speed_m_s": 0.9 * limit, "direction_horizontal_deg": 210.0}))
    assert plan_mission(ahead, resolve_terrain(ahead), robot).warnings == ()


def test_failed_thrusters_and_shape_select_the_envelope(robot):
    # the U-shape envelope is smaller broadside than the straight one: a current the straight
    # robot holds is refused in U shape
    u = DEFAULT_CACHE.get(robot, "U", (7,))
    straight = DEFAULT_CACHE.get(robot, "straight", (7,))
    v = 0.5 * (u.current_limit(90.0) + straight.current_limit(90.0))
    assert u.current_limit(90.0) < v < straight.current_limit(90.0)
    cur = {"speed_m_s": v, "direction_horizontal_deg": 90.0}
    ok = parse_mission(joystick(cur, failed_thrusters=[7], start={"position_ned_m": [0, 0, 20]}))
    plan_mission(ok, resolve_terrain(ok), robot)
    bad = parse_mission(joystick(cur, failed_thrusters=[7], body_shape="U", start={"position_ned_m": [0, 0, 20], "pitch_deg": -90.0}))
    with pytest.raises(MissionRunError, match=r"segments\[0\] \(joystick\).*shape U, failed thrusters T7"):
        plan_mission(bad, resolve_terrain(bad), robot)
