"""Thruster dynamics with saturation and failures (thesis 3.5).

The state is the shaft speed Omega (r,) rad/s of every thruster; thrust T = C_t Omega |Omega|
(eq. 3.25) in both models:
- ``yoerger``: Omega_dot = beta u - alpha Omega |Omega| (eq. 3.24), with the input u chosen so
  that the steady thrust equals the (saturated) command: u = alpha T_cmd / (beta C_t);
- ``first_order``: the shaft speed lags its set-point Omega_cmd = sign(T) sqrt(|T| / C_t)
  with time constant tau (a motor speed loop).
A failed thruster gets no input and is held at zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seasnake.robot.spec import RobotSpec


@dataclass(frozen=True)
class ThrusterBank:
    model: str
    max_thrust_n: np.ndarray  # (r,) N, forward limits
    min_thrust_n: np.ndarray  # (r,) N, negative: reverse limits
    alive: np.ndarray  # (r,) bool
    time_constant_s: float
    alpha: float
    beta: float
    ct: float

    @staticmethod
    def from_spec(spec: RobotSpec, failed: tuple[int, ...] | list[int] = ()) -> "ThrusterBank":
        alive = np.ones(spec.n_thrusters, bool)
        for k in failed:
            if not 0 <= int(k) < spec.n_thrusters:
                raise ValueError(f"failed thruster index {k} is not in 0..{spec.n_thrusters - 1}")
            alive[int(k)] = False
        td = spec.thruster_dynamics
        return ThrusterBank(
            model=td.model,
            max_thrust_n=spec.max_thrust_n,
            min_thrust_n=spec.min_thrust_n,
            alive=alive,
            time_constant_s=td.time_constant_s,
            alpha=td.yoerger_alpha,
            beta=td.yoerger_beta,
            ct=td.yoerger_ct,
        )

    @property
    def n(self) -> int:
        return self.max_thrust_n.size

    def saturate(self, thrust_cmd: np.ndarray) -> np.ndarray:
        """(r,) N: the command clipped to [min, max] thrust, zero for failed thrusters."""
        return np.where(self.alive, np.clip(thrust_cmd, self.min_thrust_n, self.max_thrust_n), 0.0)

    def thrust(self, Omega: np.ndarray) -> np.ndarray:
        """(r,) N: T = C_t Omega |Omega| (eq. 3.25); zero for failed thrusters."""
        return self.ct_alive * Omega * np.abs(Omega)

    @property
    def ct_alive(self) -> np.ndarray:
        """(r,) C_t for live thrusters, 0 for failed ones."""
        return self.ct * self.alive

    def shaft_speed_for(self, thrust: np.ndarray) -> np.ndarray:
        """(r,) rad/s: the steady shaft speed that gives ``thrust``."""
        return np.sign(thrust) * np.sqrt(np.abs(thrust) / self.ct)

    def shaft_acceleration(self, Omega: np.ndarray, thrust_cmd_sat: np.ndarray) -> np.ndarray:
        """(r,) rad/s^2: Omega_dot for a saturated thrust command held over the step."""
        if self.model == "yoerger":
            u = self.alpha * thrust_cmd_sat / (self.beta * self.ct)
            dOmega = self.beta * u - self.alpha * Omega * np.abs(Omega)
        else:
            dOmega = (self.shaft_speed_for(thrust_cmd_sat) - Omega) / self.time_constant_s
        return np.where(self.alive, dOmega, 0.0)
