"""Collision-free transits of the straight-shaped robot between two head poses (OMPL).

Planning sees the world only through a predicate ``is_valid(q) -> bool`` on the Pinocchio
configuration (nq,) of the straight robot (``RobotModel.configuration``); callers pass e.g.
``lambda q: collider.is_valid(q, margin_m)``. This module imports neither coal nor fcl nor
``seasnake.world.collision`` (a test parses its imports).

State space: R^3 x SO(2) x [-pi/2, pi/2], a head pose ``[n, e, d, yaw, pitch]`` (NED m, rad;
attitude R = Rz(yaw) Ry(pitch), roll 0). Roll is left out on purpose: the straight robot's
collision volume is a chain of capsules on one axis, symmetric about it, so roll changes
nothing a validity check could see; one dimension fewer makes sampling cheaper.

Metric and resolution: the compound distance is ``|dp| + L |dyaw| + L |dpitch|`` (subspace
weights L, the robot length), an upper bound on how far any point of the robot moves between two
poses: it rotates about the head centre, no point of it is farther than L from there, and the
rotation angle between Rz(y1) Ry(p1) and Rz(y2) Ry(p2) is at most |dyaw| + |dpitch|. A motion
is checked at n = ceil(distance / resolution_m) equal steps (this module's motion validator;
OMPL's default one would step every subspace at a fraction of its own extent, over-checking by
up to ~2x here), so between consecutive checked states no point of the robot moves more than
``resolution_m``, and along the continuous motion the clearance is at most ``resolution_m / 2``
below that of the nearer checked state: ask for ``margin >= wanted clearance + resolution_m/2``.
The returned path is interpolated at exactly the checked states, and every one of them is
checked again with ``is_valid`` before returning.

Determinism: ``ompl.util.RNG.setSeed(seed + 1)`` before anything of OMPL's is built resets
OMPL's seed generator, so every sampler and the path simplifier draw the same numbers again
(verified: two runs with one seed give bit-identical paths; OMPL logs a spurious "already
started" error on reseeding, silenced here). RRTConnect is single-threaded and stops at its
first exact solution, and the simplification (``PathSimplifier.simplifyMax``) runs to
convergence without a clock, so the path depends on the seed only, never on timing. The
time limit bounds the search alone: a query that needs longer than ``time_limit_s`` raises
NoPathError, and a query close to that limit can succeed or fail depending on machine load.

Not thread-safe in OMPL: the seed generator and the log level are process-global; calls are
serialised by a module lock so that concurrent callers still get reproducible paths.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from seasnake.errors import SeasnakeError, require_finite
from seasnake.robot import RobotModel, build_model, eely500

PLANNER = "RRTConnect"
_LOCK = threading.Lock()


class NoPathError(SeasnakeError, ValueError):
    """No collision-free transit was found (or the request cannot have one)."""


class PlanningRequestError(SeasnakeError, ValueError):
    """A malformed planning request (pose shape, bounds, limits); the message names the field."""


class InvalidEndpointError(NoPathError):
    """The start or the goal pose itself fails the validity predicate; ``which`` names it."""

    def __init__(self, which: str, pose: np.ndarray, detail: str):
        self.which = which
        super().__init__(f"{which} pose {np.round(pose, 4).tolist()} [n, e, d, yaw, pitch]: {detail}")


@dataclass(frozen=True)
class TransitPath:
    """A planned transit of the straight robot.

    poses: (K, 7) head poses [n, e, d, qw, qx, qy, qz] (NED m, unit quaternion), first = start,
    last = goal; between consecutive poses no point of the robot moves more than the
    resolution. length_m: head travel (polyline length of the positions, m).
    planning_time_s: search + simplification + interpolation wall time (s). planner: OMPL name.
    """

    poses: np.ndarray
    length_m: float
    planning_time_s: float
    planner: str


def head_quaternion(yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """(4,) unit quaternion wxyz of R = Rz(yaw) Ry(pitch) (zyx Euler with roll 0):
    q = q_z(yaw) * q_y(pitch)."""
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    return np.array([cy * cp, -sy * sp, cy * sp, sy * cp])


def pose_to_configuration(robot: RobotModel, pose: np.ndarray) -> np.ndarray:
    """(nq,) configuration of the straight robot at head pose [n, e, d, yaw, pitch]."""
    return robot.configuration(pose[:3], head_quaternion(pose[3], pose[4]))


@lru_cache(maxsize=1)
def _default_robot() -> RobotModel:
    return build_model(eely500())


def _check_pose(name: str, pose, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (5,):
        raise PlanningRequestError(f"{name}: expected a head pose [n, e, d, yaw, pitch] of shape (5,), got {pose.shape}")
    require_finite(name, pose)
    out = (pose[:3] < lo) | (pose[:3] > hi)
    if out.any():
        axis = "ned"[int(np.flatnonzero(out)[0])]
        raise PlanningRequestError(
            f"{name}: head position {pose[:3].tolist()} is outside the bounds [{lo.tolist()}, {hi.tolist()}] "
            f"(axis {axis})"
        )
    if abs(pose[4]) > np.pi / 2:
        raise PlanningRequestError(f"{name}: pitch {np.degrees(pose[4]):.2f} deg is beyond +-90 deg")
    pose = pose.copy()
    pose[3] = (pose[3] + np.pi) % (2 * np.pi) - np.pi  # OMPL's SO(2) range [-pi, pi)
    return pose


def _state_space(lo: np.ndarray, hi: np.ndarray, reach_m: float) -> ob.CompoundStateSpace:
    space = ob.CompoundStateSpace()
    position = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for k in range(3):
        bounds.setLow(k, float(lo[k]))
        bounds.setHigh(k, float(hi[k]))
    position.setBounds(bounds)
    pitch = ob.RealVectorStateSpace(1)
    pitch_bounds = ob.RealVectorBounds(1)
    pitch_bounds.setLow(-np.pi / 2)
    pitch_bounds.setHigh(np.pi / 2)
    pitch.setBounds(pitch_bounds)
    space.addSubspace(position, 1.0)
    space.addSubspace(ob.SO2StateSpace(), reach_m)
    space.addSubspace(pitch, reach_m)
    return space


def _steps(space: ob.CompoundStateSpace, a, b, resolution_m: float) -> int:
    """Equal steps of a motion a -> b so that no point of the robot moves more than the resolution."""
    return max(1, int(np.ceil(space.distance(a, b) / resolution_m)))


class _MotionValidator(ob.MotionValidator):
    """Checks a motion at ``_steps`` equal steps, the end state first, then the intermediate
    states in bisection order (an invalid motion is usually rejected after few checks).
    The start state is valid by OMPL's contract and is not checked again."""

    def __init__(self, si, space, state_valid, resolution_m: float):
        super().__init__(si)
        self._space = space
        self._valid = state_valid
        self._resolution_m = resolution_m
        self._tmp = space.allocState()

    def checkMotion(self, s1, s2, *last_valid) -> bool:  # noqa: N802 (OMPL's name)
        if last_valid:  # OMPL's (s1, s2, lastValid) overload: no planner used here calls it
            raise NotImplementedError("checkMotion with lastValid is not supported")
        if not self._valid(s2):
            return False
        n = _steps(self._space, s1, s2, self._resolution_m)
        spans = [(1, n - 1)]
        while spans:
            lo, hi = spans.pop(0)
            if lo > hi:
                continue
            mid = (lo + hi) // 2
            self._space.interpolate(s1, s2, mid / n, self._tmp)
            if not self._valid(self._tmp):
                return False
            spans.append((lo, mid - 1))
            spans.append((mid + 1, hi))
        return True


