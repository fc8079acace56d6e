"""``seasnake serve --recover``: rebuild the store's index from the files on disk.

The database (``seasnake.sqlite``) indexes files that are the user's data: meshes, run
recordings. When it is missing, empty, not a database or damaged, ``Store`` refuses to open
(``store.UnusableDatabaseError``) rather than start over and lose track of them. Recovery,
``Store(data_dir, recover=True)``, does this instead, in two steps around the Store's own open:

1. ``set_aside``: an unusable database file (with its ``-wal`` and ``-shm``) is moved into
   ``quarantine/``, never deleted, and the rows that can still be read from a copy of it are
   salvaged (table by table, row by row past a damaged page).
2. ``reindex`` (on the new or the sound database, after the migrations): every terrain folder,
   run folder and mission file without a row gets one, from the copy of its row that the store
   keeps beside it (``.meta.json``, ``missions/<id>.json``), else from the salvaged row, else,
   for a terrain, from the mesh in the folder (``up`` as the examples are seeded when it has a
   sidecar, else the upload default). A terrain's mesh is loaded again (its checks and stats);
   a run's spec is validated. A folder or file that cannot be understood is moved into
   ``quarantine/`` with the reason (``quarantine/quarantine.log``).

A run that was not finished when its row was last copied comes back ``interrupted``.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import tempfile
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from seasnake.mission.spec import MissionSpec
from seasnake.mission.store import (
    _ID_RE,
    _MESH_SUFFIXES,
    DB_NAME,
    META_NAME,
    SIDECAR_NAME,
    UP_CONVENTIONS,
    Store,
    _display_name,
    _jsonable,
    _read_json_file,
    _sidecar_kind,
    database_problem,
    quarantine,
)
from seasnake.world import terrain as _terrain

TABLES = ("meta", "terrains", "missions", "runs")
FINAL_STATUSES = ("completed", "failed", "cancelled", "interrupted")
MAX_SALVAGE_ROWS = 1_000_000
MAX_TRIANGLES = 5_000_000
"""The terrain loader's cap, as for an upload."""


@dataclass
class Found:
    """What ``set_aside`` found: the problem of the database file (None: sound, kept), where it
    was moved, and the rows salvaged from it per table (dicts keyed by column)."""

    problem: str | None = None
    existed: bool = True
    moved_to: Path | None = None
    salvaged: dict[str, list[dict]] = field(default_factory=dict)
    unreadable_rows: int = 0


@dataclass
class Recovery:
    """What recovery did: the database's fate, the ids given a row per table, and what went to
    quarantine ((path in the data directory, where it went, why))."""

    database: str
    terrains: list[str] = field(default_factory=list)
    runs: list[str] = field(default_factory=list)
    missions: list[str] = field(default_factory=list)
    quarantined: list[tuple[str, str, str]] = field(default_factory=list)

    def summary(self) -> str:
        lines = [f"recovery: {self.database}",
                 f"recovery: indexed again {len(self.terrains)} terrain(s), {len(self.missions)} mission(s), "
                 f"{len(self.runs)} run(s) from the files on disk"]
        for rel, dest, why in self.quarantined:
            lines.append(f"recovery: moved {rel} to quarantine/{dest}: {why}")
        return "\n".join(lines)


class _Unreadable(Exception):
    """A folder or file recovery cannot understand; the message says why."""


# --------------------------------------------------------------------------------------------
# step 1: the database file


