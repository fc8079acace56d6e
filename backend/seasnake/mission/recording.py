"""Recording: the time series of one run with named columns and stated units, its events and
its summary. Produced by the runner, read by the store, the exporters, the plots and the viewer.

One time base: a row every ``record_period_s`` of mission time (the runner's setting, 0.2 s by
default). A column is (n,) or (n, k); a 2-D column names its k components, so the flat view
(``flat()``) gives one 1-D series per component, e.g. ``p_n.e`` in m. Values that do not apply
to a segment (stand-off error during a transit) are NaN, never zero.
Frames: positions NED (m) in the terrain's local frame; the head attitude as a unit quaternion
(w, x, y, z) of the head frame in NED; body velocities in the head frame (Fossen's nu).
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from seasnake.errors import SeasnakeError

RECORDING_VERSION = 1


class RecordingError(SeasnakeError, ValueError):
    """A recording that is inconsistent or cannot be read; names the column or file."""


@dataclass(frozen=True)
class Column:
    name: str
    unit: str
    description: str
    components: tuple[str, ...] = ()  # names of the k components of an (n, k) column

    @property
    def width(self) -> int:
        return len(self.components) if self.components else 1


_JOINTS = tuple(f"j{i}_{ax}" for i in range(1, 5) for ax in ("pitch", "yaw"))
_THRUSTERS = tuple(f"t{i}" for i in range(12))

# The runner fills these, in this order (unit strings follow SI symbols; "1" = dimensionless).
COLUMNS: tuple[Column, ...] = (
    Column("t", "s", "mission time"),
    Column("segment", "1", "index of the active mission segment"),
    Column("p_n", "m", "head position, NED", ("n", "e", "d")),
    Column("quat_nb", "1", "head attitude, unit quaternion of the head frame in NED", ("w", "x", "y", "z")),
    Column("q_joints", "rad", "joint angles [pitch, yaw] per joint, head to tail", _JOINTS),
    Column("nu_lin", "m/s", "head linear velocity in the head frame (u, v, w)", ("u", "v", "w")),
    Column("nu_ang", "rad/s", "head angular velocity in the head frame (p, q, r)", ("p", "q", "r")),
    Column("q_joints_dot", "rad/s", "joint rates", _JOINTS),
    Column("nu_cmd_lin", "m/s", "commanded (reference) linear velocity, head frame", ("u", "v", "w")),
    Column("nu_cmd_ang", "rad/s", "commanded (reference) angular velocity, head frame", ("p", "q", "r")),
    Column("thrust_cmd", "N", "allocated thrust per thruster", _THRUSTERS),
    Column("thrust", "N", "produced thrust per thruster", _THRUSTERS),
    Column("alloc_error_force", "N", "B(q) u - tau_c, force part (head frame)", ("x", "y", "z")),
    Column("alloc_error_moment", "N m", "B(q) u - tau_c, moment part (head frame)", ("x", "y", "z")),
    Column("cross_track", "m", "horizontal cross-track error of the path (> 0 right of the leg)"),
    Column("vertical_track", "m", "vertical track error of the path (> 0 below)"),
    Column("standoff_error", "m", "camera-to-surface distance minus the stand-off asked (truth)"),
    Column("clearance", "m", "smallest robot-terrain distance (negative: penetration)"),
    Column("coverage", "1", "share of the segment's target surface seen so far"),
)
COLUMN_BY_NAME: Mapping[str, Column] = {c.name: c for c in COLUMNS}


@dataclass(frozen=True)
class Event:
    t_s: float
    kind: str  # segment_start | segment_end | saturation | collision | warning | failed | cancelled
    message: str
    segment: int | None = None

    def as_dict(self) -> dict:
        return {"t_s": self.t_s, "kind": self.kind, "message": self.message, "segment": self.segment}


@dataclass(frozen=True, eq=False)
class Recording:
    """data: column name -> (n,) or (n, k) float64 array; columns: their descriptions (same
    order as data); meta: run facts (mission name, seed, status, reason, last_good_time_s,
    robot, terrain); summary: the run's figures (``mission.summary``)."""

    data: Mapping[str, np.ndarray]
    columns: tuple[Column, ...] = COLUMNS
    events: tuple[Event, ...] = ()
    meta: Mapping[str, Any] = field(default_factory=dict)
    summary: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        names = [c.name for c in self.columns]
        if list(self.data) != names:
            raise RecordingError(f"recording: columns {names} and data keys {list(self.data)} differ")
        n = None
        for c in self.columns:
            a = self.data[c.name]
            want = (a.shape[0],) if c.width == 1 and not c.components else (a.shape[0], c.width)
            if a.shape != want:
                raise RecordingError(f"recording column {c.name!r}: shape {a.shape}, expected {want}")
            if n is None:
                n = a.shape[0]
            elif a.shape[0] != n:
                raise RecordingError(f"recording column {c.name!r}: {a.shape[0]} rows, 't' has {n}")

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.data[name]
        except KeyError:
            raise RecordingError(f"recording has no column {name!r}; it has {list(self.data)}") from None

    @property
    def t(self) -> np.ndarray:
        return self.data["t"]

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def flat(self) -> list[tuple[str, str, np.ndarray]]:
        """[(name, unit, (n,) series)] with one entry per component: ``p_n.n``, ``thrust.t7``."""
        out = []
        for c in self.columns:
            a = self.data[c.name]
            if c.components:
                out += [(f"{c.name}.{k}", c.unit, a[:, j]) for j, k in enumerate(c.components)]
            else:
                out.append((c.name, c.unit, a))
        return out

    def at_time(self, t_s: float) -> int:
        """Row index of the last sample at or before t_s (clamped to the recording)."""
        return int(np.clip(np.searchsorted(self.t, t_s, side="right") - 1, 0, max(len(self) - 1, 0)))

    # -- files ------------------------------------------------------------------------------

    def header(self) -> dict:
        return {
            "version": RECORDING_VERSION,
            "columns": [{"name": c.name, "unit": c.unit, "description": c.description, "components": list(c.components)} for c in self.columns],
            "events": [e.as_dict() for e in self.events],
            "meta": dict(self.meta),
            "summary": dict(self.summary),
        }

    def to_npz_bytes(self) -> bytes:
        buf = io.BytesIO()
        arrays = {f"col_{k}": np.asarray(v, dtype=np.float64) for k, v in self.data.items()}
        np.savez_compressed(buf, header=np.frombuffer(json.dumps(self.header()).encode(), dtype=np.uint8), **arrays)
        return buf.getvalue()

    def save_npz(self, path: str | Path) -> Path:
        """Write ``recording.npz`` atomically (temp file in the same folder, then rename)."""
        return write_atomic(Path(path), self.to_npz_bytes())

    @classmethod
    def load_npz(cls, path: str | Path) -> "Recording":
        p = Path(path)
        try:
            with np.load(p, allow_pickle=False) as z:
                header = json.loads(bytes(z["header"]).decode())
                if header.get("version") != RECORDING_VERSION:
                    raise RecordingError(f"{p}: recording version {header.get('version')!r}, this seasnake reads {RECORDING_VERSION}")
                cols = tuple(Column(c["name"], c["unit"], c["description"], tuple(c["components"])) for c in header["columns"])
                data = {c.name: np.array(z[f"col_{c.name}"]) for c in cols}
        except (OSError, KeyError, ValueError) as exc:
            if isinstance(exc, RecordingError):
                raise
            raise RecordingError(f"{p}: not a seasnake recording ({exc})") from None
        events = tuple(Event(**e) for e in header["events"])
        return cls(data, cols, events, header["meta"], header["summary"])


def plain_json(x: Any) -> Any:
    """Plain JSON values of summaries, events and meta: numpy scalars and arrays unwrapped,
    non-finite floats -> None (JSON has no NaN), tuples -> lists, unknown objects -> str."""
    if isinstance(x, dict):
        return {str(k): plain_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return plain_json(x.tolist())
    if isinstance(x, np.generic):
        return plain_json(x.item())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, (bool, int, str)):
        return x
    return str(x)


def write_atomic(path: Path, content: bytes) -> Path:
    """Write bytes to ``path`` through a temp file in the same folder and ``os.replace``, so a
    reader never sees half a file and a crash leaves the old file (or none). An OSError of the
    write itself (disk full: ENOSPC from write or fsync) is raised with ``path`` as its filename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(content)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; outputs are meant to be read by others
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror or os.strerror(exc.errno), str(path)) from exc
        raise
    return path
