"""Monitors for ``sim.engine.simulate``: sampled at their own period, before the control of
the step they fall on (``sim.engine`` for the protocol: name, period_s, sample(t_s, state))."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seasnake.physics.simulator import State


@dataclass(frozen=True)
class ClearanceMonitor:
    """The robot's clearance to the terrain: [distance (m, the smallest over the links;
    negative depth when penetrating), 1.0 if any link penetrates else 0.0] per sample.
    ``collider``: a ``world.collision.TerrainCollider`` (anything with ``clearance(q)``)."""

    collider: object
    period_s: float = 0.5
    name: str = "clearance"

    def sample(self, t_s: float, state: State) -> np.ndarray:
        c = self.collider.clearance(state.q)
        return np.array([c.distance_m, 1.0 if c.penetrating else 0.0])
