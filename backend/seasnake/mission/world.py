"""The world a mission flies in: its terrain, the terrain's sidecar facts and the queries the
planners and monitors ask of it (inside the terrain, seabed depth, collider, ray caster)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from seasnake.mission.errors import MissionRunError
from seasnake.mission.spec import MissionSpec
from seasnake.robot.model import RobotModel
from seasnake.world.sidecar import TerrainSidecar
from seasnake.world.terrain import Terrain


@dataclass(frozen=True, eq=False)
class World:
    """The terrain a mission flies over (optional for joystick-only missions) and its sidecar
    (the generator's facts: wall face, pipe centreline; ``world.sidecar.TerrainSidecar``),
    with lazily built queries (collider, ray caster)."""

    terrain: Terrain | None = None
    sidecar: TerrainSidecar | None = None
    label: str = ""
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def mesh(self):
        if self.terrain is None:
            raise MissionRunError("terrain: this segment needs a terrain, the mission names none")
        return self.terrain.mesh

    def collider(self, robot: RobotModel):
        from seasnake.world.collision import TerrainCollider

        cols = self._cache.setdefault("colliders", {})  # id(robot) -> (robot, collider): the robot kept alive, its id unique
        if id(robot) not in cols:
            cols[id(robot)] = (robot, TerrainCollider(robot, self.mesh))
        return cols[id(robot)][1]

    def caster(self):
        from seasnake.world.raycast import RayCaster

        if "caster" not in self._cache:
            self._cache["caster"] = RayCaster(self.mesh)
        return self._cache["caster"]

    # rays of the inside test: straight up and four tilted 30 deg from it (NED, unit)
    _UP_RAYS = np.array([[0.0, 0.0, -1.0]] + [[0.5 * c, 0.5 * s, -math.sqrt(0.75)] for c, s in ((1, 0), (-1, 0), (0, 1), (0, -1))])

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: points below the terrain surface. A ray upward from a point inside
        leaves through the back of the first face it meets (faces oriented toward the water):
        ray . n > 0. Five upward rays vote (a majority of those that hit decides), so a gap in
        the surface, such as the seabed cut away under an embedded pipe, does not let a point
        under it pass as water; a point no ray hits is above everything: water."""
        P = np.atleast_2d(np.asarray(points, float))
        k = len(self._UP_RAYS)
        O = np.repeat(P, k, axis=0)
        D = np.tile(self._UP_RAYS, (len(P), 1))
        hits = self.caster().first_hits(O, D)
        hit = hits.face >= 0
        back = np.zeros(len(O), bool)
        back[hit] = np.einsum("ij,ij->i", self.mesh.face_normals[hits.face[hit]], D[hit]) > 0.0
        n_hit, n_back = hit.reshape(-1, k).sum(1), back.reshape(-1, k).sum(1)
        return 2 * n_back > n_hit

    def seabed_depth(self, n: np.ndarray, e: np.ndarray) -> np.ndarray:
        """(N,) depth of the first surface below (n, e) seen from the sea surface, m."""
        P = np.column_stack([n, e, np.full(len(n), float(self.mesh.bounds[0, 2]) - 1.0)])
        hits = self.caster().first_hits(P, np.broadcast_to([0.0, 0.0, 1.0], P.shape))
        if np.any(hits.face < 0):
            i = int(np.argmax(hits.face < 0))
            raise MissionRunError(f"terrain: no seabed below (n, e) = ({n[i]:.2f}, {e[i]:.2f}) m")
        return hits.point[:, 2]


def resolve_terrain(spec: MissionSpec, base_dir: Path | None = None) -> World:
    """The World of a mission that names a terrain file, as the CLI resolves it
    (``mission.resolve.FileResolver(base_dir)``: relative paths tried against ``base_dir``, the
    mission file's folder, then the current folder and the repository; a ``<mesh>.json``
    beside the mesh is read as its sidecar). The server resolves stored terrains instead."""
    from seasnake.mission.resolve import FileResolver

    return FileResolver(base_dir).world(spec)
