"""Core figures: closed-loop steps per second and real-time factor of the straight-shape surge
case (dynamics at the default integration step + control and allocation at the default 50 Hz,
one core), and the ratio of one full closed-loop step to a bare ``pin.aba`` call."""

from __future__ import annotations

import statistics
import time
import timeit

import numpy as np
import pinocchio as pin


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
