"""Flight envelope: the highest steady speed through the water, and the highest current the
robot can hold, per horizontal direction relative to the body (issue 10, item 5).

A steady horizontal translation at relative velocity v_r (no rotation, joints still) is in
equilibrium when the thrusters balance the base rows of the equations of motion (eq. 2.76,
zeta_dot = 0):

    B6(q) u = -f_base(q, v_r),    u_min,j (1 - m) <= u_j <= u_max,j (1 - m),  u_j = 0 if j failed,

where f_base (6,) collects, on the BODY frame, the drag (strip cross-flow, axial, linear), the
added-mass Kirchhoff terms (the Munk moment v_r x M_A v_r of each slender link) and the
restoring forces of the pose (in U shape the end links' unequal weights give a pitch moment,
thesis eq. 4.3); the joint rows are carried by the joint motors. m is the margin (0.1 keeps
10% of both the forward and the reverse limit for control). Feasibility is decided by the
bounded allocation (``control.allocation.allocate_bounded``): its wrench residual must be tiny
relative to the wrench.

Frames: the robot's horizontal frame is the frame of the middle link 3 held level (it is level
in both the straight and the U shape, and the pose controllers hold it so), heading 0. A
direction psi is measured in that frame from its x axis toward starboard: 0 deg forward along
link 3, 90 deg starboard. ``speed_m_s[k]``: the highest speed at which the robot can move
through still water toward ``directions_deg[k]``; ``current_m_s[k]``: the highest current
flowing toward ``directions_deg[k]`` the robot can hold station in, which is the same balance
with the robot moving the other way through the water:

    current_held(psi) = speed_through_water(psi + 180 deg).

Per direction the speed is found by a scan (every ``scan_step_m_s``) for the first speed that
is not attainable, then bisection to ``tol_m_s``: the limit is the highest speed below which
every speed is attainable (a robot has to pass through them to get there), capped at
``cap_m_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from seasnake.control.allocation import allocate_bounded
from seasnake.physics import kernel
from seasnake.robot.model import RobotModel

DEFAULT_MARGIN = 0.1
"""Share of each thruster's forward and reverse limit kept for control (the issue's 10%)."""

DEFAULT_CAP_M_S = 3.0
"""The search stops here: a limit equal to it means "at least"."""

FEASIBILITY_RTOL = 1e-5
"""A wrench is attainable when the bounded allocation's residual is below this share of it."""

SHAPES = ("straight", "U")


def shape_joints(robot: RobotModel, shape) -> np.ndarray:
    """(n_joints,) rad: 'straight', 'U' (SPEC's U-shape) or n_joints angles in DEGREES."""
    if isinstance(shape, str):
        if shape == "straight":
            return np.asarray(robot.straight(), float)
        if shape == "U":
            return np.asarray(robot.u_shape(), float)
        raise ValueError(f"shape must be 'straight', 'U' or {robot.n_joints} joint angles in deg, got {shape!r}")
    a = np.asarray(shape, float)
    if a.shape != (robot.n_joints,):
        raise ValueError(f"shape: expected {robot.n_joints} joint angles in deg, got {a.size}")
    return robot.check_joints(np.radians(a))


def shape_label(shape) -> str | tuple[float, ...]:
    """The shape as stored in an envelope: 'straight', 'U' or a tuple of angles (deg)."""
    return shape if isinstance(shape, str) else tuple(float(x) for x in shape)


def parse_shape(text: str, n_joints: int = 8) -> str | tuple[float, ...]:
    """A shape from text (CLI, query string): 'straight', 'U' (either case) or ``n_joints``
    comma-separated joint angles in deg [pitch1, yaw1, ...]. ValueError says what is wrong."""
    t = str(text).strip()
    if t.lower() == "straight":
        return "straight"
    if t.lower() == "u":
        return "U"
    parts = [p for p in t.replace(" ", "").split(",") if p != ""]
    try:
        angles = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"shape must be 'straight', 'U' or {n_joints} comma-separated joint angles in deg, got {text!r}") from None
    if len(angles) != n_joints:
        raise ValueError(f"shape: expected {n_joints} comma-separated joint angles in deg, got {len(angles)} in {text!r}")
    if not all(math.isfinite(a) for a in angles):
        raise ValueError(f"shape: joint angles must be finite, got {text!r}")
    return angles


