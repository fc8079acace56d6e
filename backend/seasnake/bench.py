"""``seasnake bench``: speed figures on this machine, as medians over repeated runs.

Core figures (issue "core"): closed-loop steps per second and real-time factor of the
straight-shape surge case (dynamics at the default 0.01 s integration step + control and
allocation at the default 50 Hz, one core),
and the ratio of one full closed-loop step to a bare ``pin.aba`` call. World figures come
from the bench functions of ``world.collision``, ``world.planning``, ``world.coverage``,
``guidance.los`` and ``guidance.camera``.
"""

from __future__ import annotations

import os
import platform
import statistics
import time
import timeit
from typing import Callable

import numpy as np
import pinocchio as pin


def machine() -> dict:
    return {
        "machine": platform.machine(),
        "cpu_count": os.cpu_count() or 0,
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
    }


def bench_core(repeats: int = 5, sim_s: float = 30.0) -> dict[str, float]:
    """Closed-loop joystick surge (straight shape) timed ``repeats`` times after a warm-up."""
    from seasnake.physics.simulator import Plant
    from seasnake.robot import build_model, eely500
    from seasnake.sim.joystick import ClosedLoopSettings, run_joystick, thesis_schedule

    robot = build_model(eely500())
    plant = Plant.create(robot)
    schedule = thesis_schedule(0, command_s=sim_s / 2, rest_s=sim_s / 4, lead_s=1.0)
    settings = ClosedLoopSettings(robot.straight())
    run_joystick(plant, schedule, 1.0, settings)  # compile / load the kernels
    n_steps = int(round(sim_s / plant.dt)) + 1
    per_step = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run_joystick(plant, schedule, sim_s, settings)
        per_step.append((time.perf_counter() - t0) / n_steps)
    step_s = statistics.median(per_step)

    model, data = robot.model, robot.model.createData()
    q = robot.configuration()
    v = np.zeros(robot.nv)
    tau = np.zeros(robot.nv)
    aba = []
    for _ in range(repeats):
        aba.append(timeit.timeit(lambda: pin.aba(model, data, q, v, tau), number=20000) / 20000)
    aba_s = statistics.median(aba)

    plant_only = []
    state = plant.initial_state(q)
    thrust = np.full(robot.spec.n_thrusters, 10.0)
    for _ in range(repeats):
        plant_only.append(timeit.timeit(lambda: plant.step(state, thrust), number=2000) / 2000)
    return {
        "core_dt_s": plant.dt,
        "core_integration_dt_s": plant.integration_dt,
        "core_closed_loop_step_median_us": step_s * 1e6,
        "core_closed_loop_steps_per_s": 1.0 / step_s,
        "core_real_time_factor": plant.dt / step_s,
        "core_plant_step_median_us": statistics.median(plant_only) * 1e6,
        "core_pin_aba_median_us": aba_s * 1e6,
        "core_step_to_aba_ratio": step_s / aba_s,
    }


def _world_benches() -> dict[str, Callable[[], dict[str, float]]]:
    from seasnake.guidance import camera, los
    from seasnake.mission import exports, runner, store
    from seasnake.world import collision, coverage, planning

    return {
        "mission": runner.bench,
        "exports": exports.bench,
        "store": store.bench,
        "collision": collision.bench,
        "planning": planning.bench,
        "coverage": coverage.bench,
        "los": los.bench,
        "camera": camera.bench,
    }


def run(only: str | None = None, quick: bool = False, progress=None) -> dict:
    """All figures as one flat dict (plus ``machine``)."""
    out: dict = {"machine": machine()}
    if only in (None, "core"):
        if progress:
            progress("core: closed-loop joystick surge")
        out.update(bench_core(repeats=2 if quick else 5, sim_s=3.0 if quick else 30.0))
    if only not in (None, "core") and only not in _world_benches():
        raise ValueError(f"unknown bench {only!r}: choose core, {', '.join(_world_benches())}")
    if not quick:
        for name, fn in _world_benches().items():
            if only in (None, name):
                if progress:
                    progress(f"{name}")
                out.update({f"{name}_{k}" if not k.startswith(name) else k: v for k, v in fn().items()})
    return out