def _salvage(db: Path) -> tuple[dict[str, list[dict]], int]:
    """Rows readable from a copy of ``db`` (and its WAL): whole tables where they read, else
    row by row (rowid 1..max), skipping the rows on damaged pages. ({table: rows}, rows lost)."""
    out: dict[str, list[dict]] = {}
    lost = 0
    with tempfile.TemporaryDirectory(prefix="seasnake-salvage-") as tmp:
        copy = Path(tmp) / DB_NAME
        shutil.copyfile(db, copy)
        wal = db.with_name(db.name + "-wal")
        if wal.is_file():
            shutil.copyfile(wal, copy.with_name(copy.name + "-wal"))
        try:
            conn = sqlite3.connect(copy, isolation_level=None)
        except sqlite3.Error:
            return out, lost
        conn.row_factory = sqlite3.Row
        try:
            for table in TABLES:
                try:
                    out[table] = [dict(r) for r in conn.execute(f"SELECT * FROM {table}")]
                    continue
                except sqlite3.DatabaseError:
                    pass
                rows: list[dict] = []
                try:
                    top = conn.execute(f"SELECT max(rowid) FROM {table}").fetchone()[0] or 0
                except sqlite3.DatabaseError:
                    out[table] = rows
                    continue
                for rowid in range(1, min(int(top), MAX_SALVAGE_ROWS) + 1):
                    try:
                        r = conn.execute(f"SELECT * FROM {table} WHERE rowid = ?", (rowid,)).fetchone()
                    except sqlite3.DatabaseError:
                        lost += 1
                        continue
                    if r is not None:
                        rows.append(dict(r))
                out[table] = rows
        finally:
            conn.close()
    return out, lost


def set_aside(store: Store) -> Found:
    """Before the Store connects: if its database file is unusable (``database_problem``) or an
    empty stand-in, salvage its rows and move it (with ``-wal``/``-shm``) into quarantine/, so
    that the Store creates a new one. A sound database is kept."""
    db = store.db_path
    found = Found(problem=database_problem(store.data_dir), existed=db.exists())
    if found.problem is None and db.is_file() and db.stat().st_size > 0:
        return found  # sound: kept (its rows stay; reindex adds the files without one)
    for suffix in ("-wal", "-shm"):  # never replayed into another database
        side = db.with_name(db.name + suffix)
        if side.exists() and not db.exists():
            quarantine(store.data_dir, side, f"beside a missing {DB_NAME}")
    if not db.exists():
        return found
    if db.stat().st_size > 0:
        try:
            found.salvaged, found.unreadable_rows = _salvage(db)
        except (OSError, sqlite3.Error):
            pass
    for suffix in ("-wal", "-shm"):
        side = db.with_name(db.name + suffix)
        if side.exists():
            quarantine(store.data_dir, side, f"beside an unusable {DB_NAME}: {found.problem or 'empty'}")
    found.moved_to = quarantine(store.data_dir, db, found.problem or "empty (0 bytes)")
    return found


# --------------------------------------------------------------------------------------------
# step 2: the files


def _by_id(rows: list[dict]) -> dict[str, dict]:
    return {str(r.get("id")): r for r in rows if r.get("id") is not None}


def _created(path: Path) -> str:
    return datetime.fromtimestamp(path.stat().st_mtime, timezone.utc).isoformat(timespec="milliseconds")


