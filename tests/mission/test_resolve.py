"""Where a mission's terrain and robot come from (issue 11, item 2; ``mission.resolve``): the
server's StoreResolver knows only stored terrains and bundled robots and never touches the
filesystem with a mission's value; the CLI's FileResolver keeps resolving the files the CLI
user names, relative to the mission file."""

from __future__ import annotations

import builtins
import os
from pathlib import Path

import pytest

from seasnake.mission.resolve import FileResolver, MissionRefError, StoreResolver, bundled_robots
from seasnake.mission.errors import MissionRunError
from seasnake.mission.runner import run_mission
from seasnake.mission.spec import load_mission, parse_mission
from seasnake.mission.store import Store

REPO = Path(__file__).resolve().parents[2]
MISSIONS = REPO / "missions"
ATTACKS = ("/etc/passwd", "../../etc/passwd", "~/.ssh/id_rsa", "file:///etc/passwd", "terrain/../../../etc/passwd",
           "\\\\server\\share\\x.stl", "/proc/self/environ", "steep_wall.ply/../../x")


def joystick(**changes):
    return parse_mission({"version": 1, "sensor_noise": False, "start": {"position_ned_m": [0, 0, 20]},
                          "segments": [{"type": "joystick", "duration_s": 1.0}], **changes})


@pytest.fixture(scope="module")
def seeded(tmp_path_factory):
    s = Store(tmp_path_factory.mktemp("resolve") / "data")
    done = s.seed_examples(REPO / "terrain", REPO / "missions")
    yield s, done
    s.close()


def test_store_resolver_maps_the_example_names_to_the_seeded_ids(seeded):
    store, done = seeded
    res = StoreResolver(store)
    wall = done["terrains"]["steep_wall.ply"]
    for ref in ("terrain/steep_wall.ply", "steep_wall.ply", "steep_wall", wall):
        assert res.check(joystick(terrain=ref)).terrain == wall
    # every example mission file, as it is, checks against the seeded store
    for p in sorted(MISSIONS.glob("*.yaml")):
        spec = res.check(load_mission(p))
        assert spec.terrain is None or store.has_terrain(spec.terrain)
    assert res.check(joystick()).terrain is None
    for name in ("eely500", "EELY500", "Eely500"):
        assert res.check(joystick(robot=name)).robot == name
    assert res.robot(joystick(robot="eely500")).spec.name == "EELY500"


def _refusal(res, **ref) -> tuple[list[str], str]:
    with pytest.raises(MissionRefError) as e:
        res.check(joystick(**ref))
    return [p for p, _, _ in e.value.problems], str(e.value)


@pytest.mark.parametrize("value", ATTACKS)
def test_store_resolver_refuses_paths_alike(seeded, value):
    res = StoreResolver(seeded[0])
    fields, msg = _refusal(res, terrain=value)
    assert fields == ["terrain"]
    _, other = _refusal(res, terrain="no-such-terrain")
    assert msg.replace(repr(value)[:40], "V") .split("(got")[0] == other.split("(got")[0]
    fields, msg = _refusal(res, robot=value)
    assert fields == ["robot"] and "eely500" in msg
    fields, _ = _refusal(res, terrain=value, robot=value)
    assert fields == ["robot", "terrain"]


def test_store_resolver_never_touches_the_filesystem_with_a_mission_value(seeded, monkeypatch, tmp_path):
    """The strongest form of 'no path reaches the filesystem': every way to open, stat or list
    a path is watched while the resolver checks the attacks (and a real file)."""
    real = tmp_path / "real.ply"
    real.write_bytes((REPO / "terrain" / "pipeline.ply").read_bytes())
    values = list(ATTACKS) + [str(real)]
    res = StoreResolver(seeded[0])
    seen: list[str] = []

    def watch(fn):
        def wrapper(path, *a, **kw):
            p = os.fsdecode(path) if isinstance(path, (str, bytes, os.PathLike)) else ""
            if any(v in p or os.path.expanduser(v) in p for v in values):
                seen.append(f"{fn.__name__}({p})")
            return fn(path, *a, **kw)
        return wrapper

    for mod, name in ((os, "stat"), (os, "lstat"), (os, "open"), (os, "access"), (os, "listdir"), (os, "scandir"),
                      (builtins, "open")):
        monkeypatch.setattr(mod, name, watch(getattr(mod, name)))
    for v in values:
        with pytest.raises(MissionRefError):
            res.check(joystick(terrain=v, robot=v))
        with pytest.raises(MissionRefError):
            res.world(joystick(terrain=v))
        with pytest.raises(MissionRefError):
            res.robot(joystick(robot=v))
    monkeypatch.undo()
    assert seen == []


