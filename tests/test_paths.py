"""seasnake.paths: the one place that locates the bundled data."""

import re
from pathlib import Path

from seasnake import paths

BACKEND = Path(__file__).resolve().parents[1] / "backend" / "seasnake"


def test_the_bundled_folders_hold_the_examples_and_the_dashboard():
    assert (paths.TERRAIN_DIR / "steep_wall.ply").is_file() and (paths.TERRAIN_DIR / "pipeline.json").is_file()
    assert (paths.MISSIONS_DIR / "demo_wall_mapping.yaml").is_file()
    assert (paths.FRONTEND_DIR / "index.html").is_file()
    assert paths.TERRAIN_DIR.parent == paths.MISSIONS_DIR.parent == paths.REPO_DIR


def test_no_other_module_locates_the_repository_from_its_own_file():
    offenders = [str(p.relative_to(BACKEND)) for p in BACKEND.rglob("*.py")
                 if p.name != "paths.py" and re.search(r"__file__\)\.resolve\(\)\.parents\[", p.read_text())]
    assert offenders == []
