"""Terrain meshes: sniff, validate, clean and re-centre user-supplied triangle meshes.

A terrain is a triangle mesh in the NED world frame (x north, y east, z down), metres. Users
upload STL (binary or ASCII), PLY (binary or ASCII), OBJ or GLB; the format is found from the
bytes alone (magic numbers and structure), never from the file name or MIME type.

The load is a pipeline of checks, each with a short name that ``TerrainError.check`` carries:

1. ``format``: the bytes are one of the accepted formats (``sniff_format``).
2. header counts, before anything proportional to them is allocated: ``header_mismatch`` (the
   counts the header claims do not fit the file length), ``too_many_triangles`` /
   ``too_many_vertices`` (over the cap), ``empty`` (no triangles), ``header`` (unreadable header).
3. parse with trimesh (``parse`` if trimesh fails), then the same count checks on what was read,
   ``non_finite`` vertices and ``face_index`` out of range.
4. scale, axis convention (``up``) and re-centring, all in float64.
5. cleaning: exact duplicate vertices merged, degenerate faces (a repeated vertex, or a smallest
   triangle height below ``DEGENERATE_HEIGHT_M``) and duplicate faces (the same three vertices,
   either winding) removed and counted. Open meshes are accepted (walls are open).

``load_terrain`` is a pure function: a failed load leaves no trace in the process (no module
state, no caches); the BVH is built elsewhere, from the returned mesh only.
"""

from __future__ import annotations

import io
import json
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from seasnake.errors import SeasnakeError

# Tolerances, in one place.
DEGENERATE_HEIGHT_M = 1e-9
"""A face whose smallest height (2 area / longest edge) is at most this is degenerate (m).

1 nm is far below anything a 0.1 m radius robot can resolve and far above the float64 rounding
of a cross product of re-centred coordinates (|p| <= 1e4 m gives errors of about 1e-12 m)."""

VERTICES_PER_TRIANGLE_CAP = 3
"""The vertex cap is this times the triangle cap: a triangle soup has exactly 3 per triangle."""

_SNIFF_BYTES = 65536  # how much of the start of a file the text and header checks look at

# Axis conventions: p_ned = R @ p_file (after scaling). All are proper rotations (det +1), so
# face winding and outward normals carry over unchanged.
UP_CONVENTIONS: dict[str, np.ndarray] = {
    # x east, y north, z up (ENU, GIS and most CAD exports): n = y, e = x, d = -z
    "z_up": np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
    # glTF / Blender-to-glTF convention: x east, y up, z south: n = -z, e = x, d = -y
    "y_up": np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
    # already NED
    "ned": np.eye(3),
}

# Magic numbers of common non-mesh files, so that the error can say what the file looks like.
_FOREIGN_MAGIC: tuple[tuple[bytes, str], ...] = (
    (b"\x89PNG\r\n\x1a\n", "a PNG image"),
    (b"\xff\xd8\xff", "a JPEG image"),
    (b"GIF87a", "a GIF image"),
    (b"GIF89a", "a GIF image"),
    (b"%PDF", "a PDF document"),
    (b"PK\x03\x04", "a ZIP archive"),
    (b"\x1f\x8b", "a gzip archive"),
    (b"BZh", "a bzip2 archive"),
    (b"\xfd7zXZ\x00", "an xz archive"),
    (b"7z\xbc\xaf\x27\x1c", "a 7z archive"),
    (b"\x7fELF", "an ELF executable"),
    (b"II*\x00", "a TIFF image"),
    (b"MM\x00*", "a TIFF image"),
    (b"RIFF", "a RIFF (WAV/AVI/WebP) file"),
)

# First tokens an OBJ line may start with (Wavefront OBJ specification).
_OBJ_KEYWORDS = frozenset(
    b"v vt vn vp f l p o g s mg mtllib usemtl usemap maplib lod cstype deg bmat step curv curv2 "
    b"surf parm trim hole scrv sp end con ctech stech bevel c_interp d_interp shadow_obj "
    b"trace_obj".split()
)

FORMATS = ("stl_binary", "stl_ascii", "ply", "obj", "glb")
_TRIMESH_TYPE = {"stl_binary": "stl", "stl_ascii": "stl", "ply": "ply", "obj": "obj", "glb": "glb"}


class TerrainError(SeasnakeError, ValueError):
    """A terrain file failed a check. ``check`` is its short name, ``source`` the file name."""

    def __init__(self, check: str, message: str, source: str | None = None):
        self.check = check
        self.source = source
        where = f"terrain {source!r}" if source else "terrain"
        super().__init__(f"{where} failed check {check!r}: {message}")


