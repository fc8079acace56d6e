"""Closed-loop waypoint following: LOS/ILOS guidance -> path control -> allocation ->
thrusters -> dynamics, with the joint PD holding the shape (issue guidance, check 1)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from seasnake.control.allocation import allocate_bounded
from seasnake.control.joint import JointGains, joint_pd
from seasnake.control.path import PathControlState, PathGains, path_control
from seasnake.control.pose import quat_to_R
from seasnake.guidance.los import LOSParams, LOSState, WaypointPath, los_step
from seasnake.physics.current import CurrentParams, CurrentState, current_step, current_velocity_ned
from seasnake.physics.simulator import Plant, State
from seasnake.sim.guard import LoopGuard, guarded_step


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
) -> GuidedRun:
    """Follow ``path`` from configuration ``q0`` at rest (or from ``state0``, whose time is the
    segment's zero) for at most ``duration_s`` seconds. A ``guard`` can stop the loop early;
    ``shape_at`` (t -> (n_joints,) rad) overrides the held shape over time."""
    spec = plant.robot.spec
    pg = PathGains.from_spec(spec.control)
    jg = JointGains.from_spec(spec.control)
    weights = np.asarray(spec.control.allocation_weights)
    u_max, u_min, alive = plant.thrusters.max_thrust_n, plant.thrusters.min_thrust_n, plant.thrusters.alive
    qd = np.asarray(settings.q_joints_d, float)
    rng = np.random.default_rng(settings.seed)
    cur = CurrentState.initial(settings.current) if settings.current is not None else None
    v_c = np.zeros(3)
    state = plant.initial_state(q0) if state0 is None else state0
    t0 = state.t
    guard_every = guard.steps(plant.dt) if guard is not None else 0
    stop_reason = None
    gst, cst = LOSState.initial(), PathControlState.initial()
    n = int(round(duration_s / plant.dt)) + 1
    rec = {k: np.zeros(s) for k, s in (
        ("t", (n,)), ("q", (n, plant.robot.nq)), ("zeta", (n, plant.robot.nv)), ("thrust", (n, plant.thrusters.n)),
        ("cross_track", (n,)), ("vertical_track", (n,)), ("along_track", (n,)), ("leg", (n,)),
        ("nu_cmd", (n, 6)), ("thrust_cmd", (n, plant.thrusters.n)), ("alloc_error", (n, 6)),
    )}
    finished = False
    last = n
    for i in range(n):
        if guard is not None and i % guard_every == 0:
            stop_reason = guard.check(state)
            if stop_reason is not None:
                last = i
                break
        if shape_at is not None:
            qd = shape_at(state.t - t0)
        out, gst = los_step(settings.los, gst, path, state.q[:3], plant.dt)
        quat = state.q[[6, 3, 4, 5]]
        nu_ff = np.array([out.U_d, 0, 0, 0, 0, 0])
        M6, tau_ff, B6 = plant.control_terms(state.q, nu_ff)
        R_nb = quat_to_R(quat)
        v_r = state.zeta[:3] - R_nb.T @ v_c
        tau, cst = path_control(pg, cst, out.U_d, out.quat_d_wxyz, quat, state.zeta[:6], plant.dt, M6, tau_ff, v_r=v_r)
        res = allocate_bounded(B6, tau, u_max, alive, weights, preserve_direction=True, u_min=u_min)
        u = res.thrust
        tau_j = joint_pd(jg, state.q[7:], state.zeta[6:], qd)
        rec["t"][i], rec["q"][i], rec["zeta"][i] = state.t - t0, state.q, state.zeta
        rec["nu_cmd"][i], rec["thrust_cmd"][i], rec["alloc_error"][i] = nu_ff, u, res.error
        rec["thrust"][i] = plant.thrust(state)
        rec["cross_track"][i], rec["vertical_track"][i], rec["along_track"][i] = out.e_m, out.e_v_m, out.s_m
        rec["leg"][i] = out.leg
        if out.finished:
            finished, last = True, i + 1
            break
        if cur is not None:
            v_c = current_velocity_ned(settings.current, cur.speed_m_s)
            cur = current_step(settings.current, cur, plant.dt, rng)
        state, stop_reason = guarded_step(plant, state, u, tau_j, v_c)
        if stop_reason is not None:
            last = i + 1
            break
    rec = {k: v[:last] for k, v in rec.items()}
    rec["leg"] = rec["leg"].astype(int)
    return GuidedRun(**rec, finished=finished, stop_reason=stop_reason)
