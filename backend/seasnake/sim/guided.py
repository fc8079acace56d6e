"""Closed-loop waypoint following: LOS/ILOS guidance -> path control -> allocation ->
thrusters -> dynamics, with the joint PD holding the shape (issue guidance, check 1).
The loop is ``sim.engine.simulate`` with the ``sim.laws.PathController``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from seasnake.guidance.los import LOSParams, WaypointPath
from seasnake.physics.current import CurrentParams
from seasnake.physics.simulator import Plant, State
from seasnake.sim.engine import simulate
from seasnake.sim.guard import LoopGuard
from seasnake.sim.laws import PathController


@dataclass(frozen=True)
class GuidedRun:
    """Named time series (time axis first)."""

    t: np.ndarray  # (n,) s
    q: np.ndarray  # (n, nq)
    zeta: np.ndarray  # (n, nv)
    thrust: np.ndarray  # (n, r) N
    cross_track: np.ndarray  # (n,) m, horizontal (> 0 right of the leg)
    vertical_track: np.ndarray  # (n,) m
    along_track: np.ndarray  # (n,) m on the active leg
    leg: np.ndarray  # (n,) int
    finished: bool
    nu_cmd: np.ndarray | None = None  # (n, 6) body velocity the path controller asks (U_d, 0, ...)
    thrust_cmd: np.ndarray | None = None  # (n, r) N, allocated
    alloc_error: np.ndarray | None = None  # (n, 6) B u - tau
    stop_reason: str | None = None  # set when a guard stopped the loop (cancelled, diverged)
    monitors: dict = field(default_factory=dict)  # name -> sim.engine.MonitorSeries

    @property
    def p_n(self) -> np.ndarray:
        return self.q[:, :3]


@dataclass(frozen=True)
class GuidedSettings:
    q_joints_d: np.ndarray
    los: LOSParams = field(default_factory=LOSParams)
    current: CurrentParams | None = None
    seed: int = 0


def run_waypoints(
    plant: Plant,
    path: WaypointPath,
    duration_s: float,
    settings: GuidedSettings,
    q0: np.ndarray,
    *,
    state0: State | None = None,
    guard: LoopGuard | None = None,
    shape_at=None,
    monitors=(),
) -> GuidedRun:
    """Follow ``path`` from configuration ``q0`` at rest (or from ``state0``, whose time is the
    segment's zero) for at most ``duration_s`` seconds. A ``guard`` can stop the loop early;
    ``shape_at`` (t -> (n_joints,) rad, best a ``sim.engine.ShapeSchedule``) overrides the
    held shape over time; ``monitors`` are sampled as ``sim.engine.simulate`` does."""
    state = plant.initial_state(q0) if state0 is None else state0
    qd = np.asarray(settings.q_joints_d, float)
    tr = simulate(
        plant, PathController(plant, path, settings.los), duration_s, state0=state, guard=guard,
        disturbance=settings.current, seed=settings.seed, shape=qd if shape_at is None else shape_at,
        monitors=monitors,
    )
    c = tr.columns
    return GuidedRun(
        t=tr.t, q=tr.q, zeta=tr.zeta, thrust=tr.thrust, cross_track=c["cross_track"], vertical_track=c["vertical_track"],
        along_track=c["along_track"], leg=c["leg"].astype(int), finished=tr.finished, nu_cmd=tr.nu_cmd,
        thrust_cmd=tr.thrust_cmd, alloc_error=tr.alloc_error, stop_reason=tr.stop_reason, monitors=tr.monitors,
    )
