"""Stopping a closed loop early: cancellation asked by the caller, and a state that diverged.

Every closed loop in ``sim`` takes an optional ``LoopGuard``; it is polled every
``every_s`` of simulated time and when a step fails. A loop that stops returns what it has
recorded so far with ``stop_reason`` set, so the runner can keep the data and say why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from seasnake.errors import NonFiniteError
from seasnake.physics.simulator import Plant, State

# the exceptions a diverging integration raises (non-finite state, a failed Cholesky, overflow)
STEP_FAILURES = (NonFiniteError, FloatingPointError, np.linalg.LinAlgError, OverflowError, ZeroDivisionError)


@dataclass(frozen=True)
class LoopGuard:
    """poll(t_s) -> True asks the loop to stop (cancel); called every ``every_s`` of sim time,
    after the divergence checks. max_speed_m_s / max_rate_rad_s: a body velocity beyond these
    (far outside what 12 x 50 N can drive) counts as divergence."""

    poll: Callable[[float], bool] | None = None
    every_s: float = 0.5
    max_speed_m_s: float = 20.0
    max_rate_rad_s: float = 20.0

    def steps(self, dt: float) -> int:
        return max(1, int(round(self.every_s / dt)))

    def check(self, state: State) -> str | None:
        """The reason to stop at ``state``, or None to go on."""
        z = state.zeta
        if not math.isfinite(float(np.sum(z)) + float(np.sum(state.q))):
            return f"diverged: non-finite state at t = {state.t:.2f} s"
        v = float(np.linalg.norm(z[:3]))
        w = float(np.abs(z[3:]).max())
        if v > self.max_speed_m_s or w > self.max_rate_rad_s:
            return f"diverged: |v| = {v:.3g} m/s, max rate = {w:.3g} rad/s at t = {state.t:.2f} s"
        if self.poll is not None and self.poll(state.t):
            return "cancelled"
        return None


def guarded_step(plant: Plant, state: State, u, tau_j, v_c) -> tuple[State, str | None]:
    """plant.step, turning a diverging integration into a stop reason instead of an exception."""
    try:
        return plant.step(state, u, tau_j, v_c), None
    except STEP_FAILURES as exc:
        return state, f"diverged: {exc}"
