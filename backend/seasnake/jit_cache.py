"""Where numba keeps seasnake's compiled code: one folder per version of the compiled source.

numba's on-disk cache checks only the file that defines a function. The engine's loop
(``sim.engine._loop``) and the law dispatcher (``sim.laws.law_step``) inline functions from
other modules (the kernel, the compiled laws, the allocation), so an edit there left the old
machine code in use without a word (seen: a changed parameter layout run with the previous
layout). Keying the cache folder by a digest of every module that holds ``@njit`` code makes
any such edit start from an empty cache; the previous folders are pruned.

``configure()`` must run before the first ``@njit(cache=True)`` decorator is applied, which
``seasnake/__init__.py`` guarantees. ``NUMBA_CACHE_DIR``, when set, is the base folder instead
of ``$XDG_CACHE_HOME/seasnake/numba`` (default ``~/.cache/seasnake/numba``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
KEEP = 3  # folders of earlier versions kept (another checkout or a running server may use them)


def compiled_sources(package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """The package's modules that define numba-compiled functions, sorted by path."""
    out = []
    for path in sorted(package_dir.rglob("*.py")):
        try:
            if "@njit" in path.read_text(encoding="utf-8"):
                out.append(path)
        except OSError:
            continue
    return out


def source_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """16 hex digits over the relative paths and contents of ``compiled_sources``."""
    h = hashlib.sha256()
    for path in compiled_sources(package_dir):
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def base_dir() -> Path:
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "seasnake" / "numba"


def _prune(base: Path, current: Path) -> None:
    try:
        others = [p for p in base.glob("src-*") if p.is_dir() and p != current]
        others.sort(key=lambda p: p.stat().st_mtime, reverse=True)
        for p in others[KEEP:]:
            shutil.rmtree(p, ignore_errors=True)
    except OSError:
        pass


def configure() -> Path | None:
    """Point numba's cache at ``base_dir()/src-<digest>``; returns the folder (None when it
    cannot be created: numba then falls back to its own locations)."""
    import numba

    folder = base_dir() / f"src-{source_digest()}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)  # most recently used first when pruning
    except OSError:
        return None
    numba.config.CACHE_DIR = str(folder)
    _prune(folder.parent, folder)
    return folder
