"""Where a mission's ``terrain`` and ``robot`` come from: a resolver that the caller chooses
(issue 11). The runner never guesses: whoever runs a mission gives ``run_mission`` the World
and the robot model, or a resolver that makes them.

``FileResolver(base_dir)``: the CLI (``seasnake run``, ``seasnake mission check``), the benches
and tests. Files the CLI user named: a ``terrain`` path is tried relative to the mission file's
folder ``base_dir``, then the current folder, then the repository (the examples'
``terrain/steep_wall.ply``); a ``<mesh>.json`` beside the mesh is its sidecar. ``robot``: a
bundled robot's name (``eely500``) or a robot TOML file, relative to ``base_dir`` or the current
folder. Its errors may show paths: they are the CLI user's own.

``StoreResolver(store)``: the server (REST API, 3D viewer, run worker). ``terrain`` is a stored
terrain's id, or the name or file name of exactly one stored terrain (``steep_wall``,
``steep_wall.ply``, or ``terrain/steep_wall.ply`` as the example missions spell the seeded
terrain), which ``check`` rewrites to the id; ``robot`` is a bundled robot's name (the store
keeps no robot files). A reference is only compared with the store's rows and the bundled
names, never used as a path: no value from a mission reaches the filesystem. Its errors
(``MissionRefError``, answered 422) name the field and echo the value, never a server path or
whether some path exists: every unknown reference gets the same message.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

from seasnake.mission.errors import MissionRunError
from seasnake.mission.world import World
from seasnake.paths import REPO_DIR
from seasnake.mission.spec import MissionError, MissionSpec
from seasnake.robot import build_model, eely500
from seasnake.robot.model import RobotModel
from seasnake.robot.spec import RobotSpec, load_robot
from seasnake.world.sidecar import load_sidecar, parse_sidecar


class MissionRefError(MissionError):
    """A mission's ``terrain`` or ``robot`` names nothing the resolver knows; ``problems``
    holds (field, message, value) per field. The API answers 422."""

    def __init__(self, problems: list[tuple[str, str, object]]):
        super().__init__("mission", problems)


class Resolver(Protocol):
    """What a mission's references resolve to, for one kind of caller."""

    def check(self, spec: MissionSpec) -> MissionSpec:
        """The spec with its references in canonical form, or MissionRefError naming the
        field. Cheap: loads no mesh."""

    def world(self, spec: MissionSpec) -> World:
        """The terrain (and its sidecar) the mission flies over (an empty World if none)."""

    def robot(self, spec: MissionSpec) -> RobotModel:
        """The robot model, with the mission's damping profile when it names one."""


def bundled_robots() -> dict[str, RobotSpec]:
    """The robots shipped with seasnake, by lower-case name."""
    return {s.name.lower(): s for s in (eely500(),)}


def _model(robot_spec: RobotSpec, spec: MissionSpec) -> RobotModel:
    return build_model(robot_spec.with_hydrodynamics_profile(spec.hydrodynamics_profile))


def bundled_robot(spec: MissionSpec) -> RobotSpec:
    """The bundled robot ``spec.robot`` names (case-insensitive; None: the EELY500), or
    MissionRefError('robot'): the server's robots (the store keeps no robot files)."""
    if spec.robot is None:
        return eely500()
    robots = bundled_robots()
    found = robots.get(spec.robot.lower())
    if found is None:
        raise MissionRefError([("robot", ROBOT_REFUSED.format(names=sorted(robots)), spec.robot)])
    return found


def bundled_model(spec: MissionSpec) -> RobotModel:
    """The model of ``bundled_robot(spec)`` with the mission's damping profile."""
    return _model(bundled_robot(spec), spec)


# --------------------------------------------------------------------------------------------
# the CLI's: files


