"""Closed-loop joystick runs, as in the thesis case studies (thesis 4.2-4.3, chapter 5):
speed controller -> allocation -> thrusters -> dynamics, with the joint PD holding the shape.

Each step of ``plant.dt``: measure (perfect state, as in the thesis), compute nu_cmd from
the joystick schedule, tau_c from the speed PID, thrusts from the allocator, joint torques
from the joint PD, then integrate. Results go into preallocated, named arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from seasnake.control.allocation import allocate_bounded, allocate_pinv, attainable_scale
from seasnake.control.joint import JointGains, joint_pd
from seasnake.control.speed import (
    SpeedGains,
    SpeedPIDState,
    attainable_command,
    drag_exponent,
    joystick_to_nu_cmd,
    speed_pid,
)
from seasnake.physics.current import CurrentParams, CurrentState, current_step, current_velocity_ned
from seasnake.physics.simulator import Plant, State
from seasnake.sim.guard import LoopGuard, guarded_step


@dataclass(frozen=True)
class JoystickSegment:
    """Joystick [surge, sway, heave, yaw] in [-1, 1] held from t_start to t_end (s)."""

    t_start_s: float
    t_end_s: float
    command: tuple[float, float, float, float]


def thesis_schedule(axis: int, command_s: float = 20.0, rest_s: float = 60.0, lead_s: float = 2.0) -> tuple[JoystickSegment, ...]:
    """Full joystick along ``axis`` (0 surge, 1 sway, 2 heave, 3 yaw) for ``command_s``,
    rest for ``rest_s``, full the other way for ``command_s`` (thesis 4 case description)."""
    cmd = [0.0, 0.0, 0.0, 0.0]
    cmd[axis] = 1.0
    neg = [-c for c in cmd]
    t1 = lead_s + command_s
    t2 = t1 + rest_s
    return (
        JoystickSegment(lead_s, t1, tuple(cmd)),
        JoystickSegment(t2, t2 + command_s, tuple(neg)),
    )


@dataclass(frozen=True)
class ClosedLoopSettings:
    q_joints_d: np.ndarray  # (n_joints,) rad, the shape the joint PD holds
    allocator: str = "bounded"  # "bounded" | "pinv" (clipped by the thrusters' saturation)
    feedforward: bool | None = None  # None: as the robot file says
    saturate_command: bool | None = None  # None: with the feed-forward (our controller)
    v_c_n: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m/s NED, constant
    current: CurrentParams | None = None  # a Gauss-Markov current instead of v_c_n
    seed: int = 0  # for the current process


@dataclass(frozen=True)
class JoystickRun:
    """Named time series of one run; every array has the time axis first (n samples)."""

    t: np.ndarray  # (n,) s
    q: np.ndarray  # (n, nq) configuration (p_n, quaternion xyzw, joints)
    zeta: np.ndarray  # (n, nv) [nu; joint rates]
    nu_cmd: np.ndarray  # (n, 6) commanded body velocity
    tau_c: np.ndarray  # (n, 6) commanded BODY wrench
    thrust_cmd: np.ndarray  # (n, r) allocated thrust, N
    thrust: np.ndarray  # (n, r) produced thrust, N
    alloc_error: np.ndarray  # (n, 6) B u - tau_c
    joint_torque: np.ndarray  # (n, n_joints) N m
    stop_reason: str | None = None  # set when the loop stopped early (cancelled, diverged)

    @property
    def p_n(self) -> np.ndarray:
        return self.q[:, :3]

    @property
    def nu(self) -> np.ndarray:
        return self.zeta[:, :6]


def run_joystick(
    plant: Plant,
    schedule: tuple[JoystickSegment, ...],
    duration_s: float,
    settings: ClosedLoopSettings,
    q0: np.ndarray | None = None,
    *,
    state0: State | None = None,
    guard: LoopGuard | None = None,
    shape_at=None,
) -> JoystickRun:
    """Simulate ``duration_s`` seconds from rest at q0 (default: origin, level head, the
    settings' shape), or from ``state0`` (its time is the schedule's zero), returning every
    step; a ``guard`` can stop the run early (the result then ends at the stop).
    shape_at: optional t -> (n_joints,) rad, the shape the joint PD holds at segment time t
    (a joint schedule); default the settings' fixed shape."""
    spec = plant.robot.spec
    sg = SpeedGains.from_spec(spec.control)
    jg = JointGains.from_spec(spec.control)
    feedforward = sg.damping_feedforward if settings.feedforward is None else settings.feedforward
    saturate = feedforward if settings.saturate_command is None else settings.saturate_command
    weights = np.asarray(spec.control.allocation_weights)
    u_max, u_min = plant.thrusters.max_thrust_n, plant.thrusters.min_thrust_n
    alive = plant.thrusters.alive
    qd = np.asarray(settings.q_joints_d, float)
    if q0 is None:
        q0 = plant.robot.configuration(q_joints=qd)
    state: State = plant.initial_state(q0) if state0 is None else state0
    t0 = state.t
    guard_every = guard.steps(plant.dt) if guard is not None else 0
    stop_reason, last = None, None
    ctrl = SpeedPIDState.initial()
    rng = np.random.default_rng(settings.seed)
    cur = CurrentState.initial(settings.current) if settings.current is not None else None
    v_c_n = np.asarray(settings.v_c_n, float)

    n = int(round(duration_s / plant.dt)) + 1
    nq, nv, r, nj = plant.robot.nq, plant.robot.nv, plant.thrusters.n, plant.robot.n_joints
    rec = {k: np.zeros(s) for k, s in (
        ("t", (n,)), ("q", (n, nq)), ("zeta", (n, nv)), ("nu_cmd", (n, 6)), ("tau_c", (n, 6)),
        ("thrust_cmd", (n, r)), ("thrust", (n, r)), ("alloc_error", (n, 6)), ("joint_torque", (n, nj)),
    )}
    # nu_cmd is piecewise constant: convert (and validate) each segment's command once
    seg_nu = [(seg, joystick_to_nu_cmd(sg.k_js, np.asarray(seg.command, float))) for seg in schedule]
    rest = np.zeros(6)
    # reference saturation, recomputed when the raw command changes or a joint moves > 0.02 rad
    sat_key: tuple | None = None
    nu_sat = rest
    for i in range(n):
        if guard is not None and i % guard_every == 0:
            stop_reason = guard.check(state)
            if stop_reason is not None:
                last = i
                break
        nu = state.zeta[:6]
        t = state.t - t0
        if shape_at is not None:
            qd = shape_at(t)
        nu_raw = next((v for seg, v in seg_nu if seg.t_start_s <= t < seg.t_end_s), rest)
        nu_cmd = nu_raw
        if saturate and np.any(nu_raw):
            if sat_key is None or sat_key[0] is not nu_raw or np.abs(state.q[7:] - sat_key[1]).max() > 0.02:
                _, ff_raw, B6 = plant.control_terms(state.q, nu_raw)
                _, ff_half, _ = plant.control_terms(state.q, 0.5 * nu_raw)
                scale = attainable_scale(B6, ff_raw, u_max, alive, weights, u_min=u_min)
                nu_sat, _ = attainable_command(nu_raw, ff_raw, scale, exponent=drag_exponent(ff_raw, ff_half))
                sat_key = (nu_raw, state.q[7:].copy())
            nu_cmd = nu_sat
        M6, tau_ff, B6 = plant.control_terms(state.q, nu_cmd)
        tau_c, ctrl = speed_pid(sg, ctrl, nu_cmd, nu, plant.dt, M6, tau_ff if feedforward else None)
        if settings.allocator == "pinv":
            u = np.clip(allocate_pinv(B6, tau_c, alive), u_min, u_max)
            err = B6 @ u - tau_c
        else:
            res = allocate_bounded(B6, tau_c, u_max, alive, weights, preserve_direction=True, u_min=u_min)
            u, err = res.thrust, res.error
        tau_j = joint_pd(jg, state.q[7:], state.zeta[6:], qd)
        rec["t"][i] = t
        rec["q"][i] = state.q
        rec["zeta"][i] = state.zeta
        rec["nu_cmd"][i] = nu_cmd
        rec["tau_c"][i] = tau_c
        rec["thrust_cmd"][i] = u
        rec["thrust"][i] = plant.thrust(state)
        rec["alloc_error"][i] = err
        rec["joint_torque"][i] = tau_j
        if cur is not None:
            v_c_n = current_velocity_ned(settings.current, cur.speed_m_s)
            cur = current_step(settings.current, cur, plant.dt, rng)
        if i < n - 1:
            state, stop_reason = guarded_step(plant, state, u, tau_j, v_c_n)
            if stop_reason is not None:
                last = i + 1
                break
    if last is not None:
        rec = {k: v[:last] for k, v in rec.items()}
    return JoystickRun(**rec, stop_reason=stop_reason)
