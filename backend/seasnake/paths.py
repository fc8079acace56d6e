"""Where the bundled data lives: the one definition every module uses.

Package data (the robot files) is read through ``importlib.resources``. The example terrains,
missions and the dashboard are not packaged yet (issue 16): they are found under the package's
``data/`` directory when an install ships them there, otherwise in the source tree this package
was installed from (editable install, ``backend/seasnake`` -> repository root).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

# backend/seasnake/paths.py -> the repository root (parents: seasnake, backend, root)
REPO_DIR = Path(__file__).resolve().parents[2]


def _bundled(name: str) -> Path:
    packaged = resources.files("seasnake") / "data" / name
    if packaged.is_dir():
        return Path(str(packaged))
    return REPO_DIR / name


FRONTEND_DIR = _bundled("frontend")
TERRAIN_DIR = _bundled("terrain")
MISSIONS_DIR = _bundled("missions")