class FileResolver:
    """Files the CLI user named (module doc); ``base_dir``: the mission file's folder."""

    def __init__(self, base_dir: str | Path | None = None):
        self.base_dir = Path(base_dir) if base_dir is not None else None

    def terrain_path(self, spec: MissionSpec) -> Path | None:
        if spec.terrain is None:
            return None
        cands = [Path(spec.terrain)]
        if not cands[0].is_absolute():
            cands = [d / spec.terrain for d in (self.base_dir, Path.cwd(), REPO_DIR) if d is not None]
        path = next((p for p in cands if p.is_file()), None)
        if path is None:
            raise MissionRunError(f"terrain: file {spec.terrain!r} not found (looked in {', '.join(str(c.parent) for c in cands)})")
        return path

    def robot_spec(self, spec: MissionSpec) -> RobotSpec:
        if spec.robot is None:
            return eely500()
        bundled = bundled_robots().get(spec.robot.lower())
        if bundled is not None:
            return bundled
        p = Path(spec.robot)
        if not p.is_absolute() and self.base_dir is not None and (self.base_dir / p).is_file():
            p = self.base_dir / p
        if not p.is_file():
            raise MissionRunError(f"robot: file {spec.robot!r} not found (and not a bundled robot: {sorted(bundled_robots())})")
        return load_robot(p)

    def check(self, spec: MissionSpec) -> MissionSpec:
        self.terrain_path(spec)
        self.robot_spec(spec)
        return spec

    def world(self, spec: MissionSpec) -> World:
        from seasnake.world.terrain import load_terrain_file

        path = self.terrain_path(spec)
        if path is None:
            return World()
        terrain = load_terrain_file(path, up=spec.terrain_up)
        side = path.with_suffix(".json")
        return World(terrain, load_sidecar(side, len(terrain.mesh.faces)) if side.is_file() else None, str(path))

    def robot(self, spec: MissionSpec) -> RobotModel:
        return _model(self.robot_spec(spec), spec)


# --------------------------------------------------------------------------------------------
# the server's: the store's rows and the bundled robots


TERRAIN_REFUSED = "no stored terrain has this id or name (the server opens no file a mission names: upload it)"
ROBOT_REFUSED = "not a bundled robot {names} (the server opens no file a mission names)"


def terrain_names(t: dict) -> set[str]:
    """The references that name a stored terrain row besides its id: its name, its file name
    and ``terrain/<file name>`` (how the example missions name the seeded terrains)."""
    return {t["name"], t["filename"], f"terrain/{t['filename']}"}


class StoreResolver:
    """Stored terrains and bundled robots (module doc); ``store``: a ``mission.store.Store``."""

    def __init__(self, store):
        self.store = store

    def terrain_id(self, ref: str) -> str:
        """The id of the stored terrain ``ref`` names; MissionRefError('terrain') otherwise."""
        if self.store.has_terrain(ref):
            return ref
        hits = [t for t in self.store.list_terrains() if ref in terrain_names(t)]
        if len(hits) == 1:
            return hits[0]["id"]
        if hits:
            ids = ", ".join(t["id"] for t in hits[:10])
            raise MissionRefError([("terrain", f"names {len(hits)} stored terrains (ids {ids}): give the id", ref)])
        raise MissionRefError([("terrain", TERRAIN_REFUSED, ref)])

    def check(self, spec: MissionSpec) -> MissionSpec:
        problems, tid = [], spec.terrain
        try:
            bundled_robot(spec)
        except MissionRefError as exc:
            problems += exc.problems
        if tid is not None:
            try:
                tid = self.terrain_id(tid)
            except MissionRefError as exc:
                problems += exc.problems
        if problems:
            raise MissionRefError(problems)
        return spec if tid == spec.terrain else spec.model_copy(update={"terrain": tid})

    def world(self, spec: MissionSpec) -> World:
        if spec.terrain is None:
            return World()
        tid = self.terrain_id(spec.terrain)
        t = self.store.get_terrain(tid)
        side = self.store.terrain_sidecar(tid)
        terrain = self.store.load_terrain(tid)
        return World(terrain, None if side is None else parse_sidecar(side, t["filename"], len(terrain.mesh.faces)), t["name"])

    def robot(self, spec: MissionSpec) -> RobotModel:
        return bundled_model(spec)
