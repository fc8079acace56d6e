"""Store: terrains, missions and runs that survive a restart.

One SQLite file ``<data_dir>/seasnake.sqlite`` (WAL mode, foreign keys on) holds the rows; the
bytes live beside it, each written atomically (``recording.write_atomic``: temp file, fsync,
rename)::

    <data_dir>/seasnake.sqlite       rows: terrains, missions, runs, meta
    <data_dir>/seasnake.lock         held (flock) while a Store is open
    <data_dir>/terrains/<id>/<file>  the uploaded mesh, byte for byte
    <data_dir>/terrains/<id>/sidecar.json   facts of a generated terrain (wall face, pipe)
    <data_dir>/terrains/<id>/.meta.json     the row's facts (name, file, up, scale), for --recover
    <data_dir>/runs/<id>/            the run's files: recording.npz, summary.json, exports
    <data_dir>/runs/<id>/.meta.json  the run's row (mission, spec, status), for --recover
    <data_dir>/missions/<id>.json    each mission's row (name, spec), for --recover
    <data_dir>/quarantine/           what the store could not place; moved here, never deleted

Rows are the truth while the database is sound: a terrain or run folder (or mission file)
without a row is the leftover of a crash between the file write and the insert (or between the
delete and the folder removal) and is moved into ``quarantine/`` when the store opens. A run
that was queued or running when its process stopped shows as ``interrupted`` once the store is
opened again.

The files are never given up for a database that cannot be trusted: a ``seasnake.sqlite`` that
is missing or empty (0 bytes) or has no tables while terrain/run/mission files exist, that is
not a SQLite database, or that fails ``PRAGMA quick_check`` is refused at open
(``UnusableDatabaseError`` naming the file and the first problem), with nothing changed.
``Store(data_dir, recover=True)`` (``seasnake serve --recover``, ``mission.recovery``) moves such
a file into ``quarantine/``, salvages what rows it can still read, and rebuilds the index from
the files on disk; a folder it cannot understand goes to ``quarantine/``.

Thread safety: one connection (``check_same_thread=False``) guarded by a re-entrant lock; every
statement is short (a progress update is a single UPDATE), and anything slow (parsing a mesh,
writing files) happens outside the lock. One Store per data directory: a second one, in this
process or another, is refused (it would mark the first one's live runs as interrupted).

Schema versions: ``PRAGMA user_version`` counts the migrations applied; ``MIGRATIONS`` is an
ordered list and a new one is appended, never edited. A database newer than this code is refused.
The store does no numerical work and never imports the server.
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import math
import os
import re
import shutil
import sqlite3
import threading
import unicodedata
import uuid
from collections import OrderedDict
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from seasnake.errors import SeasnakeError
from seasnake.mission.recording import write_atomic
from seasnake.mission.spec import MissionError, MissionSpec, load_mission, parse_mission
from seasnake.mission.status import ENDINGS, RunStatus
from seasnake.world import terrain as _terrain
from seasnake.world.sidecar import SidecarError, parse_sidecar

log = logging.getLogger("seasnake.store")

DB_NAME = "seasnake.sqlite"
LOCK_NAME = "seasnake.lock"
SIDECAR_NAME = "sidecar.json"
META_NAME = ".meta.json"
"""A row's facts beside its files (terrain and run folders), read by ``mission.recovery``."""
QUARANTINE_DIR = "quarantine"
DATA_FOLDERS = ("terrains", "runs", "missions")
MAX_TERRAIN_BYTES = 256 * 1024 * 1024
"""Default upload cap (bytes): a 5M-triangle binary STL (the terrain loader's cap) is 250 MB."""
BUSY_TIMEOUT_S = 10.0

RUN_STATUSES = tuple(s.value for s in RunStatus)  # the runs.status column's CHECK
ACTIVE_STATUSES = tuple(s.value for s in RunStatus if s.active)
FINISH_STATUSES = tuple(s.value for s in ENDINGS)
UP_CONVENTIONS = tuple(_terrain.UP_CONVENTIONS)

_ID_RE = re.compile(r"^[0-9a-f]{12}$")
_MESH_SUFFIXES = (".ply", ".stl", ".obj", ".glb")


class StoreError(SeasnakeError, ValueError):
    """The store refused an operation; the message names the object and the reason."""


class NotFoundError(StoreError):
    """No row of ``kind`` (terrain, mission, run, run file) with ``id``."""

    def __init__(self, kind: str, id: str):
        self.kind = kind
        self.id = id
        super().__init__(f"no {kind} with id {id!r}")


class ConflictError(StoreError):
    """The operation conflicts with the state of the store (delete while referenced, a status
    transition that is not allowed); HTTP 409."""


class TooLargeError(StoreError):
    """An upload over the size cap; HTTP 413."""


RECOVER_HINT = "seasnake serve --recover"


class UnusableDatabaseError(StoreError):
    """``seasnake.sqlite`` cannot be trusted with the files beside it (missing or empty while
    files exist, not a database, failing ``PRAGMA quick_check``). Nothing was changed; the
    message names the file, the problem and ``seasnake serve --recover``."""

    def __init__(self, db: Path, problem: str):
        self.path = Path(db)
        self.problem = problem
        quarantine = self.path.parent / QUARANTINE_DIR
        super().__init__(
            f"{self.path}: {problem}. Not opened: nothing was changed or deleted. To rebuild the "
            f"index from the terrain and run folders on disk, start with '{RECOVER_HINT}' (a "
            f"database file it cannot use, and any folder it cannot understand, is moved into "
            f"{quarantine}, never deleted)."
        )


def data_files(data_dir: str | Path) -> dict[str, int]:
    """Entries under ``terrains/``, ``runs/`` and ``missions/`` of a data directory, per folder
    (what a new, empty database would lose track of)."""
    out = {}
    for name in DATA_FOLDERS:
        d = Path(data_dir) / name
        try:
            out[name] = sum(1 for _ in d.iterdir()) if d.is_dir() else 0
        except OSError:
            out[name] = 0
    return out


def _files_phrase(counts: dict[str, int]) -> str:
    what = {"terrains": "terrain folder", "runs": "run folder", "missions": "mission file"}
    return ", ".join(f"{n} {what[k]}{'s' if n != 1 else ''}" for k, n in counts.items() if n)


