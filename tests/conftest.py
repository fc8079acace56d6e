"""Shared fixtures: the bundled robot, its model and plant (built once per session)."""

from __future__ import annotations

import copy
import os
import tomllib
from importlib import resources

import pytest

# One BLAS (and OpenMP) thread per test process, set before numpy is first imported (here,
# through seasnake) and inherited by the subprocesses the tests start. OpenBLAS otherwise keeps
# a thread per core that spins while the simulation loop calls it on small matrices: the
# wall-mapping mission with a failed thruster took the same 38 s on 1 or 2 threads but used
# 76 s of CPU on 2, and under pytest-xdist (two workers on two cores) those threads take the
# other worker's core.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from seasnake.physics.simulator import Plant  # noqa: E402
from seasnake.robot import build_model, eely500  # noqa: E402
from seasnake.robot.spec import parse_robot  # noqa: E402


def pytest_collection_modifyitems(config, items):
    """Tests marked ``long`` first, the rest in collection order (a stable sort). Under
    pytest-xdist (--dist loadgroup, pyproject.toml) the xdist_groups of several tests go to the
    workers first (largest first), then single tests in this order: a test of minutes
    collected late would start when the other worker has little left and then run alone. A
    long test moved here leaves its module: give it no module fixture."""
    items.sort(key=lambda item: item.get_closest_marker("long") is None)


@pytest.fixture(scope="session")
def robot():
    return build_model(eely500())


@pytest.fixture(scope="session")
def plant(robot):
    return Plant.create(robot)


def eely500_dict() -> dict:
    """The bundled robot file as a TOML dict, to be modified by tests."""
    text = (resources.files("seasnake.robot") / "robots" / "eely500.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def cylinder_spec(length_m: float = 1.185, radius_m: float = 0.10, mass_kg: float = 50.0, a_m: float = 0.3):
    """A single neutrally buoyant cylinder with five thrusters on its axis: x at the centre,
    y and z pairs at x = +-a (so they can make a pure force or a force plus a moment)."""
    d = copy.deepcopy(eely500_dict())
    d["name"] = "cylinder"
    d["geometry"]["link_lengths_m"] = [length_m]
    d["geometry"]["radius_m"] = radius_m
    d["mass"]["total_dry_mass_kg"] = mass_kg
    d["mass"]["cb_offset_m"] = [0.0, 0.0, 0.0]
    d["thrusters"] = [
        {"name": "x", "link": 1, "position_m": [0.0, 0.0, 0.0], "axis": [1.0, 0.0, 0.0], "max_thrust_n": 1e4, "max_reverse_thrust_n": 1e4},
        {"name": "y+", "link": 1, "position_m": [a_m, 0.0, 0.0], "axis": [0.0, 1.0, 0.0], "max_thrust_n": 1e4, "max_reverse_thrust_n": 1e4},
        {"name": "y-", "link": 1, "position_m": [-a_m, 0.0, 0.0], "axis": [0.0, 1.0, 0.0], "max_thrust_n": 1e4, "max_reverse_thrust_n": 1e4},
        {"name": "z+", "link": 1, "position_m": [a_m, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "max_thrust_n": 1e4, "max_reverse_thrust_n": 1e4},
        {"name": "z-", "link": 1, "position_m": [-a_m, 0.0, 0.0], "axis": [0.0, 0.0, 1.0], "max_thrust_n": 1e4, "max_reverse_thrust_n": 1e4},
    ]
    return parse_robot(d, "cylinder (test)")
