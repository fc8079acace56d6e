"""Terrain sidecars: the generator's facts about a mesh (``terrain/<mesh>.json``), parsed once.

A sidecar is written by ``world.terrain_gen`` beside a generated mesh (NED, m) and says what
guidance needs and a mesh cannot: which faces are the steep wall and its nominal plane, where
the pipe's axis runs. ``parse_sidecar`` turns the JSON document into a ``TerrainSidecar``,
checking every field the planners read (an error names the file and the field); the rest of
the document (``params``, the bend, the free span) is kept as it was read in ``raw``.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from seasnake.errors import SeasnakeError


class SidecarError(SeasnakeError, ValueError):
    """A sidecar that is not what the generator writes; the message names the file and field."""

    def __init__(self, source: str, field: str, message: str):
        self.source, self.field = source, field
        super().__init__(f"sidecar {source!r}: {field}: {message}")


@dataclass(frozen=True)
class FaceRange:
    """Faces ``[start, stop)`` of the mesh, in mesh order."""

    start: int
    stop: int

    def mask(self, n_faces: int) -> np.ndarray:
        """(n_faces,) bool: True on this range."""
        i = np.arange(n_faces)
        return (i >= self.start) & (i < self.stop)


@dataclass(frozen=True, eq=False)
class WallFace:
    """The steep wall of ``terrain_gen.steep_wall``: it spans north over ``n_range_m`` (m)
    around the plane e = ``nominal_east_m``; ``outward_normal_ned`` (3,) unit, toward the water;
    ``east_profile_m`` (K, 2) [depth, east] m of the nominal face (no along-north waviness)."""

    faces: FaceRange
    n_range_m: tuple[float, float]
    nominal_east_m: float
    outward_normal_ned: np.ndarray
    east_profile_m: np.ndarray

    @property
    def n_mid_m(self) -> float:
        return 0.5 * (self.n_range_m[0] + self.n_range_m[1])


@dataclass(frozen=True, eq=False)
class Pipe:
    """The pipe of ``terrain_gen.pipeline``: its tube faces, its axis ``centreline_ned_m``
    (K, 3) NED m (0.5 m of horizontal arc length apart) and its outer diameter (m)."""

    faces: FaceRange
    centreline_ned_m: np.ndarray
    diameter_m: float


@dataclass(frozen=True, eq=False)
class TerrainSidecar:
    """The facts of one generated terrain. ``wall`` or ``pipe`` is set (its ``kind``);
    ``top_depth_m`` only for a wall. ``as_dict()``: the document as read, for the modules that
    still take the sidecar as a dict (``guidance.patterns.wall_region_from_sidecar``,
    ``sim.pipeline.upper_half_faces``) and for the API."""

    source: str
    name: str
    seabed_depth_m: float
    top_depth_m: float | None
    wall: WallFace | None
    pipe: Pipe | None
    _doc: Mapping[str, Any] = field(repr=False)

    def as_dict(self) -> dict:
        """A copy of the JSON document (changing it changes nothing here)."""
        return copy.deepcopy(dict(self._doc))

    @property
    def kind(self) -> str:
        """'wall' or 'pipeline'."""
        return "wall" if self.wall is not None else "pipeline"


class _Reader:
    """Typed reads of one document, each error naming the file and the dotted field."""

    def __init__(self, doc: Any, source: str):
        if not isinstance(doc, Mapping):
            raise SidecarError(source, "(document)", f"must be a JSON object, got {type(doc).__name__}")
        self.doc, self.source = doc, source

    def get(self, path: str) -> Any:
        cur: Any = self.doc
        for k in path.split("."):
            if not isinstance(cur, Mapping) or k not in cur:
                raise SidecarError(self.source, path, "missing")
            cur = cur[k]
        return cur

    def number(self, path: str) -> float:
        v = self.get(path)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise SidecarError(self.source, path, f"must be a finite number, got {v!r}")
        return float(v)

    def array(self, path: str, shape: tuple[int | None, ...]) -> np.ndarray:
        v = self.get(path)
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise SidecarError(self.source, path, "must be an array of numbers") from None
        want = "(" + ", ".join("K" if s is None else str(s) for s in shape) + ")"
        if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
            raise SidecarError(self.source, path, f"must have shape {want}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise SidecarError(self.source, path, "must hold finite numbers only")
        return a

    def faces(self, path: str) -> FaceRange:
        v = self.get(path)
        if (not isinstance(v, (list, tuple)) or len(v) != 2
                or not all(isinstance(x, int) and not isinstance(x, bool) for x in v) or not 0 <= v[0] < v[1]):
            raise SidecarError(self.source, path, f"must be [start, stop] face indices with 0 <= start < stop, got {v!r}")
        return FaceRange(int(v[0]), int(v[1]))


def parse_sidecar(doc: Any, source: str = "sidecar", n_faces: int | None = None) -> TerrainSidecar:
    """The TerrainSidecar of a parsed JSON document; ``source`` (the file name) is named in
    every SidecarError. A wall sidecar has a ``face`` block, a pipeline one ``centreline_ned_m``.
    Given ``n_faces`` (the mesh's face count), its face index range must lie in the mesh."""
    r = _Reader(doc, source)
    name = str(doc.get("name", Path(source).stem))
    wall = pipe = None
    top = None
    if "face" in doc:
        normal = r.array("face.outward_normal_ned", (3,))
        if abs(np.linalg.norm(normal) - 1.0) > 1e-6:
            raise SidecarError(source, "face.outward_normal_ned", f"must be a unit vector, has norm {np.linalg.norm(normal):.6g}")
        n_range = r.array("face.n_range_m", (2,))
        if not n_range[0] < n_range[1]:
            raise SidecarError(source, "face.n_range_m", f"must be increasing, got {n_range.tolist()}")
        wall = WallFace(r.faces("face.face_index_range"), (float(n_range[0]), float(n_range[1])),
                        r.number("face.nominal_east_m"), normal, r.array("face.east_profile_m", (None, 2)))
        top = r.number("top_depth_m")
    elif "centreline_ned_m" in doc:
        centre = r.array("centreline_ned_m", (None, 3))
        if len(centre) < 2:
            raise SidecarError(source, "centreline_ned_m", f"needs at least 2 points, has {len(centre)}")
        diameter = r.number("pipe_diameter_m")
        if diameter <= 0:
            raise SidecarError(source, "pipe_diameter_m", f"must be > 0, got {diameter:g}")
        pipe = Pipe(r.faces("pipe.face_index_range"), centre, diameter)
    else:
        raise SidecarError(source, "face / centreline_ned_m",
                           f"has neither 'face' (a wall) nor 'centreline_ned_m' (a pipe); keys are {sorted(doc)}")
    bed = r.number("seabed_depth_m")
    if top is not None and not top < bed:
        raise SidecarError(source, "top_depth_m", f"must be above the seabed ({bed:g} m), got {top:g}")
    part, field = (wall, "face.face_index_range") if wall is not None else (pipe, "pipe.face_index_range")
    if n_faces is not None and part.faces.stop > n_faces:
        raise SidecarError(source, field, f"faces up to {part.faces.stop} in a mesh of {n_faces} faces")
    return TerrainSidecar(source, name, bed, top, wall, pipe, copy.deepcopy(dict(doc)))


def load_sidecar(path: str | Path, n_faces: int | None = None) -> TerrainSidecar:
    """The sidecar file ``path`` (JSON), errors naming the file (``n_faces``: as parse_sidecar)."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise SidecarError(p.name, "(document)", f"not valid JSON: {exc}") from None
    return parse_sidecar(doc, p.name, n_faces)
