"""A waypoint polyline travelled at constant speed: the time-parametrised reference that the
inspection patterns (wall lines, pipeline track) hand to the pose controller."""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from seasnake.guidance.errors import GuidanceError


@dataclass(frozen=True)
class PolylineTrajectory:
    """points_n: (K, 3) NED waypoints (m); speed_m_s: constant speed along the polyline."""

    points_n: np.ndarray
    speed_m_s: float
    segment: str = "trajectory"
    # Computed once: ``at`` runs every control step and must not grow with the waypoint count.
    _cum: np.ndarray = field(init=False, repr=False, compare=False)  # (K,) arc length at each point, m
    _cum_list: list = field(init=False, repr=False, compare=False)  # the same as floats, for bisect
    _leg: np.ndarray = field(init=False, repr=False, compare=False)  # (K-1, 3) P[k+1] - P[k], m
    _leg_m: np.ndarray = field(init=False, repr=False, compare=False)  # (K-1,) cum[k+1] - cum[k], m
    _vel: np.ndarray = field(init=False, repr=False, compare=False)  # (K-1, 3) leg / length * speed, m/s
    # [k]: the leg of the last call, tried first (any value gives the same result: it is checked)
    _hint: list = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        P = np.asarray(self.points_n, float)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) < 2:
            raise GuidanceError(self.segment, "points_n", P.shape, "needs at least two (n, e, d) points")
        if not np.all(np.isfinite(P)):
            raise GuidanceError(self.segment, "points_n", "NaN", "waypoints must be finite")
        if not (np.isfinite(self.speed_m_s) and self.speed_m_s > 0):
            raise GuidanceError(self.segment, "speed_m_s", self.speed_m_s, "must be > 0")
        object.__setattr__(self, "points_n", P)
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        leg, leg_m = P[1:] - P[:-1], cum[1:] - cum[:-1]
        object.__setattr__(self, "_cum", cum)
        object.__setattr__(self, "_cum_list", cum.tolist())
        object.__setattr__(self, "_leg", leg)
        object.__setattr__(self, "_leg_m", leg_m)
        # a repeated waypoint makes a zero-length leg, which ``at`` never lands on
        unit = np.divide(leg, leg_m[:, None], out=np.zeros_like(leg), where=leg_m[:, None] > 0)
        object.__setattr__(self, "_vel", unit * self.speed_m_s)
        object.__setattr__(self, "_hint", [0])

    @property
    def cumulative_m(self) -> np.ndarray:
        """(K,) m: arc length at each waypoint (read-only view)."""
        view = self._cum.view()
        view.flags.writeable = False
        return view

    @property
    def length_m(self) -> float:
        return float(self.cumulative_m[-1])

    @property
    def duration_s(self) -> float:
        return self.length_m / self.speed_m_s

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(p_n (3,) m, v_n (3,) m/s) at time t s (held at the end, v = 0, after the last point).

        O(1) when t falls on the last call's leg or the next (a control loop's steps), else
        O(log K): a bisection of the cached arc lengths (a Python list: bisect on floats costs
        less than numpy's dispatch for one value); then one leg's cached terms. The leg found
        is the unique k with cum[k] <= s < cum[k + 1] either way.
        """
        s = self.speed_m_s * max(t, 0.0)
        cum = self._cum_list
        if s >= cum[-1]:
            return self.points_n[-1].copy(), np.zeros(3)
        k = self._hint[0]
        if not cum[k] <= s < cum[k + 1]:
            if k + 2 < len(cum) and cum[k + 1] <= s < cum[k + 2]:
                k += 1
            else:
                k = bisect.bisect_right(cum, s) - 1
            self._hint[0] = k
        return self.points_n[k] + self._leg[k] * ((s - cum[k]) / self._leg_m[k]), self._vel[k].copy()


DOWN_N = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class BodyTrack:
    """The reference of a body link that carries a camera along a camera path: a seabed survey
    flown with the head pitched down while the body stays level.

    camera: the camera path (PolylineTrajectory, NED m). offset_F: (3,) camera position in the
    control link's frame (x forward, z down), m, fixed by the held shape. window_s: the link's
    heading follows the horizontal chord of the camera path over t +- window_s, so the 90 deg
    corners of a lawnmower become turns of about 2 window_s instead of steps.
    ``at(t)`` -> (control-link centre (3,), velocity (3,)); ``attitude(t)`` -> (3, 3) rotation
    of the control link in NED (x along the heading, level, z down)."""

    camera: PolylineTrajectory
    offset_F: np.ndarray
    window_s: float = 6.0

    @property
    def duration_s(self) -> float:
        return self.camera.duration_s

    def attitude(self, t: float) -> np.ndarray:
        a, _ = self.camera.at(t - self.window_s)
        b, _ = self.camera.at(t + self.window_s)
        x = b - a
        x[2] = 0.0
        if np.linalg.norm(x) < 1e-9:  # path ends or a vertical leg: keep the first leg's heading
            x = self.camera.points_n[-1] - self.camera.points_n[0]
            x[2] = 0.0
        x /= np.linalg.norm(x)
        return np.column_stack([x, np.cross(DOWN_N, x), DOWN_N])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        p, v = self.camera.at(t)
        return p - self.attitude(t) @ np.asarray(self.offset_F, float), v
