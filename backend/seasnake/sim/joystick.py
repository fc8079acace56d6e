"""Closed-loop joystick runs, as in the thesis case studies (thesis 4.2-4.3, chapter 5):
speed controller -> allocation -> thrusters -> dynamics, with the joint PD holding the shape.

Each step of ``plant.dt``: measure (perfect state, as in the thesis), compute nu_cmd from
the joystick schedule, tau_c from the speed PID, thrusts from the allocator, joint torques
from the joint PD, then integrate: ``sim.engine.simulate`` with ``sim.laws.JoystickController``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from seasnake.physics.current import CurrentParams
from seasnake.physics.simulator import Plant, State
from seasnake.sim.engine import Trace, simulate
from seasnake.sim.guard import LoopGuard
from seasnake.sim.laws import JoystickController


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


JoystickRun = Trace
"""A joystick run is the engine's Trace (t, q, zeta, nu_cmd, tau_c, thrust_cmd, thrust,
alloc_error, joint_torque, stop_reason; ``sim.engine.Trace``)."""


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
    (a joint schedule; a ``ShapeSchedule`` keeps the loop compiled); default the settings'
    fixed shape. The loop is ``sim.engine.simulate`` with the ``JoystickController``."""
    qd = np.asarray(settings.q_joints_d, float)
    if q0 is None:
        q0 = plant.robot.configuration(q_joints=qd)
    state: State = plant.initial_state(q0) if state0 is None else state0
    ctrl = JoystickController(plant, schedule, settings.feedforward, settings.saturate_command)
    disturbance = settings.current if settings.current is not None else settings.v_c_n
    return simulate(
        plant, ctrl, duration_s, state0=state, guard=guard, disturbance=disturbance, seed=settings.seed,
        shape=qd if shape_at is None else shape_at, allocator=settings.allocator,
    )
