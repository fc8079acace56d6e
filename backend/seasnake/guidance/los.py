"""Line-of-sight (LOS) path following on straight legs between waypoints, in 3D (NED).

Pure functions with explicit state: ``los_step(params, state, path, p_n, dt)`` returns the
reference for the controllers and the next state; nothing is hidden in objects.

Frames
------
World n: NED (x north, y east, z down), metres. Each leg k runs from waypoint p_k to p_{k+1};
its path-tangential frame p_k is

    R_k = R_z(pi_h) R_y(pi_v),   pi_h = atan2(dE, dN),   pi_v = atan2(-dD, sqrt(dN^2 + dE^2))

(Fossen 2021, ch. 12 LOS: azimuth pi_h and elevation pi_v of the leg; pi_v > 0 climbs). Its
axes: t (along the leg), y_hat = (-sin pi_h, cos pi_h, 0) (horizontal, to the right of the leg)
and z_hat = t x y_hat (down for a level leg). The errors are the leg-frame coordinates

    [s, e, e_v]^T = R_k^T (p_n - p_k)

s along-track (m), e horizontal cross-track (m, > 0 right of the leg), e_v vertical-track
(m, > 0 below a level leg).

Guidance law (lookahead-based LOS, Fossen 2021 ch. 12; integral LOS of Borhaug, Pavlov and
Pettersen 2008 as given in Fossen 2021 ch. 12)

    chi_d   = pi_h - atan((e   + sigma   e_int) / Delta_h)     desired course/heading
    gamma_d = pi_v + atan((e_v + sigma_v v_int) / Delta_v)     desired flight-path angle

    d e_int/dt = Delta_h^2 e   / (Delta_h^2 + (e   + sigma   e_int)^2)     (anti-windup)
    d v_int/dt = Delta_v^2 e_v / (Delta_v^2 + (e_v + sigma_v v_int)^2)

sigma (1/s) is the integral gain; sigma = 0 is plain LOS. Near the path the integrator is a
plain integral of e (e_int in m s); far from it the factor Delta^2/(Delta^2 + (.)^2) slows
integration, which is the anti-windup of the ILOS law. Fossen writes it as
psi_d = pi_h - atan(K_p (y_e + kappa y_int)), d y_int/dt = Delta y_e / (Delta^2 + (y_e + kappa
y_int)^2): the same law with kappa = sigma Delta and y_int = e_int / Delta.

Desired velocity (relative to the water): the LOS direction expressed in the leg frame,

    v_d_n = U_d R_k [cos a cos b, sin a cos b, -sin b]^T,
    a = -atan((e + sigma e_int)/Delta_h),  b = atan((e_v + sigma_v v_int)/Delta_v)

which for a level leg (pi_v = 0) is exactly U_d [cos chi_d cos gamma_d, sin chi_d cos gamma_d,
-sin gamma_d] (Fossen's 3D kinematics). Because it is built in the leg frame it stays defined
on vertical legs (the depth steps between wall lines), where an Euler-angle velocity would lose
the horizontal correction. For inclined legs it differs from the Euler form only at second
order in (a, pi_v).

Desired head attitude for a straight-shaped robot: roll 0, yaw chi_d, pitch theta_d =
clip(gamma_d, -max_pitch, max_pitch), as a unit quaternion (w, x, y, z) of R_z(yaw) R_y(pitch)
(BODY -> NED, as ``control.pose.quat_to_R``). The clip lets a fully actuated snake take depth
steps by heave instead of pointing its head down.

Time-varying lookahead (Lekkas and Fossen 2012): Delta(e) = Delta_min + (Delta - Delta_min)
exp(-k e^2): short when far from the path (steer hard), long near it (smooth).

Steady cross-track error of plain LOS in a constant current v_c perpendicular to a level leg
(heading = chi_d, water-relative speed U): de/dt = -U e / sqrt(Delta^2 + e^2) + v_c = 0 gives
e_ss = Delta v_c / sqrt(U^2 - v_c^2). ILOS removes it: at its equilibrium e = 0 and
sigma e_int / Delta = v_c / sqrt(U^2 - v_c^2) (the crab angle).

Leg switching: leg k is done when |p_n - p_{k+1}| <= R_k (acceptance sphere of its end
waypoint) or s >= L_k (the vehicle passed the end of the leg), checked repeatedly so several
short legs can be passed in one step. Integral states carry over as the compensation vector
sigma e_int y_hat + sigma_v v_int z_hat projected onto the new leg's axes.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from seasnake.guidance.errors import GuidanceError

# Tolerances, in one place.
MIN_LEG_LENGTH_M = 1e-6
"""Consecutive waypoints closer than this are one point: a degenerate leg (m)."""
VERTICAL_LEG_RATIO = 1e-9
"""A leg whose horizontal length is below this fraction of its length is vertical: its azimuth
pi_h is taken from the nearest non-vertical leg (before, then after) or ``vertical_heading_rad``."""


def _positive(name: str, value, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise GuidanceError(None, f"LOSParams.{name}", value, "must be a number") from None
    if not math.isfinite(v) or v <= 0.0:
        raise GuidanceError(None, f"LOSParams.{name}", value, "must be finite and > 0")


@dataclass(frozen=True)
class LOSParams:
    """Parameters of the 3D (I)LOS law (module docstring for the equations).

    lookahead_m: Delta_h, horizontal lookahead distance, m (the maximum when time-varying).
    vertical_lookahead_m: Delta_v, vertical lookahead distance, m.
    lookahead_min_m / vertical_lookahead_min_m: Delta_min of the time-varying lookahead, m;
        None = constant lookahead.
    lookahead_decay_per_m2: k of Delta(e) = Delta_min + (Delta - Delta_min) exp(-k e^2), 1/m^2.
    acceptance_radius_m: R, radius of the acceptance sphere around each leg's end waypoint, m;
        a leg shorter than 2 R uses L/2 so that no leg is skipped on arrival (per-leg radii given
        with the path override this).
    cruise_speed_m_s: U_d, desired speed through the water along the LOS direction, m/s.
    sigma_per_s / sigma_vertical_per_s: ILOS integral gains, 1/s (0 = plain LOS).
    max_pitch_deg: limit of the desired head pitch theta_d, deg (90 = no limit).
    vertical_heading_rad: azimuth used for vertical legs when the path has no other leg, rad.
    carry_integral: project the integral states onto the next leg at a switch (else reset).
    """

    lookahead_m: float = 5.0
    vertical_lookahead_m: float = 5.0
    lookahead_min_m: float | None = None
    vertical_lookahead_min_m: float | None = None
    lookahead_decay_per_m2: float = 0.0
    acceptance_radius_m: float = 2.0
    cruise_speed_m_s: float = 0.5
    sigma_per_s: float = 0.0
    sigma_vertical_per_s: float = 0.0
    max_pitch_deg: float = 90.0
    vertical_heading_rad: float = 0.0
    carry_integral: bool = True

    def __post_init__(self):
        for name in ("lookahead_m", "vertical_lookahead_m", "acceptance_radius_m", "cruise_speed_m_s"):
            _positive(name, getattr(self, name))
        for name, top in (("lookahead_min_m", "lookahead_m"), ("vertical_lookahead_min_m", "vertical_lookahead_m")):
            v = getattr(self, name)
            _positive(name, v, allow_none=True)
            if v is not None and v > getattr(self, top):
                raise GuidanceError(None, f"LOSParams.{name}", v, f"must be <= {top} = {getattr(self, top)}")
        for name in ("lookahead_decay_per_m2", "sigma_per_s", "sigma_vertical_per_s"):
            v = getattr(self, name)
            try:
                ok = math.isfinite(float(v)) and float(v) >= 0.0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise GuidanceError(None, f"LOSParams.{name}", v, "must be finite and >= 0")
        if not (0.0 < float(self.max_pitch_deg) <= 90.0):
            raise GuidanceError(None, "LOSParams.max_pitch_deg", self.max_pitch_deg, "must be in (0, 90]")
        if not math.isfinite(self.vertical_heading_rad):
            raise GuidanceError(None, "LOSParams.vertical_heading_rad", self.vertical_heading_rad, "must be finite")

    def lookahead(self, e_m: float) -> float:
        """Delta_h(e), m."""
        return _lookahead(self.lookahead_m, self.lookahead_min_m, self.lookahead_decay_per_m2, e_m)

    def vertical_lookahead(self, e_v_m: float) -> float:
        """Delta_v(e_v), m."""
        return _lookahead(self.vertical_lookahead_m, self.vertical_lookahead_min_m, self.lookahead_decay_per_m2, e_v_m)


def _lookahead(d_max: float, d_min: float | None, k: float, e: float) -> float:
    if d_min is None or k == 0.0:
        return d_max
    return d_min + (d_max - d_min) * math.exp(-k * e * e)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class WaypointPath:
    """A polyline of K >= 2 waypoints in NED with per-leg data, validated once.

    points_n: (K, 3) waypoints, m (NED).
    acceptance_radius_m: (K-1,) per-leg acceptance radius around the leg's end waypoint, m;
        NaN entries use the LOSParams rule min(R, L/2).
    segment: mission segment name carried into errors.
    Derived (read-only): lengths_m (K-1,), tangents_n (K-1, 3), pi_h (K-1,), pi_v (K-1,) rad,
    R_legs (K-1, 3, 3) path-tangential frames (columns t, y_hat, z_hat in NED).
    """

    points_n: np.ndarray
    acceptance_radius_m: np.ndarray | None = None
    segment: str = "waypoints"
    vertical_heading_rad: float = 0.0
    lengths_m: np.ndarray = field(init=False, repr=False)
    tangents_n: np.ndarray = field(init=False, repr=False)
    pi_h: np.ndarray = field(init=False, repr=False)
    pi_v: np.ndarray = field(init=False, repr=False)
    R_legs: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        seg = self.segment
        try:
            P = np.array(self.points_n, dtype=float)
        except (TypeError, ValueError):
            raise GuidanceError(seg, "waypoints", self.points_n, "not a numeric (K, 3) array") from None
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 2:
            raise GuidanceError(seg, "waypoints", P.shape, "need shape (K, 3) with K >= 2")
        for i in range(P.shape[0]):
            if not np.all(np.isfinite(P[i])):
                raise GuidanceError(seg, f"waypoints[{i}]", P[i], "not finite")
        D = np.diff(P, axis=0)
        L = np.linalg.norm(D, axis=1)
        for k in range(L.size):
            if L[k] < MIN_LEG_LENGTH_M:
                raise GuidanceError(
                    seg, f"waypoints[{k + 1}]", P[k + 1],
                    f"coincides with waypoints[{k}] (leg {k} length {L[k]:.3g} m < {MIN_LEG_LENGTH_M} m)",
                )
        n_legs = L.size
        if self.acceptance_radius_m is None:
            R = np.full(n_legs, np.nan)
        else:
            R = np.array(self.acceptance_radius_m, dtype=float).reshape(-1)
            if R.size == 1:
                R = np.full(n_legs, R[0])
            if R.size != n_legs:
                raise GuidanceError(seg, "acceptance_radius_m", R.shape, f"need one radius per leg ({n_legs})")
            for k in range(n_legs):
                if np.isnan(R[k]):
                    continue
                if not (math.isfinite(R[k]) and 0.0 < R[k] < L[k]):
                    raise GuidanceError(
                        seg, f"acceptance_radius_m[{k}]", R[k],
                        f"must be > 0 and < leg {k} length {L[k]:.6g} m (else the leg is skipped)",
                    )
        T = D / L[:, None]
        horiz = np.hypot(D[:, 0], D[:, 1])
        vertical = horiz < VERTICAL_LEG_RATIO * L
        pi_h = np.arctan2(D[:, 1], D[:, 0])
        pi_v = np.arctan2(-D[:, 2], horiz)
        # vertical legs have no azimuth of their own: inherit the nearest non-vertical one
        idx = np.flatnonzero(~vertical)
        for k in np.flatnonzero(vertical):
            before, after = idx[idx < k], idx[idx > k]
            if before.size:
                pi_h[k] = pi_h[before[-1]]
            elif after.size:
                pi_h[k] = pi_h[after[0]]
            else:
                pi_h[k] = self.vertical_heading_rad
            pi_v[k] = math.copysign(math.pi / 2, -D[k, 2])
        Rl = np.empty((n_legs, 3, 3))
        for k in range(n_legs):
            Rl[k] = _Rz(pi_h[k]) @ _Ry(pi_v[k])
        object.__setattr__(self, "points_n", _readonly(P))
        object.__setattr__(self, "acceptance_radius_m", _readonly(R))
        object.__setattr__(self, "lengths_m", _readonly(L))
        object.__setattr__(self, "tangents_n", _readonly(T))
        object.__setattr__(self, "pi_h", _readonly(pi_h))
        object.__setattr__(self, "pi_v", _readonly(pi_v))
        object.__setattr__(self, "R_legs", _readonly(Rl))

    @property
    def n_legs(self) -> int:
        return self.lengths_m.size

    def radius(self, params: LOSParams, k: int) -> float:
        """Acceptance radius of leg k, m: the per-leg value, else min(R, L_k / 2)."""
        r = self.acceptance_radius_m[k]
        if math.isnan(r):
            return min(params.acceptance_radius_m, 0.5 * self.lengths_m[k])
        return float(r)


def as_path(path, segment: str = "waypoints") -> WaypointPath:
    """A WaypointPath from a WaypointPath (returned as is) or a (K, 3) array."""
    return path if isinstance(path, WaypointPath) else WaypointPath(path, segment=segment)


def _Rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _Ry(b: float) -> np.ndarray:
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def quat_from_yaw_pitch(yaw: float, pitch: float) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z) of R_z(yaw) R_y(pitch), roll 0 (BODY -> NED).

    Continuous in (yaw, pitch) for any pitch, including +-90 deg (no Euler chart is inverted).
    """
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    return np.array([cy * cp, -sy * sp, cy * sp, sy * cp])


