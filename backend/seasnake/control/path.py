"""Path-following control: surge speed and head attitude; sway and heave only damped.

The usual way to follow LOS guidance (Fossen 2021, ch. 12): the guidance law chooses the
heading and pitch that bring the vehicle onto the path, the controller holds the surge speed
and that attitude, and the cross-track error is removed by steering, not by pushing sideways.
A slender body's own sway and heave damping is small at low speed (quadratic cross-flow drag:
about 1.8 N for the whole robot sliding at 0.05 m/s), so the controller adds damping of the
sway and heave velocity relative to the water, v_r and w_r: the robot stops sliding out of
its turns but still drifts with a cross current as LOS guidance expects (the crab angle, or
ILOS's integral, compensates it). In acceleration form, like the speed controller (thesis 3.3.1):

    a_u    = K_p,u (u_d - u) + K_i,u int (u_d - u) dt
    a_v,w  = -K_v [v_r, w_r]
    a_ang  = -K_p J^-1 e_att - K_d omega - K_i int J^-1 e_att dt       (eq. 3.13, attitude rows)
    tau_c  = M6 [a_u, a_v, a_w, a_ang] + tau_ff(u_d)

The attitude error is the BODY-frame error vector of ``control.pose.pose_error_body``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seasnake.control.pose import pose_error_body
from seasnake.robot.spec import ControlGains


@dataclass(frozen=True)
class PathGains:
    kp_u: float  # 1/s
    ki_u: float  # 1/s^2
    kp_att: float  # 1/s^2
    ki_att: float  # 1/s^3
    kd_att: float  # 1/s
    kv_lateral: float  # 1/s, damping of the sway and heave velocity through the water

    @staticmethod
    def from_spec(c: ControlGains) -> "PathGains":
        return PathGains(
            c.kp_linear, c.ki_linear, c.pose_kp_angular, c.pose_ki_angular, c.pose_kd_angular, c.path_kv_lateral
        )


@dataclass(frozen=True)
class PathControlState:
    integral_u: float
    integral_att: np.ndarray  # (3,) rad s

    @staticmethod
    def initial() -> "PathControlState":
        return PathControlState(0.0, np.zeros(3))


def path_control(
    gains: PathGains,
    state: PathControlState,
    u_d: float,
    quat_d_wxyz: np.ndarray,
    quat_wxyz: np.ndarray,
    nu: np.ndarray,
    dt: float,
    M6: np.ndarray,
    tau_ff: np.ndarray | None = None,
    integral_limit: float = 1.0,
    v_r: np.ndarray | None = None,
) -> tuple[np.ndarray, PathControlState]:
    """One update: (tau_c (6,) BODY wrench, next state). nu (6,) BODY velocity; v_r (3,) m/s
    the BODY linear velocity relative to the water (default nu[:3]: no current)."""
    e_att = pose_error_body(np.zeros(3), quat_wxyz, np.zeros(3), quat_d_wxyz)[3:]
    e_u = u_d - nu[0]
    i_u = float(np.clip(state.integral_u + e_u * dt, -integral_limit, integral_limit))
    i_att = np.clip(state.integral_att + e_att * dt, -integral_limit, integral_limit)
    a = np.zeros(6)
    a[0] = gains.kp_u * e_u + gains.ki_u * i_u
    lin = nu[:3] if v_r is None else v_r
    a[1:3] = -gains.kv_lateral * lin[1:3]
    a[3:] = -(gains.kp_att * e_att + gains.kd_att * nu[3:] + gains.ki_att * i_att)
    tau = M6 @ a
    if tau_ff is not None:
        tau = tau + tau_ff
    return tau, PathControlState(i_u, i_att)
