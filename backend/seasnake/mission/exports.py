"""Exports of a Recording for other tools: CSV (spreadsheets, pandas) and MCAP (Foxglove).

CSV. ``recording.csv``: one header row ``name [unit]`` per flat column (``p_n.e [m]``,
``thrust.t7 [N]``; unit ``1`` = dimensionless), then one row per sample. Numbers are Python's
shortest round-trip ``repr`` of the float64, so reading them back gives the same bits; NaN (a value
that does not apply to the segment) is an **empty field**, what pandas and spreadsheets read as
missing (``numpy.genfromtxt(..., delimiter=",")`` gives NaN); infinities are ``inf``/``-inf``.
Events are not rows: ``events.csv`` (``t [s],kind,segment,message``) holds them.

MCAP, JSON message encoding with JSON-Schema schemas named after Foxglove's (``foxglove.*``),
so Foxglove's 3D, Plot, Raw Messages and Log panels read it:

- ``/tf`` foxglove.FrameTransform, parent ``world``, children ``link1`` .. ``link5`` (link
  centres) and ``camera`` (its x axis is the optical axis): 6 messages per exported sample.
  Samples are taken at most every 1 / ``max_rate_hz`` s (20 Hz by default: the recorder's 5 Hz
  passes unchanged); rows whose pose is not finite are skipped.
- ``/terrain`` foxglove.SceneUpdate: the mesh as one TriangleListPrimitive in ``world``
  (vertices as they are, shared through ``indices``), once at the start.
- ``/robot`` foxglove.SceneUpdate: a cylinder per link and an arrow along the camera axis, each
  locked to its frame, once at the start; ``/track``: the head path as a line in ``world``.
- ``/seasnake/state`` seasnake.State: one message per recorded sample with every flat column,
  nested by column (``p_n.e`` is the message path ``/seasnake/state.p_n.e``); NaN and
  infinities become ``null`` (JSON has no NaN); units are in the schema and the channel metadata.
- ``/seasnake/events`` foxglove.Log (level from the kind) with the event's ``kind``,
  ``segment`` and ``t_s`` as extra fields.
- Metadata records ``seasnake.summary`` and ``seasnake.meta`` (each value a JSON string) and
  an attachment ``recording_header.json`` (columns, units, events, meta, summary).

Log times are ``t0_ns`` + mission time in ns (``t0_ns`` = 0: the run starts at the epoch).

Frames. Foxglove's 3D panel is Z-up, so the world frame is exported as ENU: a NED position
(n, e, d) becomes (e, n, -d), and a NED rotation R (body -> NED) becomes T R with
T = [[0, 1, 0], [1, 0, 0], [0, 0, -1]] (det T = +1, a proper rotation). T acts on the world side
only: the body frames keep their own axes (x forward, y starboard, z down), so in Foxglove a
link's z axis points down when the robot is level. Terrain vertices are converted with T too.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from pathlib import Path
from typing import Any, Iterable

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from seasnake.errors import SeasnakeError
from seasnake.mission.recording import Recording, plain_json, write_atomic
from seasnake.robot.quaternion import xyzw_from_wxyz

T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
WORLD_FRAME = "world"
CAMERA_FRAME = "camera"
TOPIC_TF = "/tf"
TOPIC_TERRAIN = "/terrain"
TOPIC_ROBOT = "/robot"
TOPIC_TRACK = "/track"
TOPIC_STATE = "/seasnake/state"
TOPIC_EVENTS = "/seasnake/events"

# foxglove.Log levels
_LOG_INFO, _LOG_WARNING, _LOG_ERROR = 2, 3, 4
_EVENT_LEVEL = {"saturation": _LOG_WARNING, "warning": _LOG_WARNING, "cancelled": _LOG_WARNING, "collision": _LOG_ERROR, "failed": _LOG_ERROR}


class ExportError(SeasnakeError, ValueError):
    """A recording cannot be exported as asked; names the column or option."""


# --------------------------------------------------------------------------------------------
# NED -> ENU


def ned_to_enu_position(p_ned: np.ndarray) -> np.ndarray:
    """(..., 3) ENU positions (m) of (..., 3) NED positions: (n, e, d) -> (e, n, -d)."""
    p = np.asarray(p_ned, dtype=float)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


def ned_to_enu_rotation(R_ned: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations body -> ENU of (..., 3, 3) rotations body -> NED: T R (the body
    axes are kept)."""
    return np.einsum("ij,...jk->...ik", T_ENU_NED, np.asarray(R_ned, dtype=float))


