"""Planning against the flight envelope (issue 10, item 5): can the robot hold the mission's
current in the shape and at the headings each segment flies?

The design current is the mean speed plus two standard deviations of the Gauss-Markov
process (eq. 2.73), its horizontal part (x cos of the vertical inclination), flowing toward
``direction_horizontal_deg``. For each segment the shapes it flies and the headings of the
level middle link 3 (the envelope's frame) are taken from the plan:

- joystick: the shape(s) of the body_shape / joint_schedule over the segment's nominal window,
  at the heading of the mission's start pose (a joystick segment has no path);
- waypoints: the horizontal tangents of the legs (LOS steers the head along them; link 3 is
  turned from the head by the shape's yaw joints);
- transit: every heading (the OMPL path is planned at run time);
- lawnmower: the horizontal tangents of the lines and legs (link 3 held along them), in the
  survey shape unless the mission gives one;
- wall_mapping: link 3 along the wall (the horizontal tangent of the face, ``along_wall_rotation``);
- pipeline: the control-link attitude of the pipeline reference sampled every second over both
  passes and the turn (link 3 across the pipe), in the pipeline shape.

A current above the envelope's limit for a heading is an error; above ``WARN_SHARE`` of it a
warning (within 20% of the limit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from seasnake.control.envelope import DEFAULT_CACHE, EnvelopeCache, FlightEnvelope, shape_from_joints
from seasnake.robot.quaternion import matrix_from_wxyz, wxyz_from_rpy

WARN_SHARE = 0.8
"""A current above this share of the envelope's limit gets a planning warning."""

ALL_HEADINGS_DEG = tuple(float(a) for a in range(0, 360, 10))


@dataclass(frozen=True)
class SegmentFlight:
    """What a segment flies: a shape (n_joints,) rad and the link-3 headings, deg (NED)."""

    q_joints: np.ndarray
    headings_deg: tuple[float, ...]


@dataclass(frozen=True)
class CurrentCheck:
    """The worst (shape, heading) of one segment against the design current."""

    index: int
    segment: str  # "segments[0] (wall_mapping)"
    level: str  # "ok" | "warning" | "error"
    current_m_s: float  # design current, horizontal part
    direction_deg: float  # NED direction it flows toward
    heading_deg: float  # link-3 heading of the worst case, NED
    relative_deg: float  # current direction relative to link 3 (0 forward, 90 starboard)
    limit_m_s: float  # the envelope's holdable current there
    envelope: FlightEnvelope

    @property
    def share(self) -> float:
        return self.current_m_s / self.limit_m_s if self.limit_m_s > 0 else math.inf

    @property
    def message(self) -> str:
        env = self.envelope
        shape = env.shape if isinstance(env.shape, str) else "[" + ", ".join(f"{a:g}" for a in env.shape) + "] deg"
        failed = ", ".join(f"T{k}" for k in env.failed) or "none"
        what = "exceeds" if self.level == "error" else "is within 20% of"
        return (
            f"the design current {self.current_m_s:.2f} m/s toward {self.direction_deg:.0f} deg (mean + 2 std, "
            f"horizontal) {what} what the robot can hold ({self.share:.0%} of it): the flight envelope gives "
            f"{self.limit_m_s:.2f} m/s for a "
            f"current {self.relative_deg:.0f} deg relative to link 3 (heading {self.heading_deg:.0f} deg; shape "
            f"{shape}, failed thrusters {failed}, {env.profile} profile, {env.margin:.0%} thrust margin)"
        )


def design_current(spec) -> tuple[float, float]:
    """(speed m/s, NED direction deg): mean + 2 std, horizontal part, of the mission's current."""
    c = spec.current
    speed = (c.speed_m_s + 2.0 * c.std_m_s) * math.cos(math.radians(c.direction_vertical_deg))
    return float(speed), float(c.direction_horizontal_deg) % 360.0


def _heading_deg(R: np.ndarray) -> float:
    x = R[:, 0]
    return math.degrees(math.atan2(x[1], x[0])) % 360.0


def _tangent_headings(points: np.ndarray | None) -> list[float]:
    if points is None or len(points) < 2:
        return []
    d = np.diff(np.asarray(points, float), axis=0)[:, :2]
    ok = np.linalg.norm(d, axis=1) > 1e-6
    return sorted({round(math.degrees(math.atan2(e, n)) % 360.0, 3) for n, e in d[ok]})