QUICK_CHECK_MAX_ERRORS = 10


def database_problem(data_dir: str | Path) -> str | None:
    """Why ``<data_dir>/seasnake.sqlite`` must not be opened as the index of this data
    directory, or None when it may (a sound database, or none/an empty one beside no files: a
    new data directory). Reads only: a missing file is not created."""
    data_dir = Path(data_dir)
    db = data_dir / DB_NAME
    counts = data_files(data_dir)
    held = _files_phrase(counts)
    if not db.exists():
        wal = db.with_name(db.name + "-wal")
        if wal.is_file() and wal.stat().st_size > 0:
            return f"the database is missing but its write-ahead log {wal.name} is there"
        return f"the database is missing while the data directory holds {held}" if held else None
    if not db.is_file():
        return "the database is not a regular file"
    if db.stat().st_size == 0:
        return f"the database is empty (0 bytes) while the data directory holds {held}" if held else None
    try:
        conn = sqlite3.connect(db, timeout=BUSY_TIMEOUT_S, isolation_level=None)
    except sqlite3.Error as exc:
        return f"cannot open the database: {exc}"
    try:
        rows = conn.execute(f"PRAGMA quick_check({QUICK_CHECK_MAX_ERRORS:d})").fetchall()
        msgs = [str(r[0]) for r in rows]
        if msgs != ["ok"]:
            more = f" (and {len(msgs) - 1} more)" if len(msgs) > 1 else ""
            return f"the database failed PRAGMA quick_check: {msgs[0] if msgs else 'no answer'}{more}"
        tables = conn.execute("SELECT count(*) FROM sqlite_master WHERE type = 'table'").fetchone()[0]
        if not tables and held:
            return f"the database holds no tables while the data directory holds {held}"
    except sqlite3.DatabaseError as exc:
        if "not a database" in str(exc):
            return f"not a SQLite database ({exc})"
        return f"the database is damaged: PRAGMA quick_check failed with {exc}"
    finally:
        conn.close()
    return None


def check_database(data_dir: str | Path) -> None:
    """UnusableDatabaseError if ``database_problem`` finds one (nothing is changed)."""
    problem = database_problem(data_dir)
    if problem is not None:
        raise UnusableDatabaseError(Path(data_dir) / DB_NAME, problem)


def quarantine(data_dir: str | Path, path: str | Path, reason: str) -> Path:
    """Move ``path`` (a file or folder inside ``data_dir``) into ``<data_dir>/quarantine/``,
    never deleting anything, and note the move and its reason in ``quarantine/quarantine.log``.
    Returns where it went (``<UTC time>-<its path with '-' for '/'>``, numbered if taken)."""
    data_dir, path = Path(data_dir), Path(path)
    qdir = data_dir / QUARANTINE_DIR
    qdir.mkdir(parents=True, exist_ok=True)
    try:
        rel = path.relative_to(data_dir)
    except ValueError:
        rel = Path(path.name)
    stem = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ") + "-" + "-".join(rel.parts)
    dest, i = qdir / stem, 1
    while dest.exists() or dest.is_symlink():
        dest, i = qdir / f"{stem}.{i}", i + 1
    os.replace(path, dest)
    with open(qdir / "quarantine.log", "a", encoding="utf-8") as f:
        f.write(f"{_now()}\t{rel}\t{dest.name}\t{reason}\n")
    return dest