def _read(state) -> np.ndarray:
    return np.array([state[0][0], state[0][1], state[0][2], state[1].value, state[2][0]])


def _write(state, pose: np.ndarray) -> None:
    state[0][0], state[0][1], state[0][2] = float(pose[0]), float(pose[1]), float(pose[2])
    state[1].value = float(pose[3])
    state[2][0] = float(pose[4])


def plan_transit(
    start,
    goal,
    is_valid: Callable[[np.ndarray], bool],
    bounds_min,
    bounds_max,
    *,
    robot: RobotModel | None = None,
    time_limit_s: float = 2.0,
    seed: int = 0,
    resolution_m: float = 0.1,
) -> TransitPath:
    """Plan a transit of the straight robot from ``start`` to ``goal`` (module docstring).

    start, goal: (5,) head poses [n, e, d, yaw, pitch] (NED m, rad; |pitch| <= pi/2; yaw is
    wrapped to [-pi, pi)).
    is_valid: predicate on the (nq,) configuration of the straight robot at a pose.
    bounds_min, bounds_max: (3,) NED m, box for the head position.
    robot: the robot model (default EELY500). time_limit_s: search budget (s). seed: >= 0.
    resolution_m: largest motion of any point of the robot between checked (and returned)
    states. Raises PlanningRequestError for a malformed request, InvalidEndpointError if start
    or goal fails ``is_valid``, NoPathError if no path is found within ``time_limit_s``.
    """
    robot = _default_robot() if robot is None else robot
    lo = np.asarray(bounds_min, dtype=float)
    hi = np.asarray(bounds_max, dtype=float)
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo) & np.isfinite(hi)) or np.any(lo >= hi):
        raise PlanningRequestError(f"bounds_min {lo.tolist()} must be finite (3,) and below bounds_max {hi.tolist()} on every axis")
    start = _check_pose("start", start, lo, hi)
    goal = _check_pose("goal", goal, lo, hi)
    if not (time_limit_s > 0 and np.isfinite(time_limit_s)):
        raise PlanningRequestError(f"time_limit_s must be > 0, got {time_limit_s}")
    if not (resolution_m > 0 and np.isfinite(resolution_m)):
        raise PlanningRequestError(f"resolution_m must be > 0, got {resolution_m}")
    if not (isinstance(seed, (int, np.integer)) and 0 <= seed < 2**32 - 1):
        raise PlanningRequestError(f"seed must be an integer in [0, 2^32 - 2], got {seed!r}")

    def check(pose: np.ndarray) -> bool:
        return bool(is_valid(pose_to_configuration(robot, pose)))

    for name, pose in (("start", start), ("goal", goal)):
        if not check(pose):
            raise InvalidEndpointError(name, pose, "the robot there fails the validity predicate (collision or margin)")

    with _LOCK:
        return _plan(start, goal, check, lo, hi, robot, float(time_limit_s), int(seed), float(resolution_m))


