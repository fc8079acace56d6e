"""Station keeping: the MIMO pose PID (thesis eq. 3.13) holding one link's pose against a
current, bounded allocation, thrusters, dynamics, with the joint PD holding the shape.

The controlled frame is a link's centre frame (link 3 by default, as the inspection loops
hold it): the error, twist and acceleration are expressed there and the wrench is mapped to
the head (BODY) frame where the allocation works. The controller is not told the current
(its feed-forward balances the robot's own motion only); the integral term takes the steady
drag, as on a vehicle without a current estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seasnake.physics.simulator import Plant
from seasnake.sim.engine import simulate
from seasnake.sim.guard import LoopGuard
from seasnake.sim.laws import StationController


@dataclass(frozen=True)
class StationRun:
    """Named time series at the control rate (time axis first)."""

    t: np.ndarray  # (n,) s
    q: np.ndarray  # (n, nq)
    zeta: np.ndarray  # (n, nv)
    thrust_cmd: np.ndarray  # (n, r) N, allocated
    alloc_error: np.ndarray  # (n, 6) B u - tau
    p_link_n: np.ndarray  # (n, 3) NED m, the controlled link's centre
    stop_reason: str | None = None

    def position_error_m(self, p_d_n: np.ndarray) -> np.ndarray:
        """(n,) m: distance of the controlled link's centre from ``p_d_n``."""
        return np.linalg.norm(self.p_link_n - np.asarray(p_d_n, float), axis=1)


def hold_station(
    plant: Plant,
    q_d: np.ndarray,
    duration_s: float,
    v_c_n: np.ndarray | None = None,
    control_link: int = 3,
    error_limit: tuple[float, float] = (0.5, 0.3),
    guard: LoopGuard | None = None,
) -> StationRun:
    """Start at rest in the configuration ``q_d`` (nq,) and hold the pose of link
    ``control_link`` (1-based) there for ``duration_s`` in the constant current ``v_c_n``
    (3,) m/s NED. Shape held at q_d's joint angles (``sim.engine.simulate`` with the
    ``sim.laws.StationController``)."""
    q_d = np.asarray(q_d, float)
    ctrl = StationController(plant, q_d, control_link, error_limit)
    tr = simulate(plant, ctrl, duration_s, state0=plant.initial_state(q_d), guard=guard, disturbance=v_c_n)
    return StationRun(tr.t, tr.q, tr.zeta, tr.thrust_cmd, tr.alloc_error, tr.columns["p_link_n"], tr.stop_reason)