def _read_json_file(path: Path) -> dict | None:
    """A JSON object from ``path``; None if the file is missing or is not one."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


# --------------------------------------------------------------------------------------------
# schema


@dataclass(frozen=True)
class Migration:
    """One schema step. ``apply(conn)`` runs inside the transaction that also sets
    ``user_version``; it must not commit. Statements only (no ``executescript``, which commits)."""

    description: str
    apply: Callable[[sqlite3.Connection], None]


def sql_migration(description: str, *statements: str) -> Migration:
    """A migration made of SQL statements, run in order."""

    def apply(conn: sqlite3.Connection) -> None:
        for s in statements:
            conn.execute(s)

    return Migration(description, apply)


_STATUS_CHECK = ", ".join(f"'{s}'" for s in RUN_STATUSES)
_UP_CHECK = ", ".join(f"'{u}'" for u in UP_CONVENTIONS)

MIGRATIONS: tuple[Migration, ...] = (
    sql_migration(
        "terrains, missions, runs and meta",
        "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)",
        f"""CREATE TABLE terrains (
            id TEXT PRIMARY KEY,
            name TEXT NOT NULL,
            filename TEXT NOT NULL,
            format TEXT NOT NULL,
            up TEXT NOT NULL CHECK (up IN ({_UP_CHECK})),
            scale REAL NOT NULL CHECK (scale > 0),
            kind TEXT NOT NULL CHECK (kind IN ('mesh', 'wall', 'pipeline')),
            sidecar TEXT,
            stats TEXT NOT NULL,
            size_bytes INTEGER NOT NULL CHECK (size_bytes >= 0),
            created_at TEXT NOT NULL)""",
        """CREATE TABLE missions (
            id TEXT PRIMARY KEY,
            name TEXT NOT NULL,
            terrain TEXT,
            spec TEXT NOT NULL,
            created_at TEXT NOT NULL,
            updated_at TEXT NOT NULL)""",
        "CREATE INDEX missions_terrain ON missions (terrain)",
        f"""CREATE TABLE runs (
            id TEXT PRIMARY KEY,
            mission_id TEXT REFERENCES missions (id) ON DELETE SET NULL,
            mission_name TEXT NOT NULL,
            terrain TEXT,
            spec TEXT NOT NULL,
            status TEXT NOT NULL CHECK (status IN ({_STATUS_CHECK})),
            progress REAL NOT NULL DEFAULT 0 CHECK (progress >= 0 AND progress <= 1),
            sim_time_s REAL,
            eta_s REAL,
            error TEXT,
            last_good_time_s REAL,
            summary TEXT,
            cancel_requested INTEGER NOT NULL DEFAULT 0,
            created_at TEXT NOT NULL,
            started_at TEXT,
            finished_at TEXT)""",
        "CREATE INDEX runs_mission ON runs (mission_id)",
        "CREATE INDEX runs_status ON runs (status)",
    ),
)
SCHEMA_VERSION = len(MIGRATIONS)


def _migrate(conn: sqlite3.Connection, migrations: Sequence[Migration], db: Path) -> int:
    """Apply the migrations after ``user_version``, each in its own transaction; returns the
    version reached. Refuses a database newer than ``migrations``."""
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    if version > len(migrations):
        raise StoreError(
            f"{db}: schema version {version} is newer than this seasnake knows "
            f"({len(migrations)}); upgrade seasnake or use another data directory"
        )
    for i in range(version, len(migrations)):
        m = migrations[i]
        conn.execute("BEGIN IMMEDIATE")
        try:
            m.apply(conn)
            conn.execute(f"PRAGMA user_version = {i + 1:d}")
        except BaseException as exc:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            if isinstance(exc, sqlite3.Error):
                raise StoreError(f"{db}: migration {i + 1} ({m.description}) failed: {exc}") from exc
            raise
        conn.execute("COMMIT")
    return len(migrations)


# --------------------------------------------------------------------------------------------
# helpers


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _new_id() -> str:
    return uuid.uuid4().hex[:12]


def safe_filename(filename: str, default: str = "terrain") -> str:
    """A file name that cannot leave its folder: the last path component (either slash), NFKC
    normalised, characters outside [A-Za-z0-9._-] replaced by '_', no leading dot, at most
    120 characters (the extension kept). ``default`` if nothing is left."""
    base = re.split(r"[\\/]", str(filename))[-1]
    base = unicodedata.normalize("NFKC", base)
    base = re.sub(r"[^A-Za-z0-9._-]+", "_", base).lstrip(".")
    if len(base) > 120:
        stem, ext = os.path.splitext(base)
        ext = ext[:16]
        base = stem[: 120 - len(ext)] + ext
    if not base.strip("._-"):
        return default
    return base


def _display_name(filename: str) -> str:
    base = re.split(r"[\\/]", str(filename))[-1]
    base = "".join(ch for ch in base if unicodedata.category(ch)[0] != "C").strip()
    stem = base.rsplit(".", 1)[0] if "." in base.lstrip(".") else base
    return stem[:200] or "terrain"


def _jsonable(value: Any, where: str) -> Any:
    """Plain JSON values. JSON has no NaN: non-finite floats become null (a figure that does
    not apply). numpy scalars and arrays go through ``tolist``."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise StoreError(f"{where}: key {k!r} is not a string")
            out[k] = _jsonable(v, f"{where}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, f"{where}.{i}") for i, v in enumerate(value)]
    if hasattr(value, "tolist"):  # numpy scalar or array
        return _jsonable(value.tolist(), where)
    raise StoreError(f"{where}: {type(value).__name__} {value!r} is not a JSON value")


def _finite(name: str, value: Any, *, lo: float | None = None, hi: float | None = None, optional: bool = False):
    if value is None and optional:
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise StoreError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x) or (lo is not None and x < lo) or (hi is not None and x > hi):
        rng = f" in [{lo}, {hi}]" if hi is not None else (f" >= {lo}" if lo is not None else "")
        raise StoreError(f"{name} must be finite{rng}, got {value!r}")
    return x


def _sidecar_kind(sidecar: dict, filename: str, n_faces: int | None = None) -> str:
    """'wall' or 'pipeline': the kind of a sidecar that parses (``world.sidecar``) and, given the
    mesh's face count, whose face index ranges lie in the mesh; StoreError naming the field."""
    try:
        return parse_sidecar(sidecar, filename, n_faces).kind
    except SidecarError as exc:
        raise StoreError(str(exc)) from None


def _terrain_row(r: sqlite3.Row) -> dict:
    return {
        "id": r["id"],
        "name": r["name"],
        "filename": r["filename"],
        "format": r["format"],
        "up": r["up"],
        "scale": r["scale"],
        "kind": r["kind"],
        "has_sidecar": r["sidecar"] is not None,
        "stats": json.loads(r["stats"]),
        "size_bytes": r["size_bytes"],
        "created_at": r["created_at"],
    }


def _mission_row(r: sqlite3.Row) -> dict:
    return {
        "id": r["id"],
        "name": r["name"],
        "terrain": r["terrain"],
        "spec": MissionSpec.model_validate_json(r["spec"]),
        "created_at": r["created_at"],
        "updated_at": r["updated_at"],
    }


def _run_row(r: sqlite3.Row) -> dict:
    return {
        "id": r["id"],
        "mission_id": r["mission_id"],
        "mission_name": r["mission_name"],
        "terrain": r["terrain"],
        "spec": MissionSpec.model_validate_json(r["spec"]),
        "status": RunStatus(r["status"]),
        "progress": r["progress"],
        "sim_time_s": r["sim_time_s"],
        "eta_s": r["eta_s"],
        "error": r["error"],
        "last_good_time_s": r["last_good_time_s"],
        "summary": None if r["summary"] is None else json.loads(r["summary"]),
        "cancel_requested": bool(r["cancel_requested"]),
        "created_at": r["created_at"],
        "started_at": r["started_at"],
        "finished_at": r["finished_at"],
    }


# --------------------------------------------------------------------------------------------
# the store