def _terrain_row(folder: Path, meta: dict | None, salvaged: dict | None) -> tuple:
    src = meta or salvaged or {}
    sidecar_path = folder / SIDECAR_NAME
    if src.get("filename"):
        filename = str(src["filename"])
    else:
        files = [p.name for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")
                 and p.name != SIDECAR_NAME]
        meshes = [f for f in files if Path(f).suffix.lower() in _MESH_SUFFIXES]
        if len(meshes) != 1:
            raise _Unreadable(f"no record of the terrain and {len(meshes)} mesh files ({sorted(files)}); "
                              "expected exactly one")
        filename = meshes[0]
    mesh = folder / filename
    if Path(filename).name != filename or not mesh.is_file():
        raise _Unreadable(f"its mesh file {filename!r} is missing")
    up = str(src.get("up") or ("ned" if sidecar_path.is_file() else "z_up"))
    if up not in UP_CONVENTIONS:
        raise _Unreadable(f"up {up!r} is not one of {list(UP_CONVENTIONS)}")
    try:
        scale = float(src.get("scale", 1.0))
    except (TypeError, ValueError):
        raise _Unreadable(f"scale {src.get('scale')!r} is not a number") from None
    if not scale > 0:
        raise _Unreadable(f"scale {scale!r} is not > 0")
    data = mesh.read_bytes()
    try:
        t = _terrain.load_terrain(data, filename, scale=scale, up=up, max_triangles=MAX_TRIANGLES)
    except _terrain.TerrainError as exc:
        raise _Unreadable(f"its mesh {filename!r} does not load: {exc}") from None
    stats = _jsonable(t.stats(), "stats")
    kind, sidecar = "mesh", None
    if sidecar_path.is_file():
        side = _read_json_file(sidecar_path)
        if side is None:
            raise _Unreadable(f"{SIDECAR_NAME} is not a JSON object")
        try:
            kind = _sidecar_kind(side, filename, stats["triangles"])
        except Exception as exc:
            raise _Unreadable(str(exc)) from None
        sidecar = SIDECAR_NAME
    elif src.get("kind") not in (None, "mesh"):
        raise _Unreadable(f"a {src.get('kind')} terrain without its {SIDECAR_NAME}")
    name = str(src.get("name") or _display_name(filename))
    created = str(src.get("created_at") or _created(mesh))
    return (folder.name, name, filename, stats["format"], up, scale, kind, sidecar, json.dumps(stats),
            len(data), created)


def _spec_json(value) -> str:
    if value is None:
        raise _Unreadable("no mission spec recorded")
    text = value if isinstance(value, str) else json.dumps(value)
    try:
        return MissionSpec.model_validate_json(text).model_dump_json()
    except ValueError as exc:
        first = str(exc).splitlines()[:3]
        raise _Unreadable(f"its mission spec does not validate: {' '.join(first)}") from None


def _run_row(folder: Path, meta: dict | None, salvaged: dict | None, missions: set[str]) -> tuple:
    src = meta or salvaged
    if src is None:
        raise _Unreadable(f"no record of the run ({META_NAME}) and no row to salvage: its mission spec is unknown")
    spec = _spec_json(src.get("spec"))
    if meta and salvaged and salvaged.get("status") in FINAL_STATUSES:
        src = {**meta, **{k: salvaged.get(k) for k in ("status", "error", "last_good_time_s", "finished_at")}}
    status = src.get("status")
    error = src.get("error")
    if status not in FINAL_STATUSES:
        error = f"process stopped while the run was {status or 'unknown'} (recovered from its folder)"
        status = "interrupted"
    elif status == "failed" and not error:
        error = "failed (recovered from its folder; the reason was not kept)"
    summary = None
    doc = _read_json_file(folder / "summary.json")
    if doc is not None:
        doc.pop("run", None)
        summary = json.dumps(_jsonable(doc, "summary"))
    elif salvaged and salvaged.get("summary"):
        summary = salvaged["summary"]
    mission_id = src.get("mission_id") if src.get("mission_id") in missions else None
    name = str(src.get("mission_name") or json.loads(spec).get("name") or "recovered")
    try:
        last_good = None if src.get("last_good_time_s") is None else max(0.0, float(src["last_good_time_s"]))
    except (TypeError, ValueError):
        last_good = None
    return (folder.name, mission_id, name, src.get("terrain"), spec, status,
            1.0 if status == "completed" else 0.0, error, last_good, summary,
            str(src.get("created_at") or _created(folder)), src.get("started_at"), src.get("finished_at") or _now_iso())


def _now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def _mission_row(doc: dict) -> tuple:
    spec = _spec_json(doc.get("spec"))
    now = _now_iso()
    return (str(doc["id"]), str(doc.get("name") or json.loads(spec).get("name") or "recovered"),
            json.loads(spec).get("terrain"), spec, str(doc.get("created_at") or now),
            str(doc.get("updated_at") or doc.get("created_at") or now))


