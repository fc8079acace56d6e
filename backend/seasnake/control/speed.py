"""Joystick speed control in acceleration form (thesis eq. 3.8-3.12, section 4 intro).

    nu_cmd = K_js T_js Theta_js, expanded to [u v w 0 0 r]          (eq. 3.8-3.9)
    a_c    = K_p e + K_i int e dt - K_d nu_dot,   e = nu_cmd - nu       (eq. 3.10, accel. form)
    tau_c  = M a_c + tau_ff                                              (thesis 4: tau_c = M a_c)

The derivative acts on the measured acceleration (the command is piecewise constant), so
a joystick step does not kick the thrusters. ``tau_ff`` is an optional model feed-forward of
the velocity-dependent forces at nu_cmd (our model-based addition; zero reproduces the thesis).
The controller state is explicit: pass it in, get the next one out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seasnake.errors import require_all_finite, require_finite
from seasnake.robot.spec import ControlGains


@dataclass(frozen=True)
class SpeedGains:
    kp: np.ndarray  # (6,) 1/s
    ki: np.ndarray  # (6,) 1/s^2
    kd: np.ndarray  # (6,) dimensionless
    k_js: np.ndarray  # (4,) max commanded [u, v, w] m/s and r rad/s per unit joystick
    damping_feedforward: bool

    @staticmethod
    def from_spec(c: ControlGains) -> "SpeedGains":
        lin_ang = lambda a, b: np.array([a, a, a, b, b, b], float)  # noqa: E731  (eq. 3.12)
        return SpeedGains(
            kp=lin_ang(c.kp_linear, c.kp_angular),
            ki=lin_ang(c.ki_linear, c.ki_angular),
            kd=lin_ang(c.kd_linear, c.kd_angular),
            k_js=np.array([c.k_js_m_s, c.k_js_m_s, c.k_js_m_s, c.k_js_yaw_rad_s]),
            damping_feedforward=c.damping_feedforward,
        )


@dataclass(frozen=True)
class SpeedPIDState:
    integral: np.ndarray  # (6,) int e dt
    nu_prev: np.ndarray | None  # (6,) previous measured nu, None before the first step

    @staticmethod
    def initial() -> "SpeedPIDState":
        return SpeedPIDState(np.zeros(6), None)


def joystick_to_nu_cmd(k_js: np.ndarray, joystick: np.ndarray) -> np.ndarray:
    """(6,) nu_cmd from joystick [surge, sway, heave, yaw] in [-1, 1] (eq. 3.8-3.9), BODY
    frame (T_js = I). Values outside [-1, 1] are an error, not clipped silently."""
    js = np.asarray(joystick, float)
    require_finite("joystick command", js)
    if js.shape != (4,):
        raise ValueError(f"joystick command must have 4 entries [surge, sway, heave, yaw], got {js.shape}")
    if np.any(np.abs(js) > 1.0 + 1e-12):
        raise ValueError(f"joystick command entries must be in [-1, 1], got {js.tolist()}")
    s = k_js * js
    return np.array([s[0], s[1], s[2], 0.0, 0.0, s[3]])


def drag_exponent(tau_ff: np.ndarray, tau_ff_half: np.ndarray) -> float:
    """n in [1, 2] of tau_ff(k nu) ~ k^n tau_ff(nu), from the feed-forward wrench at nu_cmd and
    at nu_cmd / 2: 1 for linear damping (thesis eq. 2.60), 2 for quadratic drag (eq. 2.58)."""
    a, b = float(np.linalg.norm(tau_ff)), float(np.linalg.norm(tau_ff_half))
    if a <= 0.0 or b <= 0.0:
        return 1.0
    return float(np.clip(np.log2(a / b), 1.0, 2.0))


def attainable_command(
    nu_cmd: np.ndarray, tau_ff: np.ndarray, attainable_scale: float, margin: float = 0.9, exponent: float = 1.0
) -> tuple[np.ndarray, float]:
    """Saturate a commanded velocity to what the thrusters can hold in the current shape
    (the role of eq. 3.11's command saturation, made shape-aware).

    ``attainable_scale`` s is the largest multiple of the feed-forward wrench tau_ff(nu_cmd)
    that the thrusters can produce (``control.allocation.attainable_scale``). With damping
    that grows as |nu|^n (``exponent``, see ``drag_exponent``: 2 for quadratic drag), the
    velocity whose wrench is ``margin * s * tau_ff`` is (margin s)^(1/n) nu_cmd, which leaves
    the feedback 1 - margin of the authority. Returns (nu_cmd_sat (6,), factor applied)."""
    if not np.any(nu_cmd) or attainable_scale >= 1.0 / margin:
        return nu_cmd, 1.0
    factor = min(1.0, (margin * attainable_scale) ** (1.0 / exponent))
    return nu_cmd * factor, factor


def speed_pid(
    gains: SpeedGains,
    state: SpeedPIDState,
    nu_cmd: np.ndarray,
    nu: np.ndarray,
    dt: float,
    M6: np.ndarray,
    tau_ff: np.ndarray | None = None,
) -> tuple[np.ndarray, SpeedPIDState]:
    """One controller update: returns (tau_c (6,) N, N m in the BODY frame, next state).

    M6: (6, 6) the robot's inertia about the BODY frame in its current shape (rigid + added
    mass: the base block of M(q)); tau_ff: (6,) feed-forward or None."""
    require_all_finite(commanded_velocity_nu_cmd=nu_cmd, measured_velocity_nu=nu)
    e = nu_cmd - nu
    integral = state.integral + e * dt
    nu_dot = np.zeros(6) if state.nu_prev is None else (nu - state.nu_prev) / dt
    a_c = gains.kp * e + gains.ki * integral - gains.kd * nu_dot
    tau_c = M6 @ a_c
    if tau_ff is not None:
        tau_c = tau_c + tau_ff
    return tau_c, SpeedPIDState(integral, nu.copy())