@dataclass(frozen=True)
class LOSState:
    """Explicit guidance state.

    leg: active leg index (0 .. n_legs; n_legs = path finished).
    e_int: horizontal ILOS integral state, m s.  v_int: vertical ILOS integral state, m s.
    """

    leg: int = 0
    e_int: float = 0.0
    v_int: float = 0.0

    @staticmethod
    def initial(leg: int = 0) -> "LOSState":
        return LOSState(leg, 0.0, 0.0)


@dataclass(frozen=True)
class LOSOutput:
    """One guidance step's reference.

    chi_d: desired course = heading for zero sideslip, rad.  gamma_d: desired flight-path angle
    (> 0 climbing), rad.  theta_d: desired head pitch, gamma_d clipped to +-max_pitch, rad.
    s_m: along-track distance on the active leg, m.  e_m: horizontal cross-track error, m
    (> 0 right of the leg).  e_v_m: vertical-track error, m (> 0 below a level leg).
    U_d: desired speed, m/s (0 when finished).  leg: active leg index.  finished: path done.
    v_d_n: (3,) desired velocity relative to the water, NED, m/s.
    quat_d_wxyz: (4,) desired head attitude (roll 0, yaw chi_d, pitch theta_d).
    p_path_n: (3,) the point of the leg nearest along-track (p_k + s t, s clipped to [0, L]), m.
    lookahead_m / vertical_lookahead_m: the lookahead distances used this step, m.
    """

    chi_d: float
    gamma_d: float
    theta_d: float
    s_m: float
    e_m: float
    e_v_m: float
    U_d: float
    leg: int
    finished: bool
    v_d_n: np.ndarray
    quat_d_wxyz: np.ndarray
    p_path_n: np.ndarray
    lookahead_m: float
    vertical_lookahead_m: float


