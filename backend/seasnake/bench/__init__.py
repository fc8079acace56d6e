"""``seasnake bench``: speed figures on this machine, as medians over repeated runs.

One module per group under this package (``core``, ``kernel``, ``mission``, ``exports``, ``store``,
``planning``, ``viewer``; ``world`` holds the ``collision``, ``coverage`` and ``trajectory``
groups); the LOS and camera figures come from the bench functions their own modules keep
(``guidance.los``, ``guidance.camera``). Every group returns a flat dict of floats; ``run``
prefixes each key with the group name unless it already starts with it.
"""

from __future__ import annotations

import os
import platform
from collections.abc import Callable

import pinocchio as pin


def machine() -> dict:
    return {
        "machine": platform.machine(),
        "cpu_count": os.cpu_count() or 0,
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
    }


def _world_benches() -> dict[str, Callable[[], dict[str, float]]]:
    """The groups after ``core``, in the order ``run`` times them (imported late: each pulls in
    its part of the package)."""
    from seasnake.bench import exports, kernel, mission, planning, store, viewer, world
    from seasnake.guidance import camera, los

    return {
        "kernel": kernel.bench,
        "mission": mission.bench,
        "exports": exports.bench,
        "store": store.bench,
        "collision": world.collision,
        "planning": planning.bench,
        "coverage": world.coverage,
        "trajectory": world.trajectory,
        "los": los.bench,
        "camera": camera.bench,
        "viewer": viewer.bench,
    }


def run(only: str | None = None, quick: bool = False, progress=None) -> dict:
    """All figures as one flat dict (plus ``machine``)."""
    from seasnake.bench.core import bench_core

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
