"""One BLAS / OpenMP thread in a run child.

A run is one simulation on one core; a BLAS pool per child (OpenBLAS starts one thread per
core) only contends with the server and the other runs for the machine's cores. Importing this
module sets the thread counts in the environment, which the libraries read when they load:
only run children import it, the fork server first of all its preloads (``worker.PRELOAD``,
before numpy), so every child forked from it starts with one thread. ``pin_threads`` also
sets the pools of libraries already loaded through their own C calls (a spawned child imports
numpy before its entry point runs; threadpoolctl does the same, it is not a dependency).
"""

from __future__ import annotations

import ctypes
import os

THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")

for _k in THREAD_ENV:
    os.environ[_k] = "1"

# (getter, setter) symbol names of the OpenBLAS builds numpy and scipy ship (plain, 64-bit
# interface, scipy-openblas prefixed)
_OPENBLAS = (
    ("openblas_get_num_threads", "openblas_set_num_threads"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
)


def _loaded(word: str) -> list[str]:
    """Paths of the shared libraries loaded in this process whose file name contains ``word``."""
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if ".so" in line}
    except OSError:
        return []
    return sorted(p for p in paths if word in os.path.basename(p).lower())


def blas_threads() -> dict[str, int]:
    """{library file name: its thread count} of every OpenBLAS loaded in this process."""
    out = {}
    for path in _loaded("openblas"):
        lib = ctypes.CDLL(path)
        for get, _ in _OPENBLAS:
            if hasattr(lib, get):
                out[os.path.basename(path)] = int(getattr(lib, get)())
                break
    return out


def pin_threads() -> dict[str, int]:
    """One thread in every OpenBLAS and OpenMP runtime already loaded (those loaded later read
    the environment set at import); returns ``blas_threads()``."""
    for path in _loaded("openblas"):
        lib = ctypes.CDLL(path)
        for _, put in _OPENBLAS:
            if hasattr(lib, put):
                getattr(lib, put)(1)
                break
    for path in _loaded("gomp") + _loaded("libomp") + _loaded("iomp"):
        lib = ctypes.CDLL(path)
        if hasattr(lib, "omp_set_num_threads"):
            lib.omp_set_num_threads(1)
    return blas_threads()
