"""The numba cache folder follows the compiled source (seasnake.jit_cache)."""

import os
import subprocess
import sys
from pathlib import Path

from seasnake import jit_cache


def _package(tmp_path: Path) -> Path:
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "kernel.py").write_text("from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x + 1\n")
    (pkg / "server.py").write_text("def route():\n    return 1\n")
    return pkg


def test_digest_follows_compiled_modules_only(tmp_path):
    pkg = _package(tmp_path)
    assert [p.name for p in jit_cache.compiled_sources(pkg)] == ["kernel.py"]
    d0 = jit_cache.source_digest(pkg)
    (pkg / "server.py").write_text("def route():\n    return 2\n")  # not compiled: same cache
    assert jit_cache.source_digest(pkg) == d0
    (pkg / "sub" / "kernel.py").write_text("from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x + 2\n")
    d1 = jit_cache.source_digest(pkg)
    assert d1 != d0 and len(d1) == 16


def test_package_points_numba_at_the_digest_folder(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "base")}
    for old in range(jit_cache.KEEP + 2):  # folders of earlier versions, oldest first
        p = tmp_path / "base" / f"src-old{old}"
        p.mkdir(parents=True)
        os.utime(p, (1e9 + old, 1e9 + old))
    code = (
        "import numba, seasnake; from seasnake import jit_cache as j;"
        "print(numba.config.CACHE_DIR); print(j.source_digest())"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout.split()
    assert out[0] == str(tmp_path / "base" / f"src-{out[1]}")
    kept = sorted(p.name for p in (tmp_path / "base").iterdir())
    # the current folder and the KEEP most recent earlier ones
    assert kept == sorted([f"src-{out[1]}"] + [f"src-old{k}" for k in range(2, jit_cache.KEEP + 2)])
