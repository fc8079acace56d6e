"""Kernel figures (physics.kernel, issue 12 item 2): one evaluation of the equations of motion,
its configuration and velocity passes, the RK4 control step with and without the controller's
terms shared, timed inside numba loops, next to ``pin.aba`` and ``Plant.step`` from Python on
the same model. Timed on the calling thread's CPU clock (least of the repeats), so that other
processes on the machine inflate the figures little. ``seasnake bench --only kernel``."""

from __future__ import annotations

import time
import timeit

import numpy as np
import pinocchio as pin
from numba import njit

from seasnake.physics import kernel
from seasnake.physics.simulator import Plant
from seasnake.robot import build_model, eely500


@njit(cache=True)
def _bench_eval(n, q, zeta, thrust, tau, vc, ch, w, out):
    """n evaluations at alternating configurations (no cache hits)."""
    s = 0.0
    for i in range(n):
        q[7] += 1e-9 if i % 2 == 0 else -1e-9
        kernel.eval_into(q, zeta, thrust, tau, vc, True, ch, w, out)
        s += out[0]
    return s


@njit(cache=True)
def _bench_rhs(n, q, zeta, thrust, tau, vc, ch, w, out):
    """n right-hand sides at one configuration (the velocity pass alone)."""
    s = 0.0
    for i in range(n):
        zeta[0] += 1e-9 if i % 2 == 0 else -1e-9
        kernel.rhs_into(q, zeta, thrust, tau, vc, True, ch, w, out)
        s += out[0]
    return s


@njit(cache=True)
def _bench_configuration(n, q, ch, w):
    """n configuration passes with M and its factor."""
    s = 0.0
    for i in range(n):
        q[7] += 1e-9 if i % 2 == 0 else -1e-9
        kernel.ensure_configuration(q, ch, w, 3)
        s += w.L[0, 0]
    return s


@njit(cache=True)
def _bench_control_step(n, q, zeta, Omega, thrust, tau, vc, dt, n_sub, th, ch, w, M6, tau_ff, B6, nu_cmd):
    """n control periods: control terms at the state, then the plant step (sharing M)."""
    s = 0.0
    for _ in range(n):
        kernel.control_terms_into(q, nu_cmd, ch, w, M6, tau_ff, B6)
        kernel.plant_step_into(q, zeta, Omega, thrust, tau, vc, dt, n_sub, th, ch, w, q, zeta, Omega)
        s += q[0]
    return s


@njit(cache=True)
def _bench_control_step_unshared(n, q, zeta, Omega, thrust, tau, vc, dt, n_sub, th, ch, w, w2, M6, tau_ff, B6, nu_cmd):
    """As ``_bench_control_step`` with the controller on its own workspace (no sharing)."""
    s = 0.0
    for _ in range(n):
        kernel.control_terms_into(q, nu_cmd, ch, w2, M6, tau_ff, B6)
        kernel.plant_step_into(q, zeta, Omega, thrust, tau, vc, dt, n_sub, th, ch, w, q, zeta, Omega)
        s += q[0]
    return s


def bench(n: int = 20000, repeats: int = 5) -> dict[str, float]:
    """Microseconds per call of the kernel's pieces, timed inside numba loops of ``n`` calls,
    next to ``pin.aba`` and ``Plant.step`` from Python on the same model (eely500, a bent
    state with thrust, joint torques and current): the least over ``repeats`` of the calling
    thread's CPU time, so that other processes on the machine inflate the figures little."""
    robot = build_model(eely500())
    plant = Plant.create(robot)
    chain = kernel.ChainArrays.from_model(robot)
    ch = chain.kernel()
    w, w2 = kernel.make_work(ch), kernel.make_work(ch)
    th = plant._kernel_thrusters
    rng = np.random.default_rng(0)
    q = robot.configuration(q_joints=rng.uniform(-0.5, 0.5, robot.n_joints))
    zeta = rng.normal(size=robot.nv) * 0.3
    nr = robot.spec.n_thrusters
    thrust = rng.uniform(-10, 10, nr)
    tau = rng.normal(size=robot.n_joints)
    vc = np.array([0.1, -0.05, 0.0])
    out = np.empty(robot.nv)
    M6, tau_ff, B6 = np.empty((6, 6)), np.empty(6), np.empty((6, nr))
    Omega = np.zeros(nr)
    nu_cmd = np.array([0.3, 0, 0, 0, 0, 0.0])

    def loop(fn, *args, calls=n):
        fn(10, *args)  # compile / load
        times = []
        for _ in range(repeats):
            t0 = time.thread_time()
            fn(calls, *args)
            times.append((time.thread_time() - t0) / calls)
        return min(times) * 1e6

    def py(fn, calls):
        timer = timeit.Timer(fn, timer=time.thread_time)
        return min(timer.repeat(number=calls, repeat=repeats)) / calls * 1e6

    res = {
        "eval_us": loop(_bench_eval, q.copy(), zeta, thrust, tau, vc, ch, w, out),
        "configuration_us": loop(_bench_configuration, q.copy(), ch, w),
        "rhs_us": loop(_bench_rhs, q.copy(), zeta.copy(), thrust, tau, vc, ch, w, out),
    }
    # the control period: control terms at the state, then 1 or 2 RK4 steps (0.02 s or 0.01 s),
    # with and without the first stage reusing the controller's M(q); thrust held, joints free
    no_tau = np.zeros(robot.n_joints)
    for n_sub in (1, 2):
        res[f"control_step_{n_sub}sub_us"] = loop(
            _bench_control_step, q.copy(), zeta.copy(), Omega.copy(), thrust, no_tau, vc, 0.02, n_sub, th, ch, w,
            M6, tau_ff, B6, nu_cmd, calls=n // 4,
        )
        res[f"control_step_{n_sub}sub_unshared_us"] = loop(
            _bench_control_step_unshared, q.copy(), zeta.copy(), Omega.copy(), thrust, no_tau, vc, 0.02, n_sub, th,
            ch, w, w2, M6, tau_ff, B6, nu_cmd, calls=n // 4,
        )
    model, data = robot.model, robot.model.createData()
    zero = np.zeros(robot.nv)
    m = max(n // 4, 1)
    res["pin_aba_python_us"] = py(lambda: pin.aba(model, data, q, zeta, zero), m)
    state = plant.initial_state(q, zeta)
    plant.step(state, thrust, tau, vc)
    res["plant_step_python_us"] = py(lambda: plant.step(state, thrust, tau, vc), m)
    plant.control_terms(q, nu_cmd)
    res["plant_control_terms_python_us"] = py(lambda: plant.control_terms(q, nu_cmd), m)
    args = chain.as_tuple()
    kernel.acceleration(q, zeta, thrust, tau, vc, *args)
    res["legacy_acceleration_python_us"] = py(lambda: kernel.acceleration(q, zeta, thrust, tau, vc, *args), m)
    aba = res["pin_aba_python_us"]
    res["eval_to_aba_ratio"] = res["eval_us"] / aba
    for n_sub in (1, 2):
        res[f"control_step_{n_sub}sub_to_aba_ratio"] = res[f"control_step_{n_sub}sub_us"] / aba
    return res