def test_an_ambiguous_name_asks_for_the_id(tmp_path):
    import trimesh

    stl = trimesh.creation.box((4.0, 2.0, 1.0)).export(file_type="stl")
    with Store(tmp_path / "data") as s:
        a = s.add_terrain(stl, "block.stl", up="ned")["id"]
        res = StoreResolver(s)
        assert res.check(joystick(terrain="block.stl")).terrain == a
        b = s.add_terrain(stl, "block.stl", up="ned")["id"]
        fields, msg = _refusal(res, terrain="block")
        assert fields == ["terrain"] and "names 2 stored terrains" in msg and a in msg and b in msg
        assert res.check(joystick(terrain=b)).terrain == b  # the id always works


def test_file_resolver_keeps_the_cli_files(tmp_path):
    """The CLI: paths relative to the mission file, then the current folder and the repository;
    a bundled robot's name or a robot file; errors that name the file (it is the user's own)."""
    here = tmp_path / "m"
    here.mkdir()
    (here / "wall.ply").write_bytes((REPO / "terrain" / "steep_wall.ply").read_bytes())
    (here / "robot.toml").write_text((REPO / "backend" / "seasnake" / "robot" / "robots" / "eely500.toml").read_text())
    files = FileResolver(here)
    assert files.terrain_path(joystick(terrain="wall.ply")) == here / "wall.ply"
    assert files.terrain_path(load_mission(MISSIONS / "demo_wall_mapping.yaml")) == REPO / "terrain" / "steep_wall.ply"
    assert files.world(joystick(terrain="wall.ply")).sidecar is None  # no wall.json beside it
    assert files.robot(joystick(robot="robot.toml")).spec.name == "EELY500"
    assert files.robot(joystick(robot="eely500")).spec.name == "EELY500"
    with pytest.raises(MissionRunError, match="terrain: file 'nowhere.ply' not found"):
        files.world(joystick(terrain="nowhere.ply"))
    with pytest.raises(MissionRunError, match="robot: file 'nowhere.toml' not found"):
        files.robot(joystick(robot="nowhere.toml"))
    assert set(bundled_robots()) == {"eely500"}


def test_run_mission_uses_the_resolver_it_is_given(seeded, robot):
    """The runner does not guess: with a StoreResolver a path is refused before anything runs;
    with the stored terrain's name it flies over the stored mesh."""
    store, done = seeded
    with pytest.raises(MissionRefError):
        run_mission(joystick(terrain=str(REPO / "terrain" / "pipeline.ply")), resolver=StoreResolver(store), robot=robot)
    res = run_mission(joystick(terrain="pipeline"), resolver=StoreResolver(store), robot=robot)
    assert res.status == "completed" and res.recording.meta["terrain"] == "pipeline"


def test_a_sidecar_face_range_past_the_mesh_fails_at_resolve_naming_the_file_and_field(tmp_path, robot):
    """As seasnake run resolves and plans: a pipe face range beyond the mesh is a SidecarError
    naming the sidecar file and field, not an IndexError in the planner."""
    import json
    import shutil

    from seasnake.mission.plan import plan_mission
    from seasnake.mission.spec import load_mission
    from seasnake.mission.world import resolve_terrain
    from seasnake.paths import MISSIONS_DIR, REPO_DIR
    from seasnake.world.sidecar import SidecarError

    (tmp_path / "terrain").mkdir()
    shutil.copy(REPO_DIR / "terrain" / "pipeline.ply", tmp_path / "terrain" / "pipeline.ply")
    doc = json.loads((REPO_DIR / "terrain" / "pipeline.json").read_text())
    doc["pipe"]["face_index_range"] = [0, 10**7]
    (tmp_path / "terrain" / "pipeline.json").write_text(json.dumps(doc))
    spec = load_mission(MISSIONS_DIR / "pipeline_inspection.yaml")
    with pytest.raises(SidecarError, match=r"sidecar 'pipeline.json': pipe.face_index_range: faces up to 10000000 in a mesh of"):
        plan_mission(spec, resolve_terrain(spec, tmp_path), robot)