def _link3_yaw_in_head(robot, q_joints: np.ndarray) -> float:
    """deg: yaw of link 3 relative to the head's heading for the shape (yaw joints)."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q_joints=q_joints))
    R = data.oMf[robot.link_frame_ids[0]].rotation.T @ data.oMf[robot.link_frame_ids[2]].rotation
    return math.degrees(math.atan2(R[1, 0], R[0, 0]))


def _shapes_over(spec, robot, t0: float, duration_s: float) -> list[np.ndarray]:
    """The shapes of body_shape / joint_schedule active in [t0, t0 + duration]."""
    from seasnake.mission.plan import shape_angles

    out = [shape_angles(robot, spec.body_shape)]
    for c in sorted(spec.joint_schedule, key=lambda c: c.time_s):
        if c.time_s <= t0:
            out = [shape_angles(robot, c.shape)]
        elif c.time_s < t0 + max(duration_s, 0.0):
            out.append(shape_angles(robot, c.shape))
    return out


def segment_flights(spec, ps, robot, t0: float) -> list[SegmentFlight]:
    """The shapes and link-3 headings planned segment ``ps`` flies (see the module doc)."""
    from seasnake.mission.plan import survey_shape

    kind = ps.kind
    if kind == "lawnmower":
        shape = survey_shape(robot) if spec.body_shape == "straight" else _shapes_over(spec, robot, t0, 0.0)[0]
        return [SegmentFlight(shape, tuple(_tangent_headings(ps.path_ned)) or ALL_HEADINGS_DEG)]
    if kind == "pipeline":
        ref = ps.plan.ref
        ts = np.arange(0.0, ps.duration_s + 1e-9, 1.0)
        heads = sorted({round(_heading_deg(np.asarray(ref.attitude(min(t, ref.duration_s - 1e-9)))), 3) for t in ts})
        return [SegmentFlight(ps.plan.shape, tuple(heads))]
    if kind == "wall_mapping":
        from seasnake.sim.inspection import along_wall_rotation

        h = round(_heading_deg(along_wall_rotation(ps.plan.inward)), 3)
        return [SegmentFlight(q, (h,)) for q in _shapes_over(spec, robot, t0, 0.0)]
    shapes = _shapes_over(spec, robot, t0, ps.duration_s)
    if kind == "transit":
        return [SegmentFlight(q, ALL_HEADINGS_DEG) for q in shapes]
    out = []
    for q in shapes:
        if kind == "waypoints":
            off = _link3_yaw_in_head(robot, q)
            heads = tuple((h + off) % 360.0 for h in _tangent_headings(ps.path_ned)) or ALL_HEADINGS_DEG
        else:  # joystick: the start pose's link-3 heading
            from seasnake.control.envelope import link_in_head

            st = spec.start
            R_WH = matrix_from_wxyz(wxyz_from_rpy(math.radians(st.roll_deg), math.radians(st.pitch_deg), math.radians(st.yaw_deg)))
            heads = (round(_heading_deg(R_WH @ link_in_head(robot, q).rotation), 3),)
        out.append(SegmentFlight(q, heads))
    return out


def check_segment(spec, ps, robot, t0: float, cache: EnvelopeCache = DEFAULT_CACHE) -> CurrentCheck | None:
    """The worst case of segment ``ps`` against the design current (None: no current)."""
    speed, direction = design_current(spec)
    if speed <= 0.0:
        return None
    worst = None
    for flight in segment_flights(spec, ps, robot, t0):
        env = cache.get(robot, shape_from_joints(robot, flight.q_joints), tuple(spec.failed_thrusters))
        for h in flight.headings_deg:
            rel = (direction - h) % 360.0
            lim = float(env.current_limit(rel))
            share = speed / lim if lim > 0 else math.inf
            if worst is None or share > worst[0]:
                worst = (share, h, rel, lim, env)
    share, h, rel, lim, env = worst
    level = "error" if share > 1.0 else "warning" if share > WARN_SHARE else "ok"
    return CurrentCheck(ps.index, ps.name, level, speed, direction, h, rel, lim, env)


def check_currents(spec, segments, robot, cache: EnvelopeCache = DEFAULT_CACHE) -> list[CurrentCheck]:
    """One CurrentCheck per planned segment (none when the mission has no current); a
    segment's nominal start is the sum of the planned durations before it."""
    out, t0 = [], 0.0
    for ps in segments:
        c = check_segment(spec, ps, robot, t0, cache)
        if c is not None:
            out.append(c)
        t0 += ps.duration_s
    return out