def reindex(store: Store, found: Found) -> Recovery:
    """After the Store connected and migrated: give every file without a row one (see the module
    doc), quarantine what cannot be understood. Returns what was done."""
    data = store.data_dir
    if found.moved_to is not None:
        what = f"{store.db_path} was unusable ({found.problem or 'empty (0 bytes)'}); moved to {found.moved_to}"
        n = sum(len(v) for k, v in found.salvaged.items() if k != "meta")
        what += f"; {n} row(s) salvaged from it" + (f", {found.unreadable_rows} unreadable" if found.unreadable_rows else "")
        what += f"; a new {DB_NAME} was created"
    elif not found.existed:
        what = f"{store.db_path} was missing" + (f" ({found.problem})" if found.problem else "")
        what += "; a new one was created"
    else:
        what = f"{store.db_path} is sound and was kept"
    rec = Recovery(what)
    salvaged = {t: _by_id(found.salvaged.get(t, [])) for t in ("terrains", "missions", "runs")}

    def known(table: str) -> set[str]:
        return {r[0] for r in store._query(f"SELECT id FROM {table}")}

    def set_apart(path: Path, why: str) -> None:
        rel = str(path.relative_to(data))
        try:
            dest = quarantine(data, path, why)
        except OSError as exc:
            why = f"{why} (and it could not be moved: {exc})"
            dest = path
        rec.quarantined.append((rel, dest.name, why))

    # missions first: runs keep their mission_id when the mission comes back
    have = known("missions")
    mdir = data / "missions"
    docs: dict[str, tuple[dict, Path | None]] = {mid: (row, None) for mid, row in salvaged["missions"].items()}
    if mdir.is_dir():
        for p in sorted(mdir.iterdir()):
            mid = p.name[: -len(".json")] if p.name.endswith(".json") else ""
            if p.is_file() and _ID_RE.match(mid) and mid not in have:
                doc = _read_json_file(p)
                if doc is None or doc.get("id") != mid:
                    set_apart(p, "not a mission record (JSON object with its id)")
                    continue
                docs[mid] = (doc, p)
    for mid, (doc, path) in docs.items():
        if mid in have or not _ID_RE.match(mid):
            continue
        try:
            row = _mission_row(doc)
        except _Unreadable as exc:
            if path is not None:
                set_apart(path, str(exc))
            continue
        with store._tx() as c:
            c.execute("INSERT INTO missions (id, name, terrain, spec, created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?)", row)
        rec.missions.append(mid)

    have = known("terrains")
    tdir = data / "terrains"
    if tdir.is_dir():
        for folder in sorted(tdir.iterdir()):
            if not (folder.is_dir() and _ID_RE.match(folder.name)) or folder.name in have:
                continue
            try:
                row = _terrain_row(folder, _read_json_file(folder / META_NAME), salvaged["terrains"].get(folder.name))
                with store._tx() as c:
                    c.execute("INSERT INTO terrains (id, name, filename, format, up, scale, kind, sidecar, stats,"
                              " size_bytes, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", row)
            except (_Unreadable, OSError, sqlite3.IntegrityError) as exc:
                set_apart(folder, str(exc))
                continue
            rec.terrains.append(folder.name)

    missions = known("missions")
    have = known("runs")
    rdir = data / "runs"
    if rdir.is_dir():
        for folder in sorted(rdir.iterdir()):
            if not (folder.is_dir() and _ID_RE.match(folder.name)) or folder.name in have:
                continue
            try:
                row = _run_row(folder, _read_json_file(folder / META_NAME), salvaged["runs"].get(folder.name), missions)
                with store._tx() as c:
                    c.execute("INSERT INTO runs (id, mission_id, mission_name, terrain, spec, status, progress, error,"
                              " last_good_time_s, summary, created_at, started_at, finished_at)"
                              " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", row)
            except (_Unreadable, OSError, ValueError, sqlite3.IntegrityError) as exc:
                set_apart(folder, str(exc))
                continue
            rec.runs.append(folder.name)

    seeded = any(r.get("key") == "seeded_at" for r in found.salvaged.get("meta", []))
    if seeded or rec.terrains or rec.missions or rec.runs:  # do not seed the examples over them
        store._set_seeded()
    return rec