def frame_names(robot) -> tuple[str, ...]:
    """Child frame names of ``/tf``: link1 .. linkN, then camera."""
    return tuple(f"link{i + 1}" for i in range(len(robot.link_frame_ids))) + (CAMERA_FRAME,)


def frame_poses_ned(recording: Recording, robot, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Placements in NED of the link centres and the camera for the given rows (default all):
    positions (r, F, 3) m and rotations (r, F, 3, 3) frame -> NED, F = links + 1 (camera last),
    by Pinocchio forward kinematics of q = [p_n, quat xyzw (normalised), q_joints]."""
    rows = np.arange(len(recording)) if rows is None else np.asarray(rows, dtype=int)
    p_n, quat, qj = recording["p_n"], recording["quat_nb"], recording["q_joints"]
    if qj.shape[1] != robot.n_joints:
        raise ExportError(f"recording column 'q_joints' has {qj.shape[1]} joints, robot {robot.spec.name!r} has {robot.n_joints}")
    fids = tuple(robot.link_frame_ids) + (robot.camera_frame_id,)
    data = robot.model.createData()
    pos = np.empty((rows.size, len(fids), 3))
    rot = np.empty((rows.size, len(fids), 3, 3))
    q = np.empty(robot.nq)
    for k, i in enumerate(rows):
        qw = quat[i]
        q[0:3] = p_n[i]
        q[3:7] = xyzw_from_wxyz(qw / np.linalg.norm(qw))
        q[7:] = qj[i]
        pin.framesForwardKinematics(robot.model, data, q)
        for j, f in enumerate(fids):
            X = data.oMf[f]
            pos[k, j] = X.translation
            rot[k, j] = X.rotation
    return pos, rot


# --------------------------------------------------------------------------------------------
# CSV


def csv_header(recording: Recording) -> list[str]:
    """``name [unit]`` for every flat column, in ``Recording.flat()`` order."""
    return [f"{name} [{unit}]" for name, unit, _ in recording.flat()]


def _float_strings(a: np.ndarray) -> list[str]:
    out = [repr(x) for x in np.asarray(a, dtype=np.float64).tolist()]
    for i in np.flatnonzero(np.isnan(a)).tolist():
        out[i] = ""
    return out


def csv_bytes(recording: Recording) -> bytes:
    """The CSV text (UTF-8, ``\\n`` line ends) described in the module docstring."""
    cols = [_float_strings(series) for _, _, series in recording.flat()]
    lines = [",".join(csv_header(recording))]
    lines += [",".join(row) for row in zip(*cols)]
    return ("\n".join(lines) + "\n").encode("utf-8")


def write_csv(recording: Recording, path: str | Path) -> Path:
    """Write ``csv_bytes`` atomically to ``path``."""
    return write_atomic(Path(path), csv_bytes(recording))


def events_csv_bytes(recording: Recording) -> bytes:
    """``t [s],kind,segment,message`` one row per event (segment empty when none)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t [s]", "kind", "segment", "message"])
    for e in recording.events:
        w.writerow([repr(float(e.t_s)), e.kind, "" if e.segment is None else int(e.segment), e.message])
    return buf.getvalue().encode("utf-8")


def write_events_csv(recording: Recording, path: str | Path) -> Path:
    return write_atomic(Path(path), events_csv_bytes(recording))


# --------------------------------------------------------------------------------------------
# JSON schemas (written after Foxglove's documented message schemas)


def _num(desc: str) -> dict:
    return {"type": "number", "description": desc}


def _xyz(title: str, desc: str, keys: str = "xyz") -> dict:
    return {"title": title, "type": "object", "description": desc, "properties": {k: _num(f"{k} component") for k in keys}}


def _time(desc: str) -> dict:
    return {
        "title": "time",
        "type": "object",
        "description": desc,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
    }


def _duration(desc: str) -> dict:
    return {"title": "duration", "type": "object", "description": desc, "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}


def _pose(desc: str) -> dict:
    return {
        "title": "foxglove.Pose",
        "type": "object",
        "description": desc,
        "properties": {
            "position": _xyz("foxglove.Vector3", "position in 3D space, m"),
            "orientation": _xyz("foxglove.Quaternion", "orientation in 3D space", "xyzw"),
        },
    }


def _color(desc: str) -> dict:
    return {"title": "foxglove.Color", "type": "object", "description": desc, "properties": {k: _num(f"{k} in 0..1") for k in "rgba"}}


def _array(items: dict, desc: str) -> dict:
    return {"type": "array", "items": items, "description": desc}


SCHEMA_FRAME_TRANSFORM = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of transform"),
        "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
        "child_frame_id": {"type": "string", "description": "Name of the child frame"},
        "translation": _xyz("foxglove.Vector3", "Translation component of the transform, m"),
        "rotation": _xyz("foxglove.Quaternion", "Rotation component of the transform", "xyzw"),
    },
}