def _plan(start, goal, check, lo, hi, robot, time_limit_s, seed, resolution_m) -> TransitPath:
    t0 = time.perf_counter()
    level = ou.getLogLevel()
    try:
        ou.setLogLevel(ou.LOG_NONE)  # reseeding logs "already started": harmless, see docstring
        ou.RNG.setSeed(seed + 1)  # OMPL ignores seed 0
        ou.setLogLevel(ou.LOG_WARN)

        space = _state_space(lo, hi, robot.spec.geometry.total_length_m)
        setup = og.SimpleSetup(space)
        failure: list[BaseException] = []

        def state_valid(state) -> bool:
            # OMPL swallows exceptions raised in the callback: keep the first and stop.
            if failure:
                return False
            try:
                return check(_read(state))
            except BaseException as exc:  # re-raised after the search
                failure.append(exc)
                return False

        setup.setStateValidityChecker(state_valid)
        si = setup.getSpaceInformation()
        si.setMotionValidator(_MotionValidator(si, space, state_valid, resolution_m))
        setup.setPlanner(og.RRTConnect(si))
        s, g = space.allocState(), space.allocState()
        _write(s, start)
        _write(g, goal)
        setup.setStartAndGoalStates(s, g)
        setup.setup()

        setup.solve(time_limit_s)
        if failure:
            # pop: a kept exception would tie its traceback (this frame, `setup`) to the
            # callback held by C++, a cycle Python's GC cannot see (nanobind reports a leak)
            raise failure.pop()
        if not setup.haveExactSolutionPath():
            raise NoPathError(
                f"no path within {time_limit_s:g} s from start {np.round(start, 4).tolist()} to goal "
                f"{np.round(goal, 4).tolist()} [n, e, d, yaw, pitch] ({PLANNER}, resolution {resolution_m:g} m)"
            )
        path = setup.getSolutionPath()
        setup.getPathSimplifier().simplifyMax(path)
        if failure:
            # pop: a kept exception would tie its traceback (this frame, `setup`) to the
            # callback held by C++, a cycle Python's GC cannot see (nanobind reports a leak)
            raise failure.pop()
        poses5 = _interpolate(space, path, resolution_m)
    finally:
        ou.setLogLevel(level)

    for k, pose in enumerate(poses5):
        if not check(pose):  # never expected: these are the states OMPL checked
            raise NoPathError(f"simplified path fails the validity predicate at state {k} of {len(poses5)}: {pose.tolist()}")
    poses = np.column_stack([poses5[:, :3], np.array([head_quaternion(y, p) for y, p in poses5[:, 3:]])])
    poses.setflags(write=False)
    length = float(np.linalg.norm(np.diff(poses[:, :3], axis=0), axis=1).sum())
    return TransitPath(poses=poses, length_m=length, planning_time_s=time.perf_counter() - t0, planner=PLANNER)


def _interpolate(space: ob.CompoundStateSpace, path, resolution_m: float) -> np.ndarray:
    """(K, 5) poses: each path segment at the states the motion validator checked."""
    out = []
    tmp = space.allocState()
    n = path.getStateCount()
    for i in range(n - 1):
        a, b = path.getState(i), path.getState(i + 1)
        steps = _steps(space, a, b, resolution_m)
        for j in range(steps):
            space.interpolate(a, b, j / steps, tmp)
            out.append(_read(tmp))
    out.append(_read(path.getState(n - 1)))
    return np.array(out)
