"""The simulation engine: one closed loop, compiled end to end, for every segment kind.

    trace = simulate(plant, controller, duration_s, state0=state, guard=guard,
                     disturbance=CurrentParams(...) | (3,) m/s NED | None, seed=0,
                     shape=ShapeSchedule | (n_joints,) rad | callable t -> (n_joints,),
                     sensors=(), estimator=None, monitors=(), on_event=None)

One control step of ``plant.dt`` (row i of the Trace, at segment time t_i): the controller's
compiled law reads the estimate of the state (the truth unless an estimator is given) and
writes nu_cmd, tau_c (BODY wrench) and B(q); the allocation (``control.compiled.allocate_nb``),
the joint PD (eq. 3.14, shape from the ShapeSchedule) and the row are computed; the plant
integrates ``plant.substeps`` RKMK4 steps with the commands held. Rows 0 .. n-1 for
n = round(duration_s / dt) + 1; no integration after the last row.

The loop runs in numba and returns to Python only at events: a monitor or sensor sample,
a guard poll (``LoopGuard.every_s``, when the guard has a poll), a controller event (the
law asks for Python work, e.g. the joystick's attainable-command saturation), a Python
shape callable or estimator (every step), a full Trace buffer (doubled), and a stop. The
guard's divergence checks (non-finite state, |v| > max_speed_m_s, max |zeta[3:]| >
max_rate_rad_s) run compiled at the guard's steps; a stop is worded by ``LoopGuard.check``
or by ``guarded_step`` (the same messages as before).

Controller protocol (``sim.laws`` has the three laws: joystick speed PID, LOS + path control,
station-keeping pose PID). A controller has:
    law_id: which compiled law ``sim.laws.law_step`` runs:
        law(params, x, q, zeta, v_c_prev_n, t, dt, chain, nu_cmd, tau_c, B6, row) -> code
        reading q (nq,), zeta (nv,) (the estimate), the current of the previous step v_c_prev_n
        (3,) NED (zero at the start), segment time t (s); writing nu_cmd (6,), tau_c (6,) N / N m
        BODY, B6 (6, r) and its own recorded columns ``row`` (k,). code: 0 go on, 1 finished
        (the row is recorded, nothing integrated after it), 2 Python work first (nothing
        written; ``on_event(state, t)`` is called and the step is retried).
    params: ``sim.laws.pack``-ed flat arrays the law reads (updated by the controller at its
        events)
    x: (n_x,) float array, the controller state, advanced in place (explicit: read it, copy it)
    columns: tuple of (name, width) of its recorded columns
    on_event(state, t): the Python work behind code 2

Monitors and sensors: objects with ``name``, ``period_s`` and ``sample(t_s, state)``
(monitors) / ``measure(t_s, state)`` (sensors), called at the steps i with i % round(period /
dt) == 0, before the control of that step. A monitor's values go into ``Trace.monitors``; a
sensor's into the estimator (``estimator.update(t, name, value)``), whose
``estimate(state) -> (q_hat, zeta_hat)`` the controller reads (truth when estimator is None).
``on_event(t, state)`` (optional) is called at every sample step too.

The current (``physics.current``, Gauss-Markov): its normal draws are taken from
``np.random.default_rng(seed)`` in blocks (a block draw equals the same draws one by one) and
the process advances in the loop exactly as ``current_step``, held over each control step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
from numba import njit

from seasnake.control.compiled import allocate_nb, joint_pd_nb
from seasnake.control.joint import JointGains
from seasnake.errors import require_finite
from seasnake.physics import kernel
from seasnake.physics.current import CurrentParams
from seasnake.physics.simulator import Plant, State
from seasnake.sim.guard import STEP_FAILURES, LoopGuard, guarded_step
from seasnake.sim.laws import law_step

# return codes of the compiled loop
_DONE, _FINISHED, _LAW_EVENT, _GUARD, _STEP_FAILED = 0, 1, 2, 3, 4


class Controller(Protocol):
    law_id: int
    params: tuple
    x: np.ndarray
    columns: tuple

    def on_event(self, state: State, t: float) -> None: ...


@dataclass(frozen=True)
class ShapeSchedule:
    """The joint shape held by the joint PD: shapes[0] before times_s[0], shapes[k + 1] from
    times_s[k] (s, mission time); segment time t maps to mission time offset_s + t."""

    times_s: np.ndarray  # (k,) s, ascending
    shapes: np.ndarray  # (k + 1, n_joints) rad
    offset_s: float = 0.0

    @staticmethod
    def fixed(q_joints_d) -> "ShapeSchedule":
        q = np.asarray(q_joints_d, float)
        require_finite("desired joint angles", q)
        return ShapeSchedule(np.zeros(0), q[None, :].copy())

    @staticmethod
    def from_changes(base, changes) -> "ShapeSchedule":
        """base (n_joints,) rad, changes: (time_s, (n_joints,) rad) pairs in any order (a
        mission's joint schedule); later changes at equal times win, as searchsorted does."""
        ordered = sorted(changes, key=lambda c: c[0])
        shapes = np.array([base, *(q for _, q in ordered)], float)
        require_finite("desired joint angles", shapes)
        return ShapeSchedule(np.array([t for t, _ in ordered], float), shapes)

    def shifted(self, offset_s: float) -> "ShapeSchedule":
        return ShapeSchedule(self.times_s, self.shapes, float(offset_s))

    def __call__(self, t: float) -> np.ndarray:
        """(n_joints,) rad at segment time t."""
        return self.shapes[int(np.searchsorted(self.times_s, self.offset_s + t, side="right"))]


@dataclass(frozen=True)
class MonitorSeries:
    t: np.ndarray  # (m,) s, segment time of each sample
    values: np.ndarray  # (m, ...) as the monitor returns them


@dataclass(frozen=True)
class Trace:
    """Every control step of one simulate() call; arrays have the time axis first (n rows)."""

    t: np.ndarray  # (n,) s, segment time
    q: np.ndarray  # (n, nq) configuration [p_n (NED m); quaternion x y z w; joints (rad)]
    zeta: np.ndarray  # (n, nv) [nu (BODY: m/s, rad/s); joint rates (rad/s)]
    nu_cmd: np.ndarray  # (n, 6) commanded BODY velocity (the law's reference or feed-forward point)
    tau_c: np.ndarray  # (n, 6) commanded BODY wrench, N and N m
    thrust_cmd: np.ndarray  # (n, r) N, allocated
    thrust: np.ndarray  # (n, r) N, produced (from the shaft speeds)
    alloc_error: np.ndarray  # (n, 6) B u - tau_c
    joint_torque: np.ndarray  # (n, n_joints) N m
    columns: dict[str, np.ndarray]  # the controller's own columns, (n,) or (n, k)
    monitors: dict[str, MonitorSeries]
    stop_reason: str | None  # cancelled / diverged, None when the run went its length
    finished: bool  # the controller said so (a path's last waypoint reached)
    final_state: State  # where the loop ended: the last row's state (Omega included) when the
    # run went its length, finished or failed a step; after a guard stop the refused state

    @property
    def p_n(self) -> np.ndarray:
        return self.q[:, :3]

    @property
    def nu(self) -> np.ndarray:
        return self.zeta[:, :6]


@njit(cache=True)
def _diverged(q, zeta, max_speed, max_rate) -> bool:
    """The guard's divergence test (``LoopGuard.check`` without the poll)."""
    s = 0.0
    for k in range(zeta.shape[0]):
        s += zeta[k]
    for k in range(q.shape[0]):
        s += q[k]
    if not np.isfinite(s):
        return True
    v = np.sqrt(zeta[0] * zeta[0] + zeta[1] * zeta[1] + zeta[2] * zeta[2])
    w = 0.0
    for k in range(3, zeta.shape[0]):
        w = max(w, abs(zeta[k]))
    return v > max_speed or w > max_rate


@njit(cache=True)
def _loop(
    law_id, lp, x, q, zeta, Omega, q_hat, zeta_hat, truth, clock, i0, i_stop, n_rows, t0, dt, nsub,
    guard_every, skip_guard_at, max_speed, max_rate,
    alloc_mode, u_min, u_max, alive, w2, jkp, jkd, jtau,
    shape_times, shapes, shape_offset,
    cur_mode, vc_const, cur, cur_dir, normals, vc_prev, vc,
    chain, th, ch, w,
    T, Q, Z, NUC, TAU, UC, TH, AE, TJ, COLS, status,
):
    """Rows i0 .. i_stop - 1 (see the module docstring); status <- [row reached, code, phase]."""
    nr = Omega.shape[0]
    nj = q.shape[0] - 7
    q1, z1, O1 = np.empty_like(q), np.empty_like(zeta), np.empty_like(Omega)
    nu_cmd = np.zeros(6)
    tau_c = np.zeros(6)
    B6 = np.zeros((6, nr))
    u = np.zeros(nr)
    err = np.zeros(6)
    tau_j = np.zeros(nj)
    status[2] = 0
    for i in range(i0, i_stop):
        status[0] = i
        if guard_every > 0 and i % guard_every == 0 and i != skip_guard_at:
            if _diverged(q, zeta, max_speed, max_rate):
                status[1] = _GUARD
                return
        qm = q if truth else q_hat
        zm = zeta if truth else zeta_hat
        t = clock[0] - t0
        tm = shape_offset + t
        ks = 0
        while ks < shape_times.shape[0] and shape_times[ks] <= tm:
            ks += 1
        code = law_step(law_id, lp, x, qm, zm, vc_prev, t, dt, chain, ch, w, nu_cmd, tau_c, B6, COLS[i])
        if code == _LAW_EVENT:
            status[1] = _LAW_EVENT
            return
        allocate_nb(alloc_mode, B6, tau_c, u_min, u_max, alive, w2, u, err)
        joint_pd_nb(jkp, jkd, jtau, qm[7:], zm[6:], shapes[ks], tau_j)
        T[i] = t
        Q[i] = q
        Z[i] = zeta
        NUC[i] = nu_cmd
        TAU[i] = tau_c
        UC[i] = u
        kernel._thrust(Omega, alive, th.ct, TH[i])
        AE[i] = err
        TJ[i] = tau_j
        if code == _FINISHED:
            status[0] = i + 1
            status[1] = _FINISHED
            return
        if cur_mode == 1:  # eq. 2.72-2.73, as current_velocity_ned then current_step
            for k in range(3):
                vc[k] = cur[0] * cur_dir[k]
            xg = cur[0] - cur[1]
            xg = cur[2] * xg + cur[3] * normals[int(cur[6])]
            cur[6] += 1.0
            cur[0] = min(max(cur[1] + xg, cur[4]), cur[5])
        else:
            for k in range(3):
                vc[k] = vc_const[k]
        if i == n_rows - 1:
            status[0] = n_rows
            status[1] = _DONE
            return
        status[2] = 1  # integrating: an exception now is a failed step
        finite = kernel.plant_step_into(q, zeta, Omega, u, tau_j, vc, dt, nsub, th, ch, w, q1, z1, O1)
        status[2] = 0
        if not finite:
            status[0] = i + 1
            status[1] = _STEP_FAILED
            return
        q[:] = q1
        zeta[:] = z1
        Omega[:] = O1
        clock[0] = clock[0] + dt
        for k in range(3):
            vc_prev[k] = vc[k]
    status[0] = i_stop
    status[1] = _DONE


_BASE = (("t", ()), ("q", ("nq",)), ("zeta", ("nv",)), ("nu_cmd", (6,)), ("tau_c", (6,)), ("thrust_cmd", ("r",)),
         ("thrust", ("r",)), ("alloc_error", (6,)), ("joint_torque", ("nj",)))


class _Buffers:
    """The Trace's arrays, grown by doubling."""

    def __init__(self, plant: Plant, columns, capacity: int):
        dims = {"nq": plant.robot.nq, "nv": plant.robot.nv, "r": plant.thrusters.n, "nj": plant.robot.n_joints}
        self.shapes = {k: tuple(dims.get(d, d) for d in s) for k, s in _BASE}
        self.widths = tuple(columns)
        self.k = sum(w for _, w in self.widths)
        self.capacity = capacity
        self.arrays = {k: np.zeros((capacity,) + s) for k, s in self.shapes.items()}
        self.cols = np.zeros((capacity, self.k))

    def grow(self, at_least: int) -> None:
        cap = max(2 * self.capacity, at_least)
        for k, a in self.arrays.items():
            b = np.zeros((cap,) + a.shape[1:])
            b[: self.capacity] = a
            self.arrays[k] = b
        c = np.zeros((cap, self.k))
        c[: self.capacity] = self.cols
        self.cols, self.capacity = c, cap

    def trimmed(self, n: int) -> tuple[dict, dict]:
        base = {k: a[:n].copy() for k, a in self.arrays.items()}
        cols, o = {}, 0
        for name, w in self.widths:
            cols[name] = self.cols[:n, o].copy() if w == 1 else self.cols[:n, o:o + w].copy()
            o += w
        return base, cols


@dataclass
class _Current:
    """The Gauss-Markov current's constants and state for the loop, normals drawn in blocks."""

    mode: int
    vc_const: np.ndarray
    cur: np.ndarray  # [V_c, V_mean, phi, std sqrt(1 - phi^2), V_min, V_max, next normal]
    direction: np.ndarray
    rng: np.random.Generator | None
    normals: np.ndarray = field(default_factory=lambda: np.zeros(0))
    shared: bool = False  # the rng is the caller's (see reserve)

    @staticmethod
    def of(disturbance, seed: int, dt: float) -> "_Current":
        if isinstance(disturbance, CurrentParams):
            p = disturbance
            phi = math.exp(-dt / p.time_constant_s)
            a, b = p.alpha_rad, p.beta_rad
            d = np.array([math.cos(a) * math.cos(b), math.sin(b), math.sin(a) * math.cos(b)])
            cur = np.array([p.mean_speed_m_s, p.mean_speed_m_s, phi, p.std_m_s * math.sqrt(1.0 - phi * phi),
                            p.min_speed_m_s, p.max_speed_m_s, 0.0])
            return _Current(1, np.zeros(3), cur, d, np.random.default_rng(seed), shared=isinstance(seed, np.random.Generator))
        vc = np.zeros(3) if disturbance is None else np.asarray(disturbance, float).reshape(3).copy()
        require_finite("ocean current v_c_n", vc)
        return _Current(0, vc, np.zeros(7), np.zeros(3), None)

    def reserve(self, steps: int) -> None:
        """At least ``steps`` unused normals from the next one on (draws in stream order)."""
        if self.rng is None:
            return
        pos = int(self.cur[6])
        left = self.normals[pos:] if pos < self.normals.size else np.zeros(0)
        if left.size < steps:
            # a stream the caller shares (seed given as a Generator) is drawn only as far as the
            # next event, so the caller's own draws there stay in stream order
            more = steps - left.size if self.shared else max(steps - left.size, 256)
            self.normals = np.concatenate([left, self.rng.standard_normal(more)])
            self.cur[6] = 0.0


def simulate(
    plant: Plant,
    controller: Controller,
    duration_s: float,
    *,
    state0: State,
    guard: LoopGuard | None = None,
    disturbance: CurrentParams | np.ndarray | None = None,
    seed: int = 0,
    shape=None,
    sensors=(),
    estimator=None,
    monitors=(),
    on_event: Callable[[float, State], None] | None = None,
    allocator: str = "bounded",
) -> Trace:
    """Run ``controller`` on ``plant`` from ``state0`` (its time is the segment's zero) for
    ``duration_s`` (see the module docstring). shape: the joint PD's target (default: state0's
    joint angles held)."""
    dt = plant.dt
    n = int(round(duration_s / dt)) + 1
    spec = plant.robot.spec
    jg = JointGains.from_spec(spec.control)
    tb = plant.thrusters
    w2 = np.square(np.asarray(spec.control.allocation_weights, float))
    alloc_mode = {"bounded": 0, "pinv": 1}[allocator]
    if shape is None:
        shape = ShapeSchedule.fixed(state0.q[7:])
    elif not callable(shape):
        shape = ShapeSchedule.fixed(shape)
    py_shape = not isinstance(shape, ShapeSchedule)
    sched = ShapeSchedule.fixed(shape(0.0)) if py_shape else shape
    shapes = np.asarray(sched.shapes, dtype=float)  # read in place: a caller may move the shape at its events
    cur = _Current.of(disturbance, seed, dt)

    q, zeta, Omega = state0.q.copy(), state0.zeta.copy(), state0.Omega.copy()
    q_hat, zeta_hat = q.copy(), zeta.copy()
    clock = np.array([state0.t])
    t0 = state0.t
    vc_prev, vc_now = np.zeros(3), np.zeros(3)  # the current of the previous and of this step
    buf = _Buffers(plant, controller.columns, min(n, 4096))
    status = np.zeros(3, np.int64)
    work = plant.kernel_work()
    guard_every = guard.steps(dt) if guard is not None else 0
    polled = guard is not None and guard.poll is not None
    periodic = [(m, max(1, int(round(m.period_s / dt))), "monitor") for m in monitors]
    periodic += [(s, max(1, int(round(s.period_s / dt))), "sensor") for s in sensors]
    series: dict[str, tuple[list, list]] = {m.name: ([], []) for m in monitors}
    every_step = py_shape or estimator is not None

    def state_now() -> State:
        return State(float(clock[0]), q.copy(), zeta.copy(), Omega.copy())

    i, skip_guard, done_row, stop_reason, finished, code = 0, -1, -1, None, False, _DONE
    while i < n:
        # Python events at row i, before its control (once: a law event retries the row)
        at_event = False
        if polled and i % guard_every == 0 and i != skip_guard:
            # a view is enough: the check only reads (copies cost as much as the check)
            stop_reason = guard.check(State(float(clock[0]), q, zeta, Omega))
            if stop_reason is not None:
                break
            skip_guard = i
        if (not polled and guard_every > 0 and i % guard_every == 0 and i > done_row
                and any(i % every == 0 for _, every, _ in periodic)
                and _diverged(q, zeta, guard.max_speed_m_s, guard.max_rate_rad_s)):
            # the compiled loop would refuse this row: stop before sampling it
            stop_reason = guard.check(state_now()) or "diverged"
            break
        for obj, every, kind in periodic if i > done_row else ():
            if i % every == 0:
                at_event = True
                st, t = state_now(), float(clock[0] - t0)
                if kind == "monitor":
                    series[obj.name][0].append(t)
                    series[obj.name][1].append(obj.sample(t, st))
                elif estimator is not None:
                    estimator.update(t, obj.name, obj.measure(t, st))
        done_row = i
        if at_event and on_event is not None:
            on_event(float(clock[0] - t0), state_now())
        if py_shape:
            shapes[0] = shape(float(clock[0] - t0))
        if estimator is not None:
            qe, ze = estimator.estimate(state_now())
            q_hat[:], zeta_hat[:] = qe, ze
        # the next row where Python has work
        stop = n if not every_step else i + 1
        if polled:
            stop = min(stop, (i // guard_every + 1) * guard_every)
        for _, every, _ in periodic:
            stop = min(stop, (i // every + 1) * every)
        if stop > buf.capacity:
            buf.grow(stop if stop - buf.capacity > buf.capacity else 0)
        cur.reserve(stop - i)
        a = buf.arrays
        try:
            _loop(
                controller.law_id, controller.params, controller.x, q, zeta, Omega, q_hat, zeta_hat, estimator is None,
                clock, i, stop, n, t0, dt, plant.substeps, guard_every, skip_guard,
                guard.max_speed_m_s if guard else 0.0, guard.max_rate_rad_s if guard else 0.0,
                alloc_mode, tb.min_thrust_n, tb.max_thrust_n, tb.alive, w2, jg.kp, jg.kd, jg.tau_max,
                sched.times_s, shapes, sched.offset_s,
                cur.mode, cur.vc_const, cur.cur, cur.direction, cur.normals, vc_prev, vc_now,
                plant._args, plant._kernel_thrusters, plant._chain, work,
                a["t"], a["q"], a["zeta"], a["nu_cmd"], a["tau_c"], a["thrust_cmd"], a["thrust"], a["alloc_error"],
                a["joint_torque"], buf.cols, status,
            )
        except STEP_FAILURES as exc:
            if status[2] != 1:
                raise
            i, stop_reason = int(status[0]) + 1, f"diverged: {exc}"
            break
        i, code = int(status[0]), int(status[1])
        if code == _FINISHED:
            finished = True
            break
        if code == _LAW_EVENT:
            # the state the law saw: with an estimator the law compares the estimate (e.g. the
            # joints a saturation was computed at), so the event must be answered at it too
            seen = state_now() if estimator is None else State(float(clock[0]), q_hat.copy(), zeta_hat.copy(), Omega.copy())
            controller.on_event(seen, float(clock[0] - t0))
        elif code == _GUARD:
            stop_reason = (guard.check(state_now()) or "diverged") if guard else "diverged"
            break
        elif code == _STEP_FAILED:
            k = i - 1
            _, stop_reason = guarded_step(plant, state_now(), a["thrust_cmd"][k], a["joint_torque"][k], vc_now)
            stop_reason = stop_reason or f"diverged: integration diverged at t = {clock[0] + dt:.3f} s"
            break
    base, cols = buf.trimmed(i)
    final = state_now()
    mons = {k: MonitorSeries(np.array(t), np.array(v)) for k, (t, v) in series.items()}
    return Trace(**base, columns=cols, monitors=mons, stop_reason=stop_reason, finished=finished, final_state=final)