_TRIANGLES = {
    "title": "foxglove.TriangleListPrimitive",
    "type": "object",
    "description": "A primitive representing a set of triangles or a surface tiled by triangles",
    "properties": {
        "pose": _pose("Origin of triangles relative to reference frame"),
        "points": _array(_xyz("foxglove.Point3", "vertex, m"), "Vertices, as triples unless indices are given"),
        "color": _color("Solid color for the whole shape"),
        "colors": _array(_color("vertex color"), "Per-vertex colors"),
        "indices": _array({"type": "integer", "minimum": 0}, "Indices into points, three per triangle"),
    },
}
_CYLINDER = {
    "title": "foxglove.CylinderPrimitive",
    "type": "object",
    "description": "A cylinder; its flat faces are perpendicular to its z axis",
    "properties": {
        "pose": _pose("Centre and orientation of the cylinder"),
        "size": _xyz("foxglove.Vector3", "Size of the bounding box, m (x, y diameters, z height)"),
        "bottom_scale": _num("0-1, bottom diameter / bounding box"),
        "top_scale": _num("0-1, top diameter / bounding box"),
        "color": _color("Color of the cylinder"),
    },
}
_ARROW = {
    "title": "foxglove.ArrowPrimitive",
    "type": "object",
    "description": "An arrow along the x axis of its pose",
    "properties": {
        "pose": _pose("Position of the arrow's tail and orientation"),
        "shaft_length": _num("m"),
        "shaft_diameter": _num("m"),
        "head_length": _num("m"),
        "head_diameter": _num("m"),
        "color": _color("Color of the arrow"),
    },
}
_LINE = {
    "title": "foxglove.LinePrimitive",
    "type": "object",
    "description": "A series of points connected by lines",
    "properties": {
        "type": {"type": "integer", "enum": [0, 1, 2], "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
        "pose": _pose("Origin of lines relative to reference frame"),
        "thickness": _num("Line thickness"),
        "scale_invariant": {"type": "boolean", "description": "thickness in screen pixels (true) or m (false)"},
        "points": _array(_xyz("foxglove.Point3", "point, m"), "Points along the line"),
        "color": _color("Solid color for the whole line"),
        "colors": _array(_color("point color"), "Per-point colors"),
        "indices": _array({"type": "integer", "minimum": 0}, "Indices into points"),
    },
}
SCHEMA_SCENE_UPDATE = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": _array(
            {
                "title": "foxglove.SceneEntityDeletion",
                "type": "object",
                "properties": {"timestamp": _time("Timestamp of the deletion"), "type": {"type": "integer", "enum": [0, 1]}, "id": {"type": "string"}},
            },
            "Scene entities to delete",
        ),
        "entities": _array(
            {
                "title": "foxglove.SceneEntity",
                "type": "object",
                "description": "A visual element in a 3D scene",
                "properties": {
                    "timestamp": _time("Timestamp of the entity"),
                    "frame_id": {"type": "string", "description": "Frame of reference"},
                    "id": {"type": "string", "description": "Identifier for the entity"},
                    "lifetime": _duration("Time after which the entity is removed; zero: never"),
                    "frame_locked": {"type": "boolean", "description": "Follow frame_id as it moves (true)"},
                    "metadata": _array(
                        {"title": "foxglove.KeyValuePair", "type": "object", "properties": {"key": {"type": "string"}, "value": {"type": "string"}}},
                        "Additional user-provided metadata",
                    ),
                    "arrows": _array(_ARROW, "Arrow primitives"),
                    "cubes": _array({"type": "object"}, "Cube primitives"),
                    "spheres": _array({"type": "object"}, "Sphere primitives"),
                    "cylinders": _array(_CYLINDER, "Cylinder primitives"),
                    "lines": _array(_LINE, "Line primitives"),
                    "triangles": _array(_TRIANGLES, "Triangle list primitives"),
                    "texts": _array({"type": "object"}, "Text primitives"),
                    "models": _array({"type": "object"}, "Model primitives"),
                },
            },
            "Scene entities to add or replace",
        ),
    },
}
SCHEMA_LOG = {
    "title": "foxglove.Log",
    "description": "A log message (a seasnake event, with its kind, segment and mission time)",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of the event"),
        "level": {"type": "integer", "enum": [0, 1, 2, 3, 4, 5], "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"},
        "name": {"type": "string", "description": "Process or node name: the event kind"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
        "kind": {"type": "string", "description": "segment_start, segment_end, saturation, collision, warning, failed, cancelled"},
        "segment": {"type": ["integer", "null"], "description": "mission segment index"},
        "t_s": _num("mission time, s"),
    },
}