@dataclass(frozen=True, eq=False)
class Terrain:
    """A validated terrain mesh in NED world coordinates.

    ``mesh`` holds vertices (V, 3) float64 in metres, NED, relative to ``origin_m``; faces (F, 3).
    ``origin_m`` (3,) is the NED offset (m) taken out by re-centring, so the world position of a
    vertex is ``mesh.vertices + origin_m``; with ``up="ned"`` and ``scale=1`` that is exactly the
    file's coordinates. Treat the mesh as read-only: the collision BVH is built from it once.
    """

    mesh: trimesh.Trimesh
    origin_m: np.ndarray
    name: str
    removed_degenerate: int = 0
    removed_duplicate: int = 0
    source_format: str = ""
    source_resolution_m: float = 0.0
    """Spacing of the file's number type at its largest coordinate (m, after scale): what the
    file itself can resolve. Float32 files (binary STL, GLB) in UTM coordinates carry ~0.5 m."""

    def stats(self) -> dict:
        """Facts about the mesh as JSON-ready values (lengths in m, area in m^2; bounds (2, 3)
        are min and max corners relative to ``origin``)."""
        m = self.mesh
        return dict(
            name=self.name,
            format=self.source_format,
            triangles=int(len(m.faces)),
            vertices=int(len(m.vertices)),
            bounds=np.asarray(m.bounds, dtype=float).tolist(),
            area_m2=float(m.area),
            watertight=bool(m.is_watertight),
            origin=[float(x) for x in self.origin_m],
            removed_degenerate=int(self.removed_degenerate),
            removed_duplicate=int(self.removed_duplicate),
            source_resolution_m=float(self.source_resolution_m),
        )


# --------------------------------------------------------------------------------------------
# format sniffing


def _is_text(head: bytes) -> bool:
    """True if ``head`` looks like a text file: no NUL bytes and few control characters."""
    if b"\x00" in head:
        return False
    if not head:
        return True
    control = sum(head.count(bytes([c])) for c in range(32) if c not in (9, 10, 12, 13))
    return control <= len(head) // 1000


def _stl_binary_count(data: bytes) -> int | None:
    if len(data) < 84:
        return None
    return struct.unpack_from("<I", data, 80)[0]


def _looks_obj(head: bytes) -> bool:
    """Every complete non-blank, non-comment line of ``head`` starts with an OBJ keyword and at
    least one is a vertex (``v``)."""
    lines = head.splitlines()
    if len(head) == _SNIFF_BYTES and lines:
        lines = lines[:-1]  # the last line may be cut
    seen_vertex = False
    for raw in lines:
        line = raw.strip()
        if not line or line.startswith(b"#"):
            continue
        token = line.split(None, 1)[0]
        if token not in _OBJ_KEYWORDS:
            return False
        seen_vertex |= token == b"v"
    return seen_vertex


def sniff_format(data: bytes) -> str | None:
    """The mesh format of ``data`` from its content, one of ``FORMATS``, or None.

    Binary STL has no magic number: it is recognised by its structure, an 80-byte header, a
    uint32 triangle count and 50-byte records. An exact length match identifies it; a file of
    whole 50-byte records that is neither text nor another known type is taken as a binary STL
    whose header count is wrong (reported later as ``header_mismatch``).
    """
    if data[:4] == b"glTF":
        return "glb"
    if data[:4] in (b"ply\n", b"ply\r"):
        return "ply"
    n = _stl_binary_count(data)
    if n is not None and 84 + 50 * n == len(data):
        return "stl_binary"
    if any(data.startswith(magic) for magic, _ in _FOREIGN_MAGIC):
        return None
    head = data[:_SNIFF_BYTES]
    if _is_text(head):
        stripped = head.lstrip()
        if stripped[:5].lower() == b"solid" and re.search(rb"(?i)\bendsolid\b", data[-4096:]):
            return "stl_ascii"
        if _looks_obj(head):
            return "obj"
        return None
    if n is not None and (len(data) - 84) % 50 == 0:
        return "stl_binary"
    return None


