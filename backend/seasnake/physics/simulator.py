"""The plant: robot state and the fixed-step integration of its dynamics.

``Plant.step(state, thrust_cmd, tau_joint, v_c_n)`` advances one control period ``dt`` with the
commands held (zero-order hold, as a digital controller would apply them), integrated in
``substeps`` RKMK4 steps. Saturation and failed thrusters are applied here, so no caller can
command a dead or saturated thruster into producing force.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numba
import numpy as np

from seasnake.errors import NonFiniteError, require_finite
from seasnake.physics import kernel
from seasnake.physics.hydro import LinkHydro
from seasnake.physics.thrusters import ThrusterBank
from seasnake.robot.model import RobotModel

DEFAULT_INTEGRATION_DT_S = 0.01
"""Default integration step (s): two RKMK4 steps per 0.02 s control period. Chosen by measured
accuracy (docs/engine.md; asserted at the default in tests/physics): thesis-case trajectories
(straight and U, surge/sway/heave, physical profile) within 0.0009% of the distance travelled
and 0.017% of the peak speed of a 10x finer step (limit 1%); ideal-fluid energy within 6.9e-8
of the initial kinetic energy over 100 s (limit 1e-6). 0.02 s (one step per period) is stable
and keeps trajectories within 0.016% / 0.27%, but its energy excursion, 1.16e-6, fails the
1e-6 limit, so the default stays 0.01 s; ``integration_dt`` remains a parameter of
``Plant.create``."""

DEFAULT_CONTROL_DT_S = 0.02
"""Default control period (s): controllers run at 50 Hz and hold their commands over two
integration steps, as a digital vehicle controller would."""


@dataclass(frozen=True)
class State:
    """Full plant state at time ``t`` (s).

    q: (nq,) Pinocchio configuration [p_n (3, NED m); quaternion x y z w; joints (rad)].
    zeta: (nv,) [nu (6, BODY frame: u v w m/s, p q r rad/s); joint rates (rad/s)].
    Omega: (r,) thruster shaft speeds (rad/s).
    """

    t: float
    q: np.ndarray
    zeta: np.ndarray
    Omega: np.ndarray

    @property
    def p_n(self) -> np.ndarray:
        return self.q[:3]

    @property
    def quat_wxyz(self) -> np.ndarray:
        return self.q[[6, 3, 4, 5]]

    @property
    def nu(self) -> np.ndarray:
        return self.zeta[:6]

    @property
    def q_joints(self) -> np.ndarray:
        return self.q[7:]

    @property
    def q_joints_dot(self) -> np.ndarray:
        return self.zeta[6:]


@dataclass(frozen=True)
class Plant:
    """Dynamics + thrusters of one robot at a fixed step. Immutable; ``step`` is pure (its
    result depends on its arguments only). The compiled kernel's scratch (``kernel_work``) is
    one workspace per calling thread, which also caches M(q) of the last configuration seen.

    For compiled loops (sim.engine): ``_chain`` (kernel.KernelChain), ``_kernel_thrusters``
    (kernel.KernelThrusters) and a workspace from ``kernel.make_work(plant._chain)`` are the
    arguments of ``kernel.plant_step_into`` / ``kernel.control_terms_into``; ``_args`` and
    ``_thr_args`` those of the allocating API (``kernel.rk4_step`` etc.)."""

    robot: RobotModel
    thrusters: ThrusterBank
    dt: float = DEFAULT_CONTROL_DT_S  # control period: one ``step`` advances this much
    hydro: LinkHydro | None = None
    substeps: int = 2  # integration steps per control period (commands held over dt)
    _args: tuple = field(init=False, repr=False, compare=False)  # the chain for the allocating kernel API
    _thr_args: tuple = field(init=False, repr=False, compare=False)
    _chain: kernel.KernelChain = field(init=False, repr=False, compare=False)
    _kernel_thrusters: kernel.KernelThrusters = field(init=False, repr=False, compare=False)
    _works: dict = field(init=False, repr=False, compare=False)  # thread id -> kernel.KernelWork
    _entries: dict = field(init=False, repr=False, compare=False)  # kernel function -> compiled entry point
    _zero_tau: np.ndarray = field(init=False, repr=False, compare=False)
    _zero_vc: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"integration step dt must be > 0 s, got {self.dt!r}")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {self.substeps!r}")
        chain = kernel.ChainArrays.from_model(self.robot, self.hydro)
        object.__setattr__(self, "_args", chain.as_tuple())
        object.__setattr__(self, "_chain", chain.kernel())
        object.__setattr__(self, "_works", {})
        object.__setattr__(self, "_entries", {})
        object.__setattr__(self, "_zero_tau", np.zeros(self.robot.n_joints))
        object.__setattr__(self, "_zero_vc", np.zeros(3))
        tb = self.thrusters
        model_id = 1 if tb.model == "yoerger" else 0
        object.__setattr__(
            self, "_thr_args", (tb.alive, tb.max_thrust_n, tb.min_thrust_n, model_id, tb.time_constant_s, tb.alpha, tb.beta, tb.ct)
        )
        th = kernel.KernelThrusters(
            np.ascontiguousarray(tb.alive, dtype=np.bool_), np.ascontiguousarray(tb.max_thrust_n, dtype=float),
            np.ascontiguousarray(tb.min_thrust_n, dtype=float), model_id, float(tb.time_constant_s), float(tb.alpha),
            float(tb.beta), float(tb.ct),
        )
        object.__setattr__(self, "_kernel_thrusters", th)

    @staticmethod
    def create(
        robot: RobotModel,
        failed_thrusters=(),
        control_dt: float = DEFAULT_CONTROL_DT_S,
        integration_dt: float = DEFAULT_INTEGRATION_DT_S,
        hydro: LinkHydro | None = None,
    ) -> "Plant":
        """A plant stepping ``control_dt`` per call, integrated in steps of ``integration_dt``
        (which must divide the control period)."""
        n = control_dt / integration_dt
        if not (np.isfinite(n) and n >= 1 - 1e-9 and abs(n - round(n)) < 1e-6):
            raise ValueError(
                f"integration_dt = {integration_dt!r} s must divide control_dt = {control_dt!r} s into whole steps"
            )
        return Plant(robot, ThrusterBank.from_spec(robot.spec, failed_thrusters), control_dt, hydro, int(round(n)))

    @property
    def integration_dt(self) -> float:
        return self.dt / self.substeps

    def kernel_work(self) -> kernel.KernelWork:
        """The calling thread's kernel workspace (made on first use). ``control_terms`` and
        ``step`` share it, so a step from the state whose control terms were just computed
        reuses M(q) in its first RK stage."""
        key = threading.get_ident()
        w = self._works.get(key)
        if w is None:
            w = self._works[key] = kernel.make_work(self._chain)
        return w

    def _entry(self, fn, args):
        """The compiled entry point of the kernel function ``fn`` for these argument types
        (compiled or loaded from numba's cache on first use). Calling it skips the dispatcher's
        type resolution, about 6 us per call with the chain and workspace namedtuples, so the
        callers pass arguments of exactly the first call's types: 1-D float64 C arrays of
        checked shapes, a float, an int and the plant's own tuples."""
        ep = self._entries.get(fn)
        if ep is None:
            ep = self._entries[fn] = fn.compile(tuple(numba.typeof(a) for a in args))
        return ep

    def _vector(self, name: str, v, n: int) -> np.ndarray:
        a = np.ascontiguousarray(v, dtype=float)
        if a.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
        return a

    def initial_state(self, q: np.ndarray, zeta: np.ndarray | None = None, t: float = 0.0) -> State:
        q = np.asarray(q, float).copy()
        require_finite("initial configuration q", q)
        zeta = np.zeros(self.robot.nv) if zeta is None else np.asarray(zeta, float).copy()
        require_finite("initial velocity zeta", zeta)
        return State(t, q, zeta, np.zeros(self.thrusters.n))

    def thrust(self, state: State) -> np.ndarray:
        """(r,) N produced by the thrusters in ``state``."""
        return self.thrusters.thrust(state.Omega)

    def step(
        self,
        state: State,
        thrust_cmd: np.ndarray,
        tau_joint: np.ndarray | None = None,
        v_c_n: np.ndarray | None = None,
    ) -> State:
        """Advance one step. thrust_cmd (r,) N, tau_joint (n_joints,) N m, v_c_n (3,) m/s NED.

        Raises NonFiniteError naming the input or the state that became non-finite."""
        r, nv = self.thrusters.n, self.robot.nv
        T_cmd = self._vector("thrust command", thrust_cmd, r)  # saturated and failure-masked in the kernel
        tau = self._zero_tau if tau_joint is None else self._vector("joint torque command", tau_joint, nv - 6)
        vc = self._zero_vc if v_c_n is None else self._vector("ocean current", v_c_n, 3)
        q0 = self._vector("configuration q", state.q, nv + 1)
        z0 = self._vector("velocity zeta", state.zeta, nv)
        O0 = self._vector("shaft speeds Omega", state.Omega, r)
        q1, z1, O1 = np.empty(nv + 1), np.empty(nv), np.empty(r)
        args = (q0, z0, O0, T_cmd, tau, vc, float(self.dt), int(self.substeps), self._kernel_thrusters, self._chain,
                self.kernel_work(), q1, z1, O1)
        finite = self._entry(kernel.plant_step_into, args)(*args)
        # name the culprit only when the result is not finite
        if not finite:
            for name, v in (("thrust command", thrust_cmd), ("joint torque command", tau), ("ocean current", vc)):
                require_finite(name, v)
            raise NonFiniteError("state", f"integration diverged at t = {state.t + self.dt:.3f} s")
        return State(state.t + self.dt, q1, z1, O1)

    def control_terms(self, q: np.ndarray, nu_cmd: np.ndarray):
        """(M6 (6,6), tau_ff (6,), B6 (6,r)) at q for a controller; see kernel.control_terms."""
        M6, tau_ff, B6 = np.empty((6, 6)), np.empty(6), np.empty((6, self.thrusters.n))
        args = (self._vector("configuration q", q, self.robot.nq), self._vector("nu_cmd", nu_cmd, 6), self._chain,
                self.kernel_work(), M6, tau_ff, B6)
        self._entry(kernel.control_terms_into, args)(*args)
        return M6, tau_ff, B6