def state_schema(recording: Recording) -> dict:
    """JSON Schema of ``/seasnake/state``: one property per column (an object of its components
    for a 2-D column), values numbers or null, units in the descriptions."""
    props: dict[str, Any] = {"timestamp": _time("Timestamp of the sample")}
    nullable = ["number", "null"]
    for c in recording.columns:
        desc = f"{c.description}, {c.unit}"
        if c.components:
            props[c.name] = {"type": "object", "description": desc, "properties": {k: {"type": nullable, "description": f"{c.name}.{k}, {c.unit}"} for k in c.components}}
        else:
            props[c.name] = {"type": nullable, "description": desc}
    return {"title": "seasnake.State", "description": "One recorded sample of a seasnake run (null: not applicable)", "type": "object", "properties": props}


# --------------------------------------------------------------------------------------------
# MCAP


def _stamp(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


_IDENTITY_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _entity(ns: int, frame_id: str, ident: str, *, frame_locked: bool, **prims) -> dict:
    e = {
        "timestamp": _stamp(ns),
        "frame_id": frame_id,
        "id": ident,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
    }
    for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[k] = prims.get(k, [])
    return e


def _mesh_arrays(terrain_mesh) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices and (F, 3) faces of a Terrain (its ``mesh``), a trimesh or any object
    with ``vertices`` and ``faces``; the vertices are in the recording's NED frame."""
    mesh = getattr(terrain_mesh, "mesh", terrain_mesh)
    try:
        v = np.asarray(mesh.vertices, dtype=float)
        f = np.asarray(mesh.faces, dtype=np.int64)
    except AttributeError:
        raise ExportError(f"terrain_mesh: expected a Terrain or a mesh with vertices and faces, got {type(terrain_mesh).__name__}") from None
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ExportError(f"terrain_mesh: vertices {v.shape} and faces {f.shape}, expected (V, 3) and (F, 3)")
    if not np.all(np.isfinite(v)):
        raise ExportError(f"terrain_mesh: {int(np.count_nonzero(~np.all(np.isfinite(v), axis=1)))} vertices are not finite")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ExportError(f"terrain_mesh: face indices outside [0, {len(v)})")
    return v, f


def _dumps(obj: Any) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")


def _decimate(t: np.ndarray, max_rate_hz: float | None) -> np.ndarray:
    """Row indices keeping at most one sample per 1 / max_rate_hz s (first row always)."""
    if max_rate_hz is None or len(t) == 0:
        return np.arange(len(t))
    dt = 1.0 / max_rate_hz
    keep, last = [], -math.inf
    for i, ti in enumerate(t.tolist()):
        if ti - last >= dt * (1.0 - 1e-9):
            keep.append(i)
            last = ti
    return np.asarray(keep, dtype=int)


def _state_rows(recording: Recording) -> Iterable[dict]:
    """Per row, {column: value or {component: value}} with non-finite values as None."""
    cols = []
    for c in recording.columns:
        a = np.asarray(recording[c.name], dtype=float)
        obj = a.astype(object)
        obj[~np.isfinite(a)] = None
        cols.append((c.name, c.components, obj.tolist()))
    for i in range(len(recording)):
        row = {}
        for name, comps, vals in cols:
            row[name] = dict(zip(comps, vals[i])) if comps else vals[i]
        yield row


def mcap_bytes(
    recording: Recording,
    *,
    robot,
    terrain_mesh=None,
    max_rate_hz: float | None = 20.0,
    t0_ns: int = 0,
) -> bytes:
    """The MCAP file described in the module docstring, as bytes. ``robot`` is the RobotModel
    the run used; ``terrain_mesh`` a Terrain or trimesh in the recording's NED frame (optional);
    ``max_rate_hz`` bounds the ``/tf`` rate (None: every sample)."""
    from mcap.writer import CompressionType, Writer

    if max_rate_hz is not None and not (math.isfinite(max_rate_hz) and max_rate_hz > 0):
        raise ExportError(f"max_rate_hz: {max_rate_hz!r}; must be a positive rate in Hz or None")
    t = np.asarray(recording.t, dtype=float)
    if not np.all(np.isfinite(t)):
        raise ExportError(f"recording column 't': {int(np.count_nonzero(~np.isfinite(t)))} times are not finite")
    if t.size > 1 and np.any(np.diff(t) < 0):
        i = int(np.flatnonzero(np.diff(t) < 0)[0])
        raise ExportError(f"recording column 't': time goes back at row {i + 1} ({t[i]} -> {t[i + 1]} s)")
    events = sorted(recording.events, key=lambda e: e.t_s)
    starts = ([float(t[0])] if t.size else []) + ([float(events[0].t_s)] if events else [])
    t_start = min(starts) if starts else 0.0

    def ns(ts: float) -> int:
        v = int(t0_ns) + int(round(ts * 1e9))
        if v < 0:
            raise ExportError(f"log time of t = {ts} s is before 1970 (t0_ns = {t0_ns}); pass a t0_ns that makes it >= 0")
        return v

    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD)
    w.start(profile="", library="seasnake")
    enc = "jsonschema"
    sid = {
        name: w.register_schema(name=name, encoding=enc, data=_dumps(schema))
        for name, schema in (
            ("foxglove.FrameTransform", SCHEMA_FRAME_TRANSFORM),
            ("foxglove.SceneUpdate", SCHEMA_SCENE_UPDATE),
            ("foxglove.Log", SCHEMA_LOG),
            ("seasnake.State", state_schema(recording)),
        )
    }
    units = {name: unit for name, unit, _ in recording.flat()}
    ch = {
        TOPIC_TF: w.register_channel(TOPIC_TF, "json", sid["foxglove.FrameTransform"], {"frames": "NED converted to ENU (world); body frames FRD"}),
        TOPIC_TERRAIN: w.register_channel(TOPIC_TERRAIN, "json", sid["foxglove.SceneUpdate"]),
        TOPIC_ROBOT: w.register_channel(TOPIC_ROBOT, "json", sid["foxglove.SceneUpdate"]),
        TOPIC_TRACK: w.register_channel(TOPIC_TRACK, "json", sid["foxglove.SceneUpdate"]),
        TOPIC_STATE: w.register_channel(TOPIC_STATE, "json", sid["seasnake.State"], {"units": json.dumps(units)}),
        TOPIC_EVENTS: w.register_channel(TOPIC_EVENTS, "json", sid["foxglove.Log"]),
    }
    seq = {k: 0 for k in ch}

    def put(topic: str, log_ns: int, msg: dict) -> None:
        w.add_message(ch[topic], log_time=log_ns, data=_dumps(msg), publish_time=log_ns, sequence=seq[topic])
        seq[topic] += 1

    # static scene at the start: terrain, robot bodies locked to their frames, head track
    ns0 = ns(t_start)
    if terrain_mesh is not None:
        v, f = _mesh_arrays(terrain_mesh)
        v_enu = ned_to_enu_position(v)
        tri = {
            "pose": _IDENTITY_POSE,
            "points": [{"x": a, "y": b, "z": c} for a, b, c in v_enu.tolist()],
            "color": {"r": 0.62, "g": 0.58, "b": 0.5, "a": 1.0},
            "colors": [],
            "indices": f.ravel().tolist(),
        }
        put(TOPIC_TERRAIN, ns0, {"deletions": [], "entities": [_entity(ns0, WORLD_FRAME, "terrain", frame_locked=False, triangles=[tri])]})
    g = robot.spec.geometry
    z_to_x = {"x": 0.0, "y": math.sqrt(0.5), "z": 0.0, "w": math.sqrt(0.5)}  # cylinder axis (z) onto link x
    names = frame_names(robot)
    ents = []
    for i, length in enumerate(g.link_lengths_m):
        cyl = {
            "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": z_to_x},
            "size": {"x": 2 * g.radius_m, "y": 2 * g.radius_m, "z": float(length)},
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": {"r": 1.0, "g": 0.8 if i == 0 else 0.55, "b": 0.1, "a": 1.0},
        }
        ents.append(_entity(ns0, names[i], names[i], frame_locked=True, cylinders=[cyl]))
    arrow = {"pose": _IDENTITY_POSE, "shaft_length": 0.5, "shaft_diameter": 0.03, "head_length": 0.15, "head_diameter": 0.08, "color": {"r": 0.2, "g": 0.6, "b": 1.0, "a": 1.0}}
    ents.append(_entity(ns0, CAMERA_FRAME, CAMERA_FRAME, frame_locked=True, arrows=[arrow]))
    put(TOPIC_ROBOT, ns0, {"deletions": [], "entities": ents})
    p_all = np.asarray(recording["p_n"], dtype=float)
    good = np.all(np.isfinite(p_all), axis=1)
    if np.any(good):
        line = {
            "type": 0,
            "pose": _IDENTITY_POSE,
            "thickness": 2.0,
            "scale_invariant": True,
            "points": [{"x": a, "y": b, "z": c} for a, b, c in ned_to_enu_position(p_all[good]).tolist()],
            "color": {"r": 0.9, "g": 0.2, "b": 0.2, "a": 1.0},
            "colors": [],
            "indices": [],
        }
        put(TOPIC_TRACK, ns0, {"deletions": [], "entities": [_entity(ns0, WORLD_FRAME, "track", frame_locked=False, lines=[line])]})

    # per-sample transforms (decimated, finite poses only) and states, events merged in time
    pose_ok = np.all(np.isfinite(p_all), axis=1) & np.all(np.isfinite(recording["quat_nb"]), axis=1) & np.all(np.isfinite(recording["q_joints"]), axis=1)
    tf_rows = _decimate(t, max_rate_hz)
    tf_rows = tf_rows[pose_ok[tf_rows]]
    pos, rot = frame_poses_ned(recording, robot, tf_rows)
    pos_enu = ned_to_enu_position(pos).tolist()
    quat_enu = Rotation.from_matrix(ned_to_enu_rotation(rot).reshape(-1, 3, 3)).as_quat().reshape(len(tf_rows), len(names), 4).tolist()
    tf_at = {int(r): k for k, r in enumerate(tf_rows)}

    ev = 0

    def flush_events(until_s: float) -> None:
        nonlocal ev
        while ev < len(events) and events[ev].t_s <= until_s:
            e = events[ev]
            n_e = ns(e.t_s)
            put(
                TOPIC_EVENTS,
                n_e,
                {
                    "timestamp": _stamp(n_e),
                    "level": _EVENT_LEVEL.get(e.kind, _LOG_INFO),
                    "message": e.message,
                    "name": e.kind,
                    "file": "",
                    "line": 0,
                    "kind": e.kind,
                    "segment": None if e.segment is None else int(e.segment),
                    "t_s": float(e.t_s),
                },
            )
            ev += 1

    for i, state in enumerate(_state_rows(recording)):
        ti = float(t[i])
        flush_events(ti)
        n_i = ns(ti)
        stamp = _stamp(n_i)
        k = tf_at.get(i)
        if k is not None:
            for j, child in enumerate(names):
                put(
                    TOPIC_TF,
                    n_i,
                    {
                        "timestamp": stamp,
                        "parent_frame_id": WORLD_FRAME,
                        "child_frame_id": child,
                        "translation": dict(zip("xyz", pos_enu[k][j])),
                        "rotation": dict(zip("xyzw", quat_enu[k][j])),
                    },
                )
        state["timestamp"] = stamp
        put(TOPIC_STATE, n_i, state)
    flush_events(math.inf)

    summary = plain_json(dict(recording.summary))
    meta = plain_json(dict(recording.meta))
    w.add_metadata("seasnake.summary", {k: json.dumps(v) for k, v in summary.items()})
    w.add_metadata("seasnake.meta", {k: json.dumps(v) for k, v in meta.items()})
    header = plain_json(recording.header())
    w.add_attachment(create_time=time.time_ns(), log_time=ns0, name="recording_header.json", media_type="application/json", data=_dumps(header))
    w.finish()
    return buf.getvalue()


def write_mcap(
    recording: Recording,
    path: str | Path,
    *,
    robot,
    terrain_mesh=None,
    max_rate_hz: float | None = 20.0,
    t0_ns: int = 0,
) -> Path:
    """Write ``mcap_bytes`` atomically to ``path`` (e.g. ``recording.mcap``)."""
    return write_atomic(Path(path), mcap_bytes(recording, robot=robot, terrain_mesh=terrain_mesh, max_rate_hz=max_rate_hz, t0_ns=t0_ns))