def _errors(path: WaypointPath, k: int, p: np.ndarray) -> np.ndarray:
    """(3,) [s, e, e_v] = R_k^T (p - p_k)."""
    return path.R_legs[k].T @ (p - path.points_n[k])


def los_step(
    params: LOSParams, state: LOSState, path, p_n, dt: float
) -> tuple[LOSOutput, LOSState]:
    """One guidance update at position p_n (3,) NED (m) over a step of dt (s).

    Returns (LOSOutput, next LOSState). ``path`` is a WaypointPath (or a (K, 3) array, validated
    on every call: build the WaypointPath once in a loop). The output uses the integral states
    at the start of the step; the returned state holds them advanced by dt (explicit Euler).
    """
    path = as_path(path)
    p = np.asarray(p_n, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise GuidanceError(path.segment, "p_n", p_n, "need a finite (3,) NED position")
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise GuidanceError(path.segment, "dt", dt, "must be a number") from None
    if not (math.isfinite(dt) and dt > 0.0):
        raise GuidanceError(path.segment, "dt", dt, "must be finite and > 0")
    n = path.n_legs
    k = int(state.leg)
    if not 0 <= k <= n:
        raise GuidanceError(path.segment, "state.leg", k, f"must be in [0, {n}]")
    e_int, v_int = float(state.e_int), float(state.v_int)
    sig, sig_v = params.sigma_per_s, params.sigma_vertical_per_s

    # leg switching (acceptance sphere of the end waypoint, or past the leg's end)
    while k < n:
        err = _errors(path, k, p)
        if err[0] < path.lengths_m[k] and np.linalg.norm(p - path.points_n[k + 1]) > path.radius(params, k):
            break
        if params.carry_integral and k + 1 < n and (sig > 0.0 or sig_v > 0.0):
            c = sig * e_int * path.R_legs[k][:, 1] + sig_v * v_int * path.R_legs[k][:, 2]
            Rn = path.R_legs[k + 1]
            e_int = float(c @ Rn[:, 1]) / sig if sig > 0.0 else 0.0
            v_int = float(c @ Rn[:, 2]) / sig_v if sig_v > 0.0 else 0.0
        elif not params.carry_integral:
            e_int = v_int = 0.0
        k += 1

    if k == n:  # finished: hold the last waypoint, level, facing along the last leg
        kl = n - 1
        err = _errors(path, kl, p)
        yaw = float(path.pi_h[kl])
        out = LOSOutput(
            chi_d=yaw, gamma_d=0.0, theta_d=0.0,
            s_m=float(err[0]), e_m=float(err[1]), e_v_m=float(err[2]),
            U_d=0.0, leg=kl, finished=True,
            v_d_n=np.zeros(3), quat_d_wxyz=quat_from_yaw_pitch(yaw, 0.0),
            p_path_n=path.points_n[-1].copy(),
            lookahead_m=params.lookahead(float(err[1])),
            vertical_lookahead_m=params.vertical_lookahead(float(err[2])),
        )
        return out, LOSState(n, e_int, v_int)

    s, e, e_v = (float(x) for x in err)
    dh = params.lookahead(e)
    dv = params.vertical_lookahead(e_v)
    yc = e + sig * e_int
    zc = e_v + sig_v * v_int
    a = -math.atan(yc / dh)
    b = math.atan(zc / dv)
    chi_d = float(path.pi_h[k]) + a
    gamma_d = float(path.pi_v[k]) + b
    lim = math.radians(params.max_pitch_deg)
    theta_d = min(max(gamma_d, -lim), lim)
    ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
    U = params.cruise_speed_m_s
    v_d = U * (path.R_legs[k] @ np.array([ca * cb, sa * cb, -sb]))
    s_c = min(max(s, 0.0), float(path.lengths_m[k]))
    p_path = path.points_n[k] + s_c * path.tangents_n[k]

    # ILOS integrators with the anti-windup factor Delta^2 / (Delta^2 + (.)^2), explicit Euler
    if sig > 0.0:
        e_int += dt * dh * dh * e / (dh * dh + yc * yc)
    if sig_v > 0.0:
        v_int += dt * dv * dv * e_v / (dv * dv + zc * zc)

    out = LOSOutput(
        chi_d=chi_d, gamma_d=gamma_d, theta_d=theta_d,
        s_m=s, e_m=e, e_v_m=e_v, U_d=U, leg=k, finished=False,
        v_d_n=v_d, quat_d_wxyz=quat_from_yaw_pitch(chi_d, theta_d), p_path_n=p_path,
        lookahead_m=dh, vertical_lookahead_m=dv,
    )
    return out, LOSState(k, e_int, v_int)


# ---------------------------------------------------------------------------------------
# The compiled LOS step: ``los_step`` for the engine's compiled loop, the same law line by
# line (the tests compare the two to 1e-12). Arrays from ``los_arrays``.


def los_arrays(params: LOSParams, path: WaypointPath) -> tuple:
    """(points (K,3), R_legs (L,3,3), lengths (L,), pi_h (L,), pi_v (L,), tangents (L,3),
    radii (L,) m, prm (10,)) for ``los_step_nb``; prm = [Delta_h, Delta_h,min (NaN: constant),
    Delta_v, Delta_v,min, k, U_d, sigma, sigma_v, max pitch (rad), carry_integral]."""
    nan = float("nan")
    prm = np.array([
        params.lookahead_m, nan if params.lookahead_min_m is None else params.lookahead_min_m,
        params.vertical_lookahead_m, nan if params.vertical_lookahead_min_m is None else params.vertical_lookahead_min_m,
        params.lookahead_decay_per_m2, params.cruise_speed_m_s, params.sigma_per_s, params.sigma_vertical_per_s,
        math.radians(params.max_pitch_deg), 1.0 if params.carry_integral else 0.0,
    ])
    radii = np.array([path.radius(params, k) for k in range(path.n_legs)])
    return (
        np.ascontiguousarray(path.points_n), np.ascontiguousarray(path.R_legs), np.ascontiguousarray(path.lengths_m),
        np.ascontiguousarray(path.pi_h), np.ascontiguousarray(path.pi_v), np.ascontiguousarray(path.tangents_n), radii, prm,
    )


@njit(cache=True)
def _lookahead_nb(d_max, d_min, k, e):
    if np.isnan(d_min) or k == 0.0:
        return d_max
    return d_min + (d_max - d_min) * np.exp(-k * e * e)


@njit(cache=True)
def _errors_nb(R_legs, points, k, p, out):
    """out (3,) <- [s, e, e_v] = R_k^T (p - p_k), through BLAS as ``_errors`` (bit-identical)."""
    out[:] = np.dot(R_legs[k].T, p - points[k])


@njit(cache=True)
def los_step_nb(points, R_legs, lengths, pi_h, pi_v, tangents, radii, prm, st, p, dt, out):
    """One ``los_step`` at p (3,) NED m. st (3,) [leg, e_int, v_int] is advanced in place;
    out (9,) <- [U_d, quat_d w x y z, s, e, e_v, finished (0/1)] (leg: st[0] after the call,
    n_legs - 1 when finished; ``LOSOutput`` for the meaning)."""
    n = lengths.shape[0]
    k = int(st[0])
    e_int, v_int = st[1], st[2]
    sig, sig_v = prm[6], prm[7]
    carry = prm[9] != 0.0
    err = np.empty(3)
    while k < n:
        _errors_nb(R_legs, points, k, p, err)
        if err[0] < lengths[k] and np.linalg.norm(p - points[k + 1]) > radii[k]:
            break
        if carry and k + 1 < n and (sig > 0.0 or sig_v > 0.0):
            c = sig * e_int * R_legs[k, :, 1] + sig_v * v_int * R_legs[k, :, 2]
            Rn = R_legs[k + 1]
            e_int = np.dot(c, np.ascontiguousarray(Rn[:, 1])) / sig if sig > 0.0 else 0.0
            v_int = np.dot(c, np.ascontiguousarray(Rn[:, 2])) / sig_v if sig_v > 0.0 else 0.0
        elif not carry:
            e_int = 0.0
            v_int = 0.0
        k += 1
    if k == n:  # finished: hold the last waypoint, level, facing along the last leg
        _errors_nb(R_legs, points, n - 1, p, err)
        yaw = pi_h[n - 1]
        out[0] = 0.0
        out[1], out[2], out[3], out[4] = np.cos(0.5 * yaw), -0.0 * np.sin(0.5 * yaw), 0.0 * np.cos(0.5 * yaw), np.sin(0.5 * yaw)
        out[5], out[6], out[7], out[8] = err[0], err[1], err[2], 1.0
        st[0], st[1], st[2] = n, e_int, v_int
        return
    s, e, e_v = err[0], err[1], err[2]
    dh = _lookahead_nb(prm[0], prm[1], prm[4], e)
    dv = _lookahead_nb(prm[2], prm[3], prm[4], e_v)
    yc = e + sig * e_int
    zc = e_v + sig_v * v_int
    chi_d = pi_h[k] + -np.arctan(yc / dh)
    gamma_d = pi_v[k] + np.arctan(zc / dv)
    theta_d = min(max(gamma_d, -prm[8]), prm[8])
    cy, sy = np.cos(0.5 * chi_d), np.sin(0.5 * chi_d)
    cp, sp = np.cos(0.5 * theta_d), np.sin(0.5 * theta_d)
    out[0] = prm[5]
    out[1], out[2], out[3], out[4] = cy * cp, -sy * sp, cy * sp, sy * cp
    out[5], out[6], out[7], out[8] = s, e, e_v, 0.0
    if sig > 0.0:
        e_int += dt * dh * dh * e / (dh * dh + yc * yc)
    if sig_v > 0.0:
        v_int += dt * dv * dv * e_v / (dv * dv + zc * zc)
    st[0], st[1], st[2] = k, e_int, v_int


def steady_cross_track_plain_los(lookahead_m: float, speed_m_s: float, current_m_s: float) -> float:
    """e_ss = Delta v_c / sqrt(U^2 - v_c^2), m: plain LOS on a level leg in a constant current
    v_c perpendicular to it, heading = chi_d, speed U through the water (needs |v_c| < U)."""
    if not abs(current_m_s) < speed_m_s:
        raise GuidanceError(None, "current_m_s", current_m_s, f"must be below the speed {speed_m_s} m/s in magnitude")
    return lookahead_m * current_m_s / math.sqrt(speed_m_s**2 - current_m_s**2)


def bench(repeats: int = 5, steps: int = 2000) -> dict[str, float]:
    """Median time of one ``los_step`` (ILOS on, 4-waypoint path), microseconds."""
    path = WaypointPath(np.array([[0.0, 0, 10], [40, 0, 10], [40, 40, 14], [0, 40, 10]]))
    params = LOSParams(sigma_per_s=0.05, sigma_vertical_per_s=0.05)
    rng = np.random.default_rng(0)
    pts = rng.uniform([-2, -2, 8], [42, 42, 16], size=(steps, 3))
    per_step = []
    for _ in range(repeats):
        st = LOSState.initial()
        t0 = time.perf_counter()
        for p in pts:
            _, st = los_step(params, LOSState(0, st.e_int, st.v_int), path, p, 0.05)
        per_step.append((time.perf_counter() - t0) / steps * 1e6)
    return {"los_step_median_us": statistics.median(per_step)}
