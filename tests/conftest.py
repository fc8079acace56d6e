"""Shared fixtures: the bundled robot, its model and plant (built once per session); the numba
warm-up before the tests start."""

from __future__ import annotations

import copy
import os
import tomllib
import warnings
from importlib import resources
from pathlib import Path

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


REPO = Path(__file__).resolve().parents[1]
_NUMBA_STAMP = "seasnake/numba_sources"


def _numba_sources() -> dict[str, list[float]]:
    """(mtime, size) of every module with cached numba functions (``cache=True``): numba keys
    its on-disk cache by the same stamp."""
    out = {}
    for path in sorted((REPO / "backend" / "seasnake").rglob("*.py")):
        if "cache=True" in path.read_text(encoding="utf-8"):
            st = path.stat()
            out[str(path.relative_to(REPO))] = [st.st_mtime, st.st_size]
    return out


def _warm_compiled_code() -> None:
    """Compile the numba code once, in this process, before any test: short runs of the
    joystick, waypoint and wall-mapping loops through the runner (the kernel, the engine with
    its laws, the allocation, the inspection law); numba caches them in seasnake.JIT_CACHE_DIR
    (one folder per version of the compiled source, see seasnake.jit_cache). Without
    it, on a fresh checkout each pytest-xdist worker and each run child the server tests start
    (every one a new process) compiles the same code at once, a minute or more of CPU each on
    this 2-core machine, and runs time out. What is not reached here compiles at first use."""
    from seasnake.mission.runner import run_mission
    from seasnake.mission.spec import load_mission, parse_mission

    robot = build_model(eely500())
    joystick = {"type": "joystick", "duration_s": 1.0, "schedule": [{"t_start_s": 0.0, "t_end_s": 1.0, "surge": 1.0}]}
    waypoints = {"type": "waypoints", "points_ned_m": [[0.0, 0.0, 5.0], [2.0, 0.0, 5.0]], "acceptance_radius_m": 1.0}
    run_mission(parse_mission({"version": 1, "segments": [joystick, waypoints]}), base_dir=REPO, robot=robot)
    wall = load_mission(REPO / "missions" / "demo_wall_mapping.yaml")
    line = wall.segments[0].model_copy(update={"width_m": 2.0, "margin_top_m": 10.0, "margin_bottom_m": 17.0, "speed_m_s": 1.0})
    run_mission(wall.model_copy(update={"segments": [line]}), base_dir=REPO, robot=robot)


def pytest_configure(config):
    """The numba warm-up (``_warm_compiled_code``) in the process that starts the tests (the
    pytest-xdist controller, before its workers start), when a module with numba code changed
    since the last warm-up (always on a fresh checkout or without pytest's cache). Not in one
    process (-n 0: each test compiles what it needs, once) nor with SEASNAKE_NO_WARMUP=1."""
    if hasattr(config, "workerinput") or config.option.collectonly or config.option.help:
        return
    if not getattr(config.option, "numprocesses", None) or os.environ.get("SEASNAKE_NO_WARMUP") == "1":
        return
    import seasnake

    cache = getattr(config, "cache", None)
    folder = seasnake.JIT_CACHE_DIR
    sources = {"cache_dir": str(folder), "sources": _numba_sources()}
    # skipped only while the cache folder still holds compiled code (a wiped ~/.cache, another
    # NUMBA_CACHE_DIR or a pruned folder leaves the stamp matching but nothing compiled)
    warm = folder is not None and any(Path(folder).rglob("*.nbi"))
    if cache is not None and warm and cache.get(_NUMBA_STAMP, None) == sources:
        return
    try:
        _warm_compiled_code()
    except Exception as exc:  # the tests that reach the failing code will say what it is
        warnings.warn(f"numba warm-up failed ({type(exc).__name__}: {exc}); the tests compile on first use")
        return
    if cache is not None:
        cache.set(_NUMBA_STAMP, sources)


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