def _describe_unknown(data: bytes) -> str:
    for magic, what in _FOREIGN_MAGIC:
        if data.startswith(magic):
            return f"the content is {what}, not a mesh"
    head = data[:_SNIFF_BYTES]
    if _is_text(head):
        return "the content is text but neither an ASCII STL (solid ... endsolid) nor an OBJ"
    msg = "the content matches none of binary STL, PLY, GLB (magic 'glTF')"
    n = _stl_binary_count(data)
    if n is not None:
        msg += (
            f"; read as a binary STL its header says {n} triangles ({84 + 50 * n} bytes) but "
            f"the file has {len(data)} bytes, not a whole number of 50-byte records"
        )
    return msg


# --------------------------------------------------------------------------------------------
# header checks (nothing proportional to the claimed counts is allocated here)


def _check_caps(name: str, triangles: int, vertices: int | None, cap: int, what: str) -> None:
    if triangles > cap:
        raise TerrainError(
            "too_many_triangles",
            f"{what} {triangles} triangles, cap is {cap} ({triangles - cap} over)",
            name,
        )
    vcap = VERTICES_PER_TRIANGLE_CAP * cap
    if vertices is not None and vertices > vcap:
        raise TerrainError(
            "too_many_vertices",
            f"{what} {vertices} vertices, cap is {vcap} ({vertices - vcap} over)",
            name,
        )
    if triangles == 0:
        raise TerrainError("empty", f"{what} 0 triangles", name)


def _precheck_stl_binary(data: bytes, name: str, cap: int) -> None:
    n = _stl_binary_count(data)
    expected = 84 + 50 * n
    if expected != len(data):
        raise TerrainError(
            "header_mismatch",
            f"binary STL header says {n} triangles ({expected} bytes) but the file has "
            f"{len(data)} bytes (room for {(len(data) - 84) // 50} triangles)",
            name,
        )
    _check_caps(name, n, None, cap, "binary STL header says")


def _precheck_stl_ascii(data: bytes, name: str, cap: int) -> None:
    n = sum(1 for _ in re.finditer(rb"(?i)\bendfacet\b", data))
    _check_caps(name, n, None, cap, "ASCII STL has")


_PLY_SIZES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1,
    "short": 2, "ushort": 2, "int16": 2, "uint16": 2,
    "int": 4, "uint": 4, "int32": 4, "uint32": 4,
    "float": 4, "float32": 4, "double": 8, "float64": 8,
}  # fmt: skip


def _ply_header(data: bytes, name: str) -> tuple[str, list[tuple[str, int, int]], int]:
    """Parse a PLY header: (format, [(element, count, min record bytes)], body offset)."""
    end = re.search(rb"end_header[ \t]*\r?\n", data[:_SNIFF_BYTES])
    if end is None:
        raise TerrainError("header", f"PLY header has no end_header in {_SNIFF_BYTES} bytes", name)
    fmt = None
    elements: list[list] = []
    for raw in data[: end.start()].decode("latin-1").splitlines()[1:]:
        tok = raw.split()
        if not tok or tok[0] in ("comment", "obj_info"):
            continue
        try:
            if tok[0] == "format":
                fmt = tok[1]
            elif tok[0] == "element":
                elements.append([tok[1], int(tok[2]), 0])
            elif tok[0] == "property" and elements:
                el = elements[-1]
                if tok[1] == "list":
                    # a face list holds at least 3 indices; other lists may be empty
                    min_items = 3 if el[0] == "face" else 0
                    el[2] += _PLY_SIZES[tok[2]] + min_items * _PLY_SIZES[tok[3]]
                else:
                    el[2] += _PLY_SIZES[tok[1]]
        except (IndexError, KeyError, ValueError) as exc:
            raise TerrainError("header", f"PLY header line {raw!r} unreadable ({exc})", name)
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise TerrainError("header", f"PLY format {fmt!r} is not ascii or binary", name)
    if any(count < 0 for _, count, _ in elements):
        raise TerrainError("header", "PLY header has a negative element count", name)
    return fmt, [tuple(e) for e in elements], end.end()


def _precheck_ply(data: bytes, name: str, cap: int) -> None:
    fmt, elements, body = _ply_header(data, name)
    counts = {el: n for el, n, _ in elements}
    nf, nv = counts.get("face", 0), counts.get("vertex", 0)
    _check_caps(name, nf, nv, cap, "PLY header says")
    available = len(data) - body
    if fmt == "ascii":
        lines = data.count(b"\n", body) + (0 if data.endswith(b"\n") else 1)
        needed = sum(n for _, n, _ in elements)
        if lines < needed:
            raise TerrainError(
                "header_mismatch",
                f"PLY header says {nv} vertices and {nf} faces ({needed} lines) but the body "
                f"has {lines} lines",
                name,
            )
    else:
        needed = sum(n * size for _, n, size in elements)
        if available < needed:
            raise TerrainError(
                "header_mismatch",
                f"PLY header says {nv} vertices and {nf} faces (at least {needed} bytes) but the "
                f"body has {available} bytes",
                name,
            )