def shape_from_joints(robot: RobotModel, q_joints: np.ndarray) -> str | tuple[float, ...]:
    """The label of a shape given in rad: 'straight', 'U', else the angles in deg (rounded to
    1e-6 deg, so that equal shapes share a cache entry)."""
    q = np.asarray(q_joints, float)
    if np.allclose(q, robot.straight(), atol=1e-9):
        return "straight"
    if np.allclose(q, robot.u_shape(), atol=1e-9):
        return "U"
    return tuple(float(x) for x in np.round(np.degrees(q), 6))


def link_in_head(robot: RobotModel, q_joints: np.ndarray, link: int = 3) -> pin.SE3:
    """X_HL: pose of link ``link`` (1-based) in the head frame for the shape ``q_joints``."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.configuration(q_joints=q_joints))
    return data.oMf[robot.link_frame_ids[0]].actInv(data.oMf[robot.link_frame_ids[link - 1]])


def level_configuration(robot: RobotModel, q_joints: np.ndarray, heading_rad: float = 0.0, link: int = 3) -> np.ndarray:
    """(nq,) configuration with link ``link`` level (no roll, no pitch) at ``heading_rad``
    (NED, 0 = north), its centre at the origin: R_WH = R_z(heading) R_HL^T."""
    X_HL = link_in_head(robot, q_joints, link)
    R_WL = pin.rpy.rpyToMatrix(0.0, 0.0, heading_rad)
    R_WH = R_WL @ X_HL.rotation.T
    p_WH = -R_WH @ X_HL.translation
    qq = pin.Quaternion(R_WH)
    return robot.configuration(p_WH, np.array([qq.w, qq.x, qq.y, qq.z]), q_joints)


@dataclass(frozen=True)
class SteadyBalance:
    """The steady equilibrium problem of one robot in one pose (built once, evaluated often).

    q: (nq,) configuration with link 3 level, heading 0 (the robot's horizontal frame = NED);
    B6: (6, r) thrust configuration on the BODY frame; u_max, u_min: (r,) N limits with the
    margin applied; alive: (r,) bool."""

    q: np.ndarray
    B6: np.ndarray
    u_max: np.ndarray
    u_min: np.ndarray
    alive: np.ndarray
    _args: tuple = field(repr=False)
    _R_WH: np.ndarray = field(repr=False)

    @staticmethod
    def create(robot: RobotModel, q_joints: np.ndarray, failed=(), margin: float = DEFAULT_MARGIN) -> "SteadyBalance":
        if not 0.0 <= margin < 1.0:
            raise ValueError(f"margin must be in [0, 1), got {margin!r}")
        spec = robot.spec
        alive = np.ones(spec.n_thrusters, bool)
        for k in failed:
            if not 0 <= int(k) < spec.n_thrusters:
                raise ValueError(f"failed thruster {k} is not in 0..{spec.n_thrusters - 1}")
            alive[int(k)] = False
        q = level_configuration(robot, q_joints)
        args = kernel.ChainArrays.from_model(robot).as_tuple()
        _, _, B6 = kernel.control_terms(q, np.zeros(6), *args)
        R_WH = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        return SteadyBalance(
            q, np.ascontiguousarray(B6), (1.0 - margin) * spec.max_thrust_n, (1.0 - margin) * spec.min_thrust_n,
            alive, args, R_WH,
        )

    def wrench(self, v_r_h: np.ndarray) -> np.ndarray:
        """(6,) N, N m: the BODY wrench the thrusters must give to hold a steady relative
        velocity v_r_h (3,) m/s of the robot through the water, in the horizontal frame."""
        nv = self.q.shape[0] - 1
        zeta = np.zeros(nv)
        zeta[:3] = self._R_WH.T @ np.asarray(v_r_h, float)
        _, rhs, _, _ = kernel.eom_terms(
            self.q, zeta, np.zeros(self.B6.shape[1]), np.zeros(nv - 6), np.zeros(3), *self._args, True
        )
        return -rhs[:6]

    def attainable(self, tau: np.ndarray) -> bool:
        """Whether B6 u = tau has a solution within the (margined) limits."""
        res = allocate_bounded(self.B6, tau, self.u_max, self.alive, eps=1e-10, u_min=self.u_min)
        return float(np.linalg.norm(res.error)) <= FEASIBILITY_RTOL * float(np.linalg.norm(tau))

    def attainable_at(self, speed_m_s: float, direction_rad: float) -> bool:
        v = speed_m_s * np.array([math.cos(direction_rad), math.sin(direction_rad), 0.0])
        return self.attainable(self.wrench(v))

    def max_speed(self, direction_rad: float, cap_m_s: float = DEFAULT_CAP_M_S, scan_step_m_s: float = 0.05,
                  tol_m_s: float = 1e-3) -> float:
        """m/s: the highest speed toward ``direction_rad`` (horizontal frame) below which every
        speed is attainable; 0 when even rest is not (the restoring wrench exceeds the limits)."""
        if not self.attainable_at(0.0, direction_rad):
            return 0.0
        lo = 0.0
        hi = None
        n = int(math.ceil(cap_m_s / scan_step_m_s))
        for k in range(1, n + 1):
            s = min(cap_m_s, k * scan_step_m_s)
            if self.attainable_at(s, direction_rad):
                lo = s
            else:
                hi = s
                break
        if hi is None:
            return cap_m_s
        while hi - lo > tol_m_s:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.attainable_at(mid, direction_rad) else (lo, mid)
        return lo


def _wrap_deg(a) -> np.ndarray:
    return np.mod(np.asarray(a, float), 360.0)


@dataclass(frozen=True, eq=False)
class FlightEnvelope:
    """The envelope of one robot, shape, set of failed thrusters and damping profile.

    directions_deg: (n,) relative horizontal directions, deg in [0, 360), 0 = forward along
    link 3, 90 = starboard; speed_m_s: (n,) highest steady speed through the water moving
    toward each direction; current_m_s: (n,) highest current flowing toward each direction
    that the robot can hold station in (= speed_m_s at the opposite direction). Values equal
    to ``cap_m_s`` mean "at least". margin: share of the thrust limits kept for control."""

    robot: str
    directions_deg: np.ndarray
    speed_m_s: np.ndarray
    current_m_s: np.ndarray
    shape: str | tuple[float, ...]
    failed: tuple[int, ...]
    profile: str
    margin: float
    cap_m_s: float

    def _interp(self, values: np.ndarray, direction_deg) -> np.ndarray | float:
        out = np.interp(_wrap_deg(direction_deg), self.directions_deg, values, period=360.0)
        return float(out) if np.ndim(out) == 0 else out

    def current_limit(self, direction_deg) -> np.ndarray | float:
        """m/s: the holdable current flowing toward ``direction_deg`` (relative to link 3,
        scalar or array), linearly interpolated around the circle."""
        return self._interp(self.current_m_s, direction_deg)

    def speed_limit(self, direction_deg) -> np.ndarray | float:
        """m/s: the highest steady speed through the water toward ``direction_deg``."""
        return self._interp(self.speed_m_s, direction_deg)

    @property
    def min_current_m_s(self) -> float:
        """The current the robot holds from every direction of the table."""
        return float(np.min(self.current_m_s))

    def as_dict(self) -> dict:
        """JSON-ready: the table rows and what it was computed for."""
        return {
            "robot": self.robot,
            "shape": self.shape if isinstance(self.shape, str) else list(self.shape),
            "failed_thrusters": list(self.failed),
            "profile": self.profile,
            "margin": self.margin,
            "cap_m_s": self.cap_m_s,
            "frame": "directions relative to the level middle link 3: 0 deg forward, 90 deg starboard",
            "min_current_m_s": self.min_current_m_s,
            "rows": [
                {"direction_deg": float(d), "speed_m_s": float(s), "current_m_s": float(c)}
                for d, s, c in zip(self.directions_deg, self.speed_m_s, self.current_m_s)
            ],
        }


def default_directions(step_deg: float = 10.0) -> np.ndarray:
    """(n,) deg: 0, step, ... below 360."""
    if not (step_deg > 0 and 360.0 / step_deg == round(360.0 / step_deg)):
        raise ValueError(f"direction step must divide 360 deg, got {step_deg!r}")
    return np.arange(0.0, 360.0, step_deg)


def flight_envelope(
    robot: RobotModel,
    shape="straight",
    failed=(),
    directions_deg=None,
    margin: float = DEFAULT_MARGIN,
    cap_m_s: float = DEFAULT_CAP_M_S,
    tol_m_s: float = 1e-3,
) -> FlightEnvelope:
    """The FlightEnvelope of ``robot`` (its spec's damping profile) in ``shape`` ('straight',
    'U' or n_joints angles in deg) with the thrusters ``failed`` dead, at ``directions_deg``
    (default every 10 deg; relative to link 3, see the module docstring)."""
    q_j = shape_joints(robot, shape)
    failed = tuple(sorted({int(k) for k in failed}))
    dirs = default_directions() if directions_deg is None else np.unique(_wrap_deg(directions_deg))
    if dirs.size == 0:
        raise ValueError("directions_deg: at least one direction is needed")
    balance = SteadyBalance.create(robot, q_j, failed, margin)
    both = np.unique(np.round(np.concatenate([dirs, _wrap_deg(dirs + 180.0)]), 9))
    speed_at = {float(d): balance.max_speed(math.radians(d), cap_m_s, tol_m_s=tol_m_s) for d in both}
    key = lambda d: float(np.round(d, 9))  # noqa: E731
    speed = np.array([speed_at[key(d)] for d in dirs])
    current = np.array([speed_at[key(np.mod(d + 180.0, 360.0))] for d in dirs])
    return FlightEnvelope(
        robot=robot.spec.name, directions_deg=dirs, speed_m_s=speed, current_m_s=current, shape=shape_label(shape),
        failed=failed, profile=robot.spec.hydrodynamics.profile, margin=float(margin), cap_m_s=float(cap_m_s),
    )


class EnvelopeCache:
    """Envelopes computed once per (robot spec, shape, failed thrusters, margin, directions):
    the spec carries the damping profile. Thread-safe; ``get`` computes on a miss."""

    def __init__(self, max_entries: int = 64):
        import threading

        self._lock = threading.Lock()
        self._entries: dict = {}
        self.max_entries = int(max_entries)

    def get(self, robot: RobotModel, shape="straight", failed=(), margin: float = DEFAULT_MARGIN,
            step_deg: float = 10.0) -> FlightEnvelope:
        label = shape_label(shape)
        key = (robot.spec, label, tuple(sorted({int(k) for k in failed})), float(margin), float(step_deg))
        with self._lock:
            hit = self._entries.get(key)
        if hit is not None:
            return hit
        env = flight_envelope(robot, shape, key[2], default_directions(step_deg), margin)
        with self._lock:
            if len(self._entries) >= self.max_entries:
                self._entries.pop(next(iter(self._entries)))
            self._entries[key] = env
        return env

    def __len__(self) -> int:
        return len(self._entries)


DEFAULT_CACHE = EnvelopeCache()
"""The process's envelope cache (mission planning and the CLI use it)."""