class Store:
    """Terrains, missions and runs under ``data_dir`` (created if missing).

    ``migrations`` is for tests of the migration machinery; ``terrain_cache_size`` is how many
    loaded terrains ``load_terrain`` keeps (meshes of millions of triangles are large).
    ``terrain_dirs``: ignored (kept for older callers): since issue 11 a kept mission's
    ``terrain`` is a stored terrain's id, never a file path.
    ``recover``: rebuild the index from the files on disk instead of refusing an unusable
    database (``mission.recovery``; what it did is in ``self.recovery``, else None).
    Use as a context manager or call ``close()``.
    """

    def __init__(
        self,
        data_dir: str | Path,
        *,
        migrations: Sequence[Migration] = MIGRATIONS,
        terrain_cache_size: int = 2,
        terrain_dirs: Sequence[str | Path] = (),
        recover: bool = False,
    ):
        self.data_dir = Path(data_dir)
        if self.data_dir.exists() and not self.data_dir.is_dir():
            raise StoreError(f"data directory {self.data_dir} exists and is not a directory")
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.db_path = self.data_dir / DB_NAME
        self._lock = threading.RLock()
        self._conn: sqlite3.Connection | None = None
        self._lock_fd: int | None = None
        self._cache: OrderedDict[str, _terrain.Terrain] = OrderedDict()
        self._cache_lock = threading.Lock()
        self._cache_size = int(terrain_cache_size)
        self._terrain_dirs = tuple(Path(d) for d in terrain_dirs)
        self.recovery = None
        self._acquire_dir_lock()
        try:
            if recover:
                from seasnake.mission import recovery

                found = recovery.set_aside(self)  # an unusable database file: moved, rows salvaged
            else:
                check_database(self.data_dir)
            self._conn = self._connect()
            self.schema_version = _migrate(self._conn, migrations, self.db_path)
            self.interrupted_at_open = self._mark_interrupted()
            if recover:
                self.recovery = recovery.reindex(self, found)  # rows for the files without one
            self._sweep_orphans()
            self._backfill_meta()
        except BaseException:
            self.close()
            raise

    # -- lifecycle ---------------------------------------------------------------------------

    def _acquire_dir_lock(self) -> None:
        path = self.data_dir / LOCK_NAME
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                try:
                    holder = path.read_text().strip() or "?"
                except OSError:
                    holder = "?"
                raise StoreError(
                    f"data directory {self.data_dir} is in use by another open Store "
                    f"(pid {holder}); close it first or use another data directory"
                ) from None
            raise
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._lock_fd = fd

    def _connect(self) -> sqlite3.Connection:
        try:
            conn = sqlite3.connect(
                self.db_path, timeout=BUSY_TIMEOUT_S, isolation_level=None, check_same_thread=False
            )
        except sqlite3.Error as exc:
            raise StoreError(f"{self.db_path}: cannot open the database: {exc}") from exc
        try:
            conn.row_factory = sqlite3.Row
            conn.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000):d}")
            mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise StoreError(f"{self.db_path}: journal_mode is {mode!r}, WAL could not be set")
            # WAL + NORMAL: a commit survives a crash of the process (not of the OS) without an
            # fsync per progress update; the database stays consistent either way
            conn.execute("PRAGMA synchronous = NORMAL")
            conn.execute("PRAGMA foreign_keys = ON")
            if conn.execute("PRAGMA foreign_keys").fetchone()[0] != 1:
                raise StoreError(f"{self.db_path}: foreign keys could not be enabled")
        except sqlite3.DatabaseError as exc:
            conn.close()
            raise StoreError(f"{self.db_path}: not a usable SQLite database: {exc}") from exc
        except BaseException:
            conn.close()
            raise
        return conn

    def close(self) -> None:
        """Close the database and release the directory. Runs keep their status."""
        with self._lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None
            if self._lock_fd is not None:
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
                os.close(self._lock_fd)
                self._lock_fd = None
        with self._cache_lock:
            self._cache.clear()

    def __enter__(self) -> "Store":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    @property
    def closed(self) -> bool:
        return self._conn is None

    @property
    def journal_mode(self) -> str:
        return self._query_one("PRAGMA journal_mode")[0]

    def _db(self) -> sqlite3.Connection:
        if self._conn is None:
            raise StoreError(f"store {self.data_dir} is closed")
        return self._conn

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """One write transaction (BEGIN IMMEDIATE: the write lock up front, no upgrade deadlock)."""
        with self._lock:
            conn = self._db()
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                if conn.in_transaction:  # sqlite may have rolled back already (disk full, ...)
                    conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    def _query(self, sql: str, params: Sequence = ()) -> list[sqlite3.Row]:
        with self._lock:
            return self._db().execute(sql, params).fetchall()

    def _query_one(self, sql: str, params: Sequence = ()) -> sqlite3.Row | None:
        with self._lock:
            return self._db().execute(sql, params).fetchone()

    def _mark_interrupted(self) -> list[str]:
        with self._tx() as c:
            rows = c.execute(
                "UPDATE runs SET status = 'interrupted', "
                "error = 'process stopped while the run was ' || status, "
                "finished_at = ?, eta_s = NULL WHERE status IN ('queued', 'running') RETURNING id",
                (_now(),),
            ).fetchall()
        return [r[0] for r in rows]

    def _sweep_orphans(self) -> None:
        """Folders (and mission files) named like our ids without a row go to quarantine/."""
        for table in DATA_FOLDERS:
            root = self.data_dir / table
            if not root.is_dir():
                continue
            known = {r[0] for r in self._query(f"SELECT id FROM {table}")}
            for p in sorted(root.iterdir()):
                rid = p.name[: -len(".json")] if table == "missions" and p.name.endswith(".json") else p.name
                ours = p.is_file() if table == "missions" else p.is_dir()
                if ours and _ID_RE.match(rid) and rid not in known:
                    try:
                        dest = quarantine(self.data_dir, p, f"no {table[:-1]} row with id {rid} in {DB_NAME}")
                    except OSError as exc:
                        log.error("%s: could not move to quarantine: %s", p, exc)
                        continue
                    log.warning("%s has no row in %s (the leftover of a crash?): moved to %s", p, DB_NAME, dest)

    # -- the rows' facts beside the files (for mission.recovery) ------------------------------

    def _write_meta(self, path: Path, doc: dict) -> None:
        """Best effort: the database is the truth, the file a copy for --recover (a copy missing
        after a failed write is written again at the next open)."""
        try:
            write_atomic(path, json.dumps(_jsonable(doc, str(path.name)), indent=1).encode())
        except OSError as exc:
            log.error("%s: could not write the row's copy: %s", path, exc)

    def _terrain_meta(self, terrain_id: str) -> None:
        r = self._query_one("SELECT * FROM terrains WHERE id = ?", (terrain_id,))
        if r is not None:
            doc = {k: r[k] for k in ("id", "name", "filename", "format", "up", "scale", "kind", "sidecar",
                                     "size_bytes", "created_at")}
            self._write_meta(self.data_dir / "terrains" / terrain_id / META_NAME, doc)

    def _run_meta(self, run_id: str) -> None:
        r = self._query_one("SELECT * FROM runs WHERE id = ?", (run_id,))
        if r is not None:
            doc = {k: r[k] for k in ("id", "mission_id", "mission_name", "terrain", "status", "error",
                                     "last_good_time_s", "created_at", "started_at", "finished_at")}
            doc["spec"] = json.loads(r["spec"])
            self._write_meta(self.data_dir / "runs" / run_id / META_NAME, doc)

    def _mission_file(self, mission_id: str) -> Path:
        return self.data_dir / "missions" / f"{mission_id}.json"

    def _mission_meta(self, mission_id: str) -> None:
        r = self._query_one("SELECT * FROM missions WHERE id = ?", (mission_id,))
        if r is not None:
            doc = {k: r[k] for k in ("id", "name", "terrain", "created_at", "updated_at")}
            doc["spec"] = json.loads(r["spec"])
            self._write_meta(self._mission_file(mission_id), doc)

    def _backfill_meta(self) -> None:
        """Write the copies a data directory made before they existed (or after a failed write)."""
        for (tid,) in self._query("SELECT id FROM terrains"):
            folder = self.data_dir / "terrains" / tid
            if folder.is_dir() and not (folder / META_NAME).exists():
                self._terrain_meta(tid)
        for (rid,) in self._query("SELECT id FROM runs"):
            if not (self.data_dir / "runs" / rid / META_NAME).exists():
                self._run_meta(rid)
        for (mid,) in self._query("SELECT id FROM missions"):
            if not self._mission_file(mid).exists():
                self._mission_meta(mid)

    def counts(self) -> dict[str, int]:
        """Rows per table: {'terrains': n, 'missions': n, 'runs': n}."""
        return {t: self._query_one(f"SELECT COUNT(*) FROM {t}")[0] for t in ("terrains", "missions", "runs")}

    # -- terrains ----------------------------------------------------------------------------

    def add_terrain(
        self,
        data: bytes,
        filename: str,
        *,
        name: str | None = None,
        up: str = "z_up",
        scale: float = 1.0,
        max_bytes: int = MAX_TERRAIN_BYTES,
        max_triangles: int = 5_000_000,
        sidecar: dict | None = None,
    ) -> dict:
        """Validate a mesh upload with ``world.terrain.load_terrain`` and keep it.

        Nothing is written unless the mesh (and the sidecar, if any) passes: over ``max_bytes``
        raises TooLargeError naming the file and its size; a bad mesh raises the loader's
        TerrainError untouched. ``filename`` is sanitised (``safe_filename``). A sidecar (the
        JSON facts of a generated terrain, NED) must describe this very mesh: same triangle
        count, no face removed by cleaning (its face index ranges would shift).
        Returns the terrain dict (see ``get_terrain``).
        """
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise StoreError(f"terrain {filename!r}: data must be bytes, got {type(data).__name__}")
        data = bytes(data)
        if len(data) > max_bytes:
            raise TooLargeError(
                f"terrain {filename!r}: {len(data)} bytes ({len(data) / 2**20:.1f} MiB) is over the "
                f"upload cap of {max_bytes} bytes ({max_bytes / 2**20:.1f} MiB)"
            )
        safe = safe_filename(filename)
        if safe == SIDECAR_NAME:
            safe = "mesh_" + safe
        terrain = _terrain.load_terrain(data, str(filename), scale=scale, up=up, max_triangles=max_triangles)
        stats = _jsonable(terrain.stats(), f"terrain {filename!r} stats")
        kind, sidecar_bytes = "mesh", None
        if sidecar is not None:
            if not isinstance(sidecar, dict):
                raise StoreError(f"sidecar of terrain {filename!r}: must be a JSON object, got {type(sidecar).__name__}")
            frame = sidecar.get("frame", "NED")
            if frame != "NED":
                raise StoreError(f"sidecar of terrain {filename!r}: frame is {frame!r}, the store keeps NED sidecars")
            claimed = sidecar.get("triangles")
            if claimed is not None and claimed != stats["triangles"]:
                raise StoreError(
                    f"sidecar of terrain {filename!r}: says {claimed} triangles, the mesh has {stats['triangles']}"
                )
            removed = stats["removed_degenerate"] + stats["removed_duplicate"]
            if removed:
                raise StoreError(
                    f"sidecar of terrain {filename!r}: cleaning removed {removed} faces, so the "
                    "sidecar's face index ranges would not match the mesh"
                )
            kind = _sidecar_kind(sidecar, str(filename), stats["triangles"])
            sidecar_bytes = json.dumps(_jsonable(sidecar, "sidecar"), indent=1).encode()
        tid = _new_id()
        folder = self.data_dir / "terrains" / tid
        try:
            write_atomic(folder / safe, data)
            if sidecar_bytes is not None:
                write_atomic(folder / SIDECAR_NAME, sidecar_bytes)
            with self._tx() as c:
                c.execute(
                    "INSERT INTO terrains (id, name, filename, format, up, scale, kind, sidecar, stats,"
                    " size_bytes, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        tid,
                        name if name else _display_name(filename),
                        safe,
                        stats["format"],
                        up,
                        float(scale),
                        kind,
                        SIDECAR_NAME if sidecar_bytes is not None else None,
                        json.dumps(stats),
                        len(data),
                        _now(),
                    ),
                )
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        self._terrain_meta(tid)
        return self.get_terrain(tid)

    def get_terrain(self, terrain_id: str) -> dict:
        """{id, name, filename, format, up, scale, kind ('mesh'|'wall'|'pipeline'), has_sidecar,
        stats (``Terrain.stats()``), size_bytes, created_at}."""
        r = self._query_one("SELECT * FROM terrains WHERE id = ?", (terrain_id,))
        if r is None:
            raise NotFoundError("terrain", terrain_id)
        return _terrain_row(r)

    def has_terrain(self, terrain_id: str) -> bool:
        return self._query_one("SELECT 1 FROM terrains WHERE id = ?", (terrain_id,)) is not None

    def list_terrains(self) -> list[dict]:
        """All terrains, oldest first."""
        return [_terrain_row(r) for r in self._query("SELECT * FROM terrains ORDER BY created_at, rowid")]

    def terrain_file(self, terrain_id: str) -> Path:
        """Path of the stored mesh file (the uploaded bytes)."""
        t = self.get_terrain(terrain_id)
        return self.data_dir / "terrains" / terrain_id / t["filename"]

    def terrain_sidecar(self, terrain_id: str) -> dict | None:
        """The sidecar facts (wall face / pipe centreline, NED) or None for a plain mesh."""
        r = self._query_one("SELECT sidecar FROM terrains WHERE id = ?", (terrain_id,))
        if r is None:
            raise NotFoundError("terrain", terrain_id)
        if r["sidecar"] is None:
            return None
        return json.loads((self.data_dir / "terrains" / terrain_id / r["sidecar"]).read_text(encoding="utf-8"))

    def load_terrain(self, terrain_id: str) -> _terrain.Terrain:
        """The stored mesh loaded with its recorded ``up`` and ``scale`` (cached per id; treat the
        result as read-only)."""
        with self._cache_lock:
            hit = self._cache.get(terrain_id)
            if hit is not None:
                self._cache.move_to_end(terrain_id)
                return hit
        t = self.get_terrain(terrain_id)
        path = self.data_dir / "terrains" / terrain_id / t["filename"]
        s = t["stats"]
        raw = s["triangles"] + s["removed_degenerate"] + s["removed_duplicate"]
        terrain = _terrain.load_terrain(
            path.read_bytes(), t["filename"], scale=t["scale"], up=t["up"], max_triangles=max(5_000_000, raw)
        )
        if len(terrain.mesh.faces) != s["triangles"]:
            raise StoreError(
                f"terrain {terrain_id} ({path}): the file now gives {len(terrain.mesh.faces)} "
                f"triangles, {s['triangles']} were stored; the file was changed"
            )
        with self._cache_lock:
            if self._cache_size > 0:
                self._cache[terrain_id] = terrain
                while len(self._cache) > self._cache_size:
                    self._cache.popitem(last=False)
        return terrain

    def delete_terrain(self, terrain_id: str) -> None:
        """Delete a terrain and its files. Refused (ConflictError naming them) while a mission
        uses it as ``terrain`` or a queued/running run does."""
        with self._tx() as c:
            if c.execute("SELECT 1 FROM terrains WHERE id = ?", (terrain_id,)).fetchone() is None:
                raise NotFoundError("terrain", terrain_id)
            users = c.execute(
                "SELECT id, name FROM missions WHERE terrain = ? ORDER BY created_at", (terrain_id,)
            ).fetchall()
            if users:
                names = ", ".join(f"{r['id']} ({r['name']!r})" for r in users)
                raise ConflictError(f"terrain {terrain_id} is used by mission(s) {names}; delete or change them first")
            runs = c.execute(
                "SELECT id, status FROM runs WHERE terrain = ? AND status IN ('queued', 'running')", (terrain_id,)
            ).fetchall()
            if runs:
                names = ", ".join(f"{r['id']} ({r['status']})" for r in runs)
                raise ConflictError(f"terrain {terrain_id} is used by run(s) {names}")
            c.execute("DELETE FROM terrains WHERE id = ?", (terrain_id,))
        with self._cache_lock:
            self._cache.pop(terrain_id, None)
        shutil.rmtree(self.data_dir / "terrains" / terrain_id, ignore_errors=True)

    # -- missions ----------------------------------------------------------------------------

    def _check_terrain_ref(self, spec: MissionSpec, where: str) -> None:
        """A kept mission names no terrain or a stored terrain by its id; never a file: the
        value is only compared with the rows, so the error says nothing about any path
        (``mission.resolve.StoreResolver.check`` maps a stored terrain's name to its id first)."""
        ref = spec.terrain
        if ref is None or self.has_terrain(ref):
            return
        raise StoreError(f"{where}: terrain: no stored terrain with id {ref!r} (a mission in the store names "
                         "a stored terrain by its id)")

    def add_mission(self, spec: MissionSpec) -> dict:
        """Keep a validated mission. Its ``terrain`` must be None, a stored terrain id or an
        existing file, else StoreError naming ``terrain`` and the value (nothing written)."""
        if not isinstance(spec, MissionSpec):
            raise StoreError(f"add_mission takes a MissionSpec, got {type(spec).__name__}")
        self._check_terrain_ref(spec, f"mission {spec.name!r}")
        mid, now = _new_id(), _now()
        with self._tx() as c:
            c.execute(
                "INSERT INTO missions (id, name, terrain, spec, created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?)",
                (mid, spec.name, spec.terrain, spec.model_dump_json(), now, now),
            )
        self._mission_meta(mid)
        return self.get_mission(mid)

    def add_mission_text(self, text: str, source: str = "<text>") -> dict:
        """Parse a YAML/JSON mission with ``load_mission`` and keep it. A MissionError is raised
        as such (field paths and values as the spec gives them, its source set to ``source``);
        the store is unchanged."""
        try:
            spec = load_mission(text, text=True)
        except MissionError as exc:
            if source == exc.source:
                raise
            raise MissionError(source, exc.problems) from None
        self._check_terrain_ref(spec, source)
        return self.add_mission(spec)

    def update_mission(self, mission_id: str, spec: MissionSpec) -> dict:
        """Replace a mission's spec (runs already created keep the spec they were made with)."""
        if not isinstance(spec, MissionSpec):
            raise StoreError(f"update_mission takes a MissionSpec, got {type(spec).__name__}")
        self._check_terrain_ref(spec, f"mission {mission_id}")
        with self._tx() as c:
            cur = c.execute(
                "UPDATE missions SET name = ?, terrain = ?, spec = ?, updated_at = ? WHERE id = ?",
                (spec.name, spec.terrain, spec.model_dump_json(), _now(), mission_id),
            )
            if cur.rowcount == 0:
                raise NotFoundError("mission", mission_id)
        self._mission_meta(mission_id)
        return self.get_mission(mission_id)

    def get_mission(self, mission_id: str) -> dict:
        """{id, name, terrain (spec.terrain), spec (MissionSpec), created_at, updated_at}."""
        r = self._query_one("SELECT * FROM missions WHERE id = ?", (mission_id,))
        if r is None:
            raise NotFoundError("mission", mission_id)
        return _mission_row(r)

    def list_missions(self) -> list[dict]:
        """All missions, oldest first."""
        return [_mission_row(r) for r in self._query("SELECT * FROM missions ORDER BY created_at, rowid")]

    def delete_mission(self, mission_id: str) -> None:
        """Delete a mission. Refused (ConflictError) while one of its runs is queued or running;
        its finished runs stay (``mission_id`` becomes None; they keep their spec)."""
        with self._tx() as c:
            if c.execute("SELECT 1 FROM missions WHERE id = ?", (mission_id,)).fetchone() is None:
                raise NotFoundError("mission", mission_id)
            active = c.execute(
                "SELECT id, status FROM runs WHERE mission_id = ? AND status IN ('queued', 'running')",
                (mission_id,),
            ).fetchall()
            if active:
                names = ", ".join(f"{r['id']} ({r['status']})" for r in active)
                raise ConflictError(f"mission {mission_id} has active run(s) {names}; cancel them first")
            c.execute("DELETE FROM missions WHERE id = ?", (mission_id,))
        try:
            self._mission_file(mission_id).unlink(missing_ok=True)
        except OSError as exc:
            log.error("mission %s: could not remove its file: %s", mission_id, exc)

    # -- runs --------------------------------------------------------------------------------

    def create_run(self, mission_id: str) -> dict:
        """A queued run of the mission as it is now (its spec is copied into the run)."""
        rid, now = _new_id(), _now()
        with self._tx() as c:
            m = c.execute("SELECT name, terrain, spec FROM missions WHERE id = ?", (mission_id,)).fetchone()
            if m is None:
                raise NotFoundError("mission", mission_id)
            c.execute(
                "INSERT INTO runs (id, mission_id, mission_name, terrain, spec, status, progress, created_at)"
                " VALUES (?, ?, ?, ?, ?, 'queued', 0, ?)",
                (rid, mission_id, m["name"], m["terrain"], m["spec"], now),
            )
        self._run_meta(rid)
        return self.get_run(rid)

    def _status(self, c: sqlite3.Connection, run_id: str) -> RunStatus:
        r = c.execute("SELECT status FROM runs WHERE id = ?", (run_id,)).fetchone()
        if r is None:
            raise NotFoundError("run", run_id)
        return RunStatus(r[0])

    def start_run(self, run_id: str) -> dict:
        """queued -> running (sets started_at)."""
        with self._tx() as c:
            status = self._status(c, run_id)
            if status != RunStatus.QUEUED:
                raise ConflictError(f"run {run_id} is {status}; only a queued run can start")
            c.execute(
                "UPDATE runs SET status = 'running', started_at = ?, progress = 0, sim_time_s = 0 WHERE id = ?",
                (_now(), run_id),
            )
        return self.get_run(run_id)

    def update_progress(self, run_id: str, fraction: float, sim_time_s: float, eta_s: float | None) -> bool:
        """Progress of a running run: fraction in [0, 1], mission time reached (s), estimated
        wall-clock time left (s, None if unknown). One UPDATE; returns True once a cancel was
        requested (``request_cancel``), so a worker can stop."""
        fraction = _finite(f"run {run_id} progress fraction", fraction, lo=0.0, hi=1.0)
        sim_time_s = _finite(f"run {run_id} sim_time_s", sim_time_s, lo=0.0)
        eta_s = _finite(f"run {run_id} eta_s", eta_s, lo=0.0, optional=True)
        with self._lock:
            rows = self._db().execute(
                "UPDATE runs SET progress = ?, sim_time_s = ?, eta_s = ? WHERE id = ? AND status = 'running'"
                " RETURNING cancel_requested",
                (fraction, sim_time_s, eta_s, run_id),
            ).fetchall()
            if rows:
                return bool(rows[0][0])
            status = self._status(self._db(), run_id)
        raise ConflictError(f"run {run_id} is {status}; progress is only kept for a running run")

    def request_cancel(self, run_id: str) -> dict:
        """Cancel a run: a queued run becomes cancelled at once; a running one gets
        ``cancel_requested`` (its worker sees it in ``update_progress`` and finishes it as
        cancelled). A finished run is a ConflictError."""
        with self._tx() as c:
            status = self._status(c, run_id)
            if status == RunStatus.QUEUED:
                c.execute(
                    "UPDATE runs SET status = 'cancelled', cancel_requested = 1, finished_at = ?,"
                    " error = 'cancelled before it started' WHERE id = ?",
                    (_now(), run_id),
                )
            elif status == RunStatus.RUNNING:
                c.execute("UPDATE runs SET cancel_requested = 1 WHERE id = ?", (run_id,))
            else:
                raise ConflictError(f"run {run_id} is {status}; only a queued or running run can be cancelled")
        if status == RunStatus.QUEUED:
            self._run_meta(run_id)
        return self.get_run(run_id)

    def finish_run(
        self,
        run_id: str,
        status: str,
        *,
        summary: dict | None = None,
        error: str | None = None,
        last_good_time_s: float | None = None,
    ) -> dict:
        """running -> completed | failed | cancelled (a queued run may only be cancelled).
        failed needs ``error`` (the reason); completed takes none. ``summary`` is stored as JSON
        (non-finite numbers become null). completed sets progress to 1."""
        if status not in FINISH_STATUSES:
            raise StoreError(f"run {run_id}: finish status must be one of {FINISH_STATUSES}, got {status!r}")
        status = RunStatus(status)
        if status == RunStatus.FAILED and not error:
            raise StoreError(f"run {run_id}: a failed run needs an error (the reason)")
        if status == RunStatus.COMPLETED and error:
            raise StoreError(f"run {run_id}: a completed run has no error, got {error!r}")
        if error is not None and not isinstance(error, str):
            raise StoreError(f"run {run_id}: error must be a string, got {type(error).__name__}")
        if summary is not None and not isinstance(summary, dict):
            raise StoreError(f"run {run_id}: summary must be a dict, got {type(summary).__name__}")
        summary_json = None if summary is None else json.dumps(_jsonable(summary, f"run {run_id} summary"))
        last_good = _finite(f"run {run_id} last_good_time_s", last_good_time_s, lo=0.0, optional=True)
        with self._tx() as c:
            current = self._status(c, run_id)
            if current != RunStatus.RUNNING and not (current == RunStatus.QUEUED and status == RunStatus.CANCELLED):
                raise ConflictError(f"run {run_id} is {current}; it cannot become {status}")
            c.execute(
                "UPDATE runs SET status = ?, summary = ?, error = ?, last_good_time_s = ?, finished_at = ?,"
                " progress = CASE WHEN ? = 'completed' THEN 1.0 ELSE progress END,"
                " eta_s = CASE WHEN ? = 'completed' THEN 0.0 ELSE NULL END WHERE id = ?",
                (status.value, summary_json, error, last_good, _now(), status.value, status.value, run_id),
            )
        self._run_meta(run_id)
        return self.get_run(run_id)

    def get_run(self, run_id: str) -> dict:
        """{id, mission_id (None once the mission is deleted), mission_name, terrain, spec
        (MissionSpec, as when the run was created), status, progress (0..1), sim_time_s, eta_s,
        error, last_good_time_s, summary (dict|None), cancel_requested, created_at, started_at,
        finished_at}."""
        r = self._query_one("SELECT * FROM runs WHERE id = ?", (run_id,))
        if r is None:
            raise NotFoundError("run", run_id)
        return _run_row(r)

    def list_runs(self, mission_id: str | None = None) -> list[dict]:
        """Runs, oldest first; only those of ``mission_id`` if given."""
        if mission_id is None:
            rows = self._query("SELECT * FROM runs ORDER BY created_at, rowid")
        else:
            rows = self._query("SELECT * FROM runs WHERE mission_id = ? ORDER BY created_at, rowid", (mission_id,))
        return [_run_row(r) for r in rows]

    def delete_run(self, run_id: str) -> None:
        """Delete a finished run and its folder; refused (ConflictError) while queued/running."""
        with self._tx() as c:
            status = self._status(c, run_id)
            if status in ACTIVE_STATUSES:
                raise ConflictError(f"run {run_id} is {status}; cancel it before deleting")
            c.execute("DELETE FROM runs WHERE id = ?", (run_id,))
        shutil.rmtree(self.data_dir / "runs" / run_id, ignore_errors=True)

    def run_dir(self, run_id: str) -> Path:
        """The run's folder (created), for recording.npz, summary.json and exports."""
        self.get_run(run_id)
        d = self.data_dir / "runs" / run_id
        d.mkdir(parents=True, exist_ok=True)
        return d

    def _run_file_name(self, run_id: str, name: str) -> str:
        if not name or safe_filename(name, default="") != name:
            raise StoreError(f"run {run_id}: file name {name!r} is not a plain file name")
        return name

    def write_run_file(self, run_id: str, name: str, content: bytes) -> Path:
        """Write ``content`` to ``runs/<id>/<name>`` atomically; ``name`` must be a plain file
        name ([A-Za-z0-9._-], no leading dot)."""
        name = self._run_file_name(run_id, name)
        return write_atomic(self.run_dir(run_id) / name, bytes(content))

    def run_file(self, run_id: str, name: str) -> Path:
        """Path of an existing run file; NotFoundError('run file', '<id>/<name>') if missing."""
        name = self._run_file_name(run_id, name)
        p = self.data_dir / "runs" / run_id / name
        self.get_run(run_id)
        if not p.is_file():
            raise NotFoundError("run file", f"{run_id}/{name}")
        return p

    def run_files(self, run_id: str) -> list[str]:
        """Names of the run's files (no temp files), sorted."""
        self.get_run(run_id)
        d = self.data_dir / "runs" / run_id
        if not d.is_dir():
            return []
        return sorted(p.name for p in d.iterdir() if p.is_file() and not p.name.startswith("."))

    # -- examples ----------------------------------------------------------------------------

    def seed_examples(self, terrain_dir: str | Path, missions_dir: str | Path, *, up: str = "ned") -> dict:
        """On the first start of an empty store, add the example terrains (every mesh in
        ``terrain_dir``, with its ``<stem>.json`` sidecar if present; loaded with ``up``) and the
        example missions (``missions_dir/*.yaml``), each mission's ``terrain:`` path rewritten to
        the id of the stored terrain of the same file name. All or nothing; done once (a store
        that was seeded, or holds terrains or missions, is left alone).
        Returns {'terrains': {filename: id}, 'missions': {yaml filename: id}}."""
        terrain_dir, missions_dir = Path(terrain_dir), Path(missions_dir)
        done = {"terrains": {}, "missions": {}}
        seeded = self._query_one("SELECT value FROM meta WHERE key = 'seeded_at'")
        counts = self.counts()
        if seeded is not None or counts["terrains"] or counts["missions"]:
            self._set_seeded()
            return done
        meshes = sorted(p for p in terrain_dir.iterdir() if p.suffix.lower() in _MESH_SUFFIXES and p.is_file())
        specs = []
        for p in sorted(missions_dir.glob("*.yaml")):
            specs.append((p, load_mission(p)))
        names = {m.name for m in meshes}
        # the first mission's terrain first (demo_wall_mapping: the viewer opens on the demo wall)
        lead = next((Path(sp.terrain).name for _, sp in specs if sp.terrain is not None), None)
        meshes.sort(key=lambda m: (m.name != lead, m.name))
        for p, spec in specs:
            if spec.terrain is not None and Path(spec.terrain).name not in names:
                raise StoreError(f"{p}: terrain: {spec.terrain!r} is not one of the example terrains {sorted(names)}")
        try:
            for m in meshes:
                side = m.with_suffix(".json")
                sidecar = json.loads(side.read_text(encoding="utf-8")) if side.is_file() else None
                t = self.add_terrain(m.read_bytes(), m.name, name=m.stem, up=up, sidecar=sidecar)
                done["terrains"][m.name] = t["id"]
            for p, spec in specs:
                if spec.terrain is not None:
                    data = spec.model_dump(mode="json")
                    data["terrain"] = done["terrains"][Path(spec.terrain).name]
                    spec = parse_mission(data, str(p))
                done["missions"][p.name] = self.add_mission(spec)["id"]
        except BaseException:
            for mid in done["missions"].values():
                self.delete_mission(mid)
            for tid in done["terrains"].values():
                self.delete_terrain(tid)
            raise
        self._set_seeded()
        return done

    def _set_seeded(self) -> None:
        with self._tx() as c:
            c.execute("INSERT OR IGNORE INTO meta (key, value) VALUES ('seeded_at', ?)", (_now(),))