def _precheck_obj(data: bytes, name: str, cap: int) -> None:
    # each face line is at least one triangle; polygons are checked again after triangulation
    nf = sum(1 for _ in re.finditer(rb"(?m)^[ \t]*f[ \t]", data))
    nv = sum(1 for _ in re.finditer(rb"(?m)^[ \t]*v[ \t]", data))
    _check_caps(name, nf, nv, cap, "OBJ has")


_GLTF_COMPONENT = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_GLTF_TYPE = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _precheck_glb(data: bytes, name: str, cap: int) -> None:
    if len(data) < 20:
        raise TerrainError("header_mismatch", f"GLB has {len(data)} bytes, a header needs 20", name)
    _, version, length = struct.unpack_from("<4sII", data, 0)
    if version != 2:
        raise TerrainError("header", f"GLB version {version}, only 2 is supported", name)
    if length != len(data):
        raise TerrainError(
            "header_mismatch", f"GLB header says {length} bytes but the file has {len(data)}", name
        )
    json_len, json_type = struct.unpack_from("<I4s", data, 12)
    if json_type != b"JSON" or 20 + json_len > len(data):
        raise TerrainError(
            "header_mismatch",
            f"GLB first chunk is {json_type!r} of {json_len} bytes; expected JSON within "
            f"{len(data) - 20} bytes",
            name,
        )
    try:
        gltf = json.loads(data[20 : 20 + json_len])
    except (ValueError, RecursionError) as exc:  # RecursionError: nested past the parser's depth
        raise TerrainError("header", f"GLB JSON chunk unreadable ({exc})", name)
    bin_len = 0
    at = 20 + json_len
    if at + 8 <= len(data):
        chunk_len, chunk_type = struct.unpack_from("<I4s", data, at)
        if chunk_type == b"BIN\x00":
            bin_len = min(chunk_len, len(data) - at - 8)
    required = set(gltf.get("extensionsRequired", []))
    if required:
        raise TerrainError(
            "format", f"GLB requires unsupported extensions {sorted(required)}", name
        )

    try:
        accessors = gltf.get("accessors", [])
        views = gltf.get("bufferViews", [])
        buffers = gltf.get("buffers", [])
        for i, buf in enumerate(buffers):
            if "uri" not in buf and buf.get("byteLength", 0) > bin_len:
                raise TerrainError(
                    "header_mismatch",
                    f"GLB buffer {i} says {buf['byteLength']} bytes, the BIN chunk has {bin_len}",
                    name,
                )
        for i, view in enumerate(views):
            buf = buffers[view.get("buffer", 0)]
            end = view.get("byteOffset", 0) + view["byteLength"]
            if end > buf.get("byteLength", 0):
                raise TerrainError(
                    "header_mismatch",
                    f"GLB bufferView {i} ends at byte {end}, its buffer has "
                    f"{buf.get('byteLength')}",
                    name,
                )
        for i, acc in enumerate(accessors):
            if "bufferView" not in acc:
                continue
            view = views[acc["bufferView"]]
            elem = _GLTF_COMPONENT[acc["componentType"]] * _GLTF_TYPE[acc["type"]]
            stride = view.get("byteStride", elem)
            count = int(acc["count"])
            need = acc.get("byteOffset", 0) + (max(count - 1, 0) * stride + elem if count else 0)
            if need > view["byteLength"]:
                raise TerrainError(
                    "header_mismatch",
                    f"GLB accessor {i} claims {count} elements ({need} bytes), its bufferView "
                    f"holds {view['byteLength']} bytes",
                    name,
                )
        # how often each mesh is instanced by the node graph (at least once when unreferenced)
        uses = [0] * len(gltf.get("meshes", []))
        for node in gltf.get("nodes", []):
            if "mesh" in node:
                uses[node["mesh"]] += 1
        triangles = vertices = 0
        for m, mesh in enumerate(gltf.get("meshes", [])):
            for prim in mesh.get("primitives", []):
                n_pos = int(accessors[prim["attributes"]["POSITION"]]["count"])
                n = int(accessors[prim["indices"]]["count"]) if "indices" in prim else n_pos
                mode = prim.get("mode", 4)
                tri = n // 3 if mode == 4 else max(n - 2, 0) if mode in (5, 6) else 0
                triangles += tri * max(uses[m], 1)
                vertices += n_pos * max(uses[m], 1)
    except TerrainError:
        raise
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise TerrainError("header", f"GLB JSON chunk inconsistent ({exc!r})", name)
    _check_caps(name, triangles, vertices, cap, "GLB accessors say")


_PRECHECK = {
    "stl_binary": _precheck_stl_binary,
    "stl_ascii": _precheck_stl_ascii,
    "ply": _precheck_ply,
    "obj": _precheck_obj,
    "glb": _precheck_glb,
}


def _source_dtype_resolution(fmt: str, data: bytes, max_abs: float) -> float:
    """Spacing of the file's coordinate number type at ``max_abs`` (same unit as the file)."""
    if fmt in ("stl_binary", "glb"):
        return float(np.spacing(np.float32(max_abs)))
    if fmt == "ply":
        head = data[:_SNIFF_BYTES]
        if re.search(rb"property\s+(float32|float)\s+x\b", head):
            return float(np.spacing(np.float32(max_abs)))
    return float(np.spacing(np.float64(max_abs)))  # text or double: float64 after parsing


# --------------------------------------------------------------------------------------------
# cleaning


def _first_of_groups(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group identical rows of ``rows`` (N, k), groups numbered in order of first appearance.

    Returns (first (G,) index of each group's first row, group (N,) of every row). A stable
    lexsort, not ``np.unique(axis=0)``, whose structured-array sort is ~4x slower.
    """
    if len(rows) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    order = np.lexsort(rows.T[::-1])
    srt = rows[order]
    starts = np.concatenate([[True], np.any(srt[1:] != srt[:-1], axis=1)])
    sorted_group = np.cumsum(starts) - 1
    first = order[starts]  # stable sort: the first of each run has the smallest index
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    group = np.empty(len(rows), dtype=np.int64)
    group[order] = rank[sorted_group]
    return np.sort(first), group


def _merge_exact(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge bit-identical vertices (-0.0 equals 0.0), keeping the order of first appearance.

    vertices (V, 3) float64, faces (F, 3) int -> (V', 3), (F, 3) with remapped indices.
    """
    first, group = _first_of_groups(vertices)
    return vertices[first], group[faces]


def _clean(
    vertices: np.ndarray, faces: np.ndarray
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Remove degenerate and duplicate faces and unreferenced vertices.

    vertices (V, 3) float64 m (already merged), faces (F, 3) int64
    -> (vertices, faces, n_degenerate, n_duplicate). Face and vertex order are kept (first
    occurrence wins).
    """
    tri = vertices[faces]  # (F, 3, 3)
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        height = np.where(edges > 0, area2 / edges, 0.0)
    repeated = (
        (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    )
    degenerate = repeated | (height <= DEGENERATE_HEIGHT_M)
    faces = faces[~degenerate]
    keep, _ = _first_of_groups(np.sort(faces, axis=1))
    n_dup = len(faces) - len(keep)
    faces = faces[keep]
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    new_index = np.cumsum(used) - 1
    return vertices[used], new_index[faces], int(degenerate.sum()), n_dup


# --------------------------------------------------------------------------------------------
# public API


def load_terrain(
    data: bytes,
    name: str,
    *,
    scale: float = 1.0,
    up: str = "z_up",
    max_triangles: int = 5_000_000,
    recentre_threshold_m: float = 10_000.0,
) -> Terrain:
    """Load, validate and clean a terrain mesh from the bytes of an STL, PLY, OBJ or GLB file.

    data: the file's bytes; name: used in messages only (never to choose the format).
    scale: multiplies file coordinates to give metres (finite, > 0).
    up: axis convention of the file, a key of ``UP_CONVENTIONS``: "z_up" (x east, y north,
        z up), "y_up" (glTF: x east, y up, z south) or "ned".
    max_triangles: cap on triangles; vertices are capped at 3x this.
    recentre_threshold_m: an axis whose largest |coordinate| (m, NED) exceeds this is shifted
        by its bounding-box centre rounded to whole metres (kept in ``Terrain.origin_m``); the
        shift is done in float64 on the parsed coordinates, before any float32 conversion.
        Axes below the threshold, usually depth, are left alone so true depths survive.

    Raises TerrainError naming the failed check, the file and the measured value.
    """
    # -- arguments
    if not isinstance(scale, (int, float, np.floating)) or not np.isfinite(scale) or scale <= 0:
        raise TerrainError("scale", f"scale must be finite and > 0, got {scale!r}", name)
    if up not in UP_CONVENTIONS:
        raise TerrainError("up", f"up must be one of {sorted(UP_CONVENTIONS)}, got {up!r}", name)
    if int(max_triangles) != max_triangles or max_triangles < 1:
        raise TerrainError(
            "cap", f"max_triangles must be a positive integer, got {max_triangles!r}", name
        )
    if not np.isfinite(recentre_threshold_m) or recentre_threshold_m <= 0:
        raise TerrainError(
            "recentre_threshold",
            f"recentre_threshold_m must be finite and > 0, got {recentre_threshold_m!r}",
            name,
        )
    max_triangles = int(max_triangles)
    if not isinstance(data, bytes):
        data = bytes(data)

    # -- content sniffing and header counts, before anything proportional to them is allocated
    if len(data) == 0:
        raise TerrainError("empty", "the file has 0 bytes", name)
    fmt = sniff_format(data)
    if fmt is None:
        raise TerrainError(
            "format",
            f"{_describe_unknown(data)}; accepted are STL (binary or ASCII), PLY, OBJ and GLB",
            name,
        )
    _PRECHECK[fmt](data, name, max_triangles)

    # -- parse
    try:
        scene = trimesh.load_scene(
            io.BytesIO(data), file_type=_TRIMESH_TYPE[fmt], process=False
        )
        meshes = [g for g in scene.geometry.values() if isinstance(g, trimesh.Trimesh)]
        mesh = scene.to_mesh() if meshes else None
    except Exception as exc:  # trimesh raises many types on malformed input
        raise TerrainError("parse", f"trimesh could not read the {fmt} data: {exc!r}", name)
    if mesh is None or len(mesh.faces) == 0:
        raise TerrainError("empty", f"the {fmt} data holds 0 triangles", name)
    vertices = np.array(mesh.vertices, dtype=np.float64)  # (V, 3) file units
    faces = np.array(mesh.faces, dtype=np.int64)  # (F, 3)
    del scene, meshes, mesh
    _check_caps(name, len(faces), len(vertices), max_triangles, f"the parsed {fmt} has")
    finite = np.isfinite(vertices).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise TerrainError(
            "non_finite",
            f"{len(bad)} of {len(vertices)} vertices are not finite "
            f"(first: vertex {bad[0]} = {vertices[bad[0]].tolist()})",
            name,
        )
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise TerrainError(
            "face_index",
            f"face indices span [{faces.min()}, {faces.max()}], valid is [0, {len(vertices) - 1}]",
            name,
        )

    # -- merge bit-identical vertices on the file's own numbers (exact, no tolerance)
    vertices, faces = _merge_exact(vertices, faces)

    # -- units, axes and local origin, all float64
    p_ned = (scale * vertices) @ UP_CONVENTIONS[up].T
    if not np.isfinite(p_ned).all():
        raise TerrainError("non_finite", f"coordinates overflow after scale {scale}", name)
    lo, hi = p_ned.min(axis=0), p_ned.max(axis=0)
    big = np.maximum(np.abs(lo), np.abs(hi)) > recentre_threshold_m
    origin = np.where(big, np.round(0.5 * (lo + hi)), 0.0)
    p_ned = p_ned - origin
    resolution = scale * _source_dtype_resolution(fmt, data, float(np.abs(vertices).max()))

    # -- degenerate and duplicate faces, measured in metres
    p_ned, faces, n_degenerate, n_duplicate = _clean(p_ned, faces)
    if len(faces) == 0:
        raise TerrainError(
            "empty", f"all {n_degenerate + n_duplicate} faces are degenerate or duplicate", name
        )

    out = trimesh.Trimesh(vertices=p_ned, faces=faces, process=False, validate=False)
    origin.setflags(write=False)
    return Terrain(
        mesh=out,
        origin_m=origin,
        name=name,
        removed_degenerate=n_degenerate,
        removed_duplicate=n_duplicate,
        source_format=fmt,
        source_resolution_m=resolution,
    )


def load_terrain_file(path: str | Path, name: str | None = None, **kw) -> Terrain:
    """``load_terrain`` on the bytes of the file at ``path``; ``name`` defaults to its name."""
    path = Path(path)
    return load_terrain(path.read_bytes(), name if name is not None else path.name, **kw)
