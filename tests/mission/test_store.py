"""The SQLite store: WAL file, restart round trips, interrupted runs, atomic uploads, thread
safety, migrations, file-name safety and delete rules."""

from __future__ import annotations

import json
import shutil
import sqlite3
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest
import trimesh

from seasnake.mission import store as store_mod
from seasnake.mission.spec import MissionError, MissionSpec, load_mission, parse_mission
from seasnake.mission.status import RunStatus
from seasnake.mission.store import (
    MIGRATIONS,
    SCHEMA_VERSION,
    ConflictError,
    NotFoundError,
    Store,
    StoreError,
    TooLargeError,
    UnusableDatabaseError,
    safe_filename,
    sql_migration,
)
from seasnake.world.terrain import TerrainError

REPO = Path(__file__).resolve().parents[2]


def box_stl(extents=(1.0, 2.0, 3.0)) -> bytes:
    return trimesh.creation.box(extents=extents).export(file_type="stl")


def spec(terrain: str | None = None, name: str = "m", **kw) -> MissionSpec:
    d = {"version": 1, "name": name, "segments": [{"type": "joystick", "duration_s": 5.0}], **kw}
    if terrain is not None:
        d["terrain"] = terrain
    return parse_mission(d)


def wall_sidecar(n_faces: int = 12, **face) -> dict:
    """A wall sidecar that parses (``world.sidecar``) for a mesh of ``n_faces`` faces."""
    return {"name": "box", "triangles": n_faces, "top_depth_m": 0.0, "seabed_depth_m": 3.0,
            "face": {"face_index_range": [0, n_faces], "n_range_m": [-1.0, 1.0], "nominal_east_m": 0.0,
                     "outward_normal_ned": [0.0, -1.0, 0.0], "east_profile_m": [[0.0, 0.0], [3.0, 0.0]], **face}}


def snapshot(s: Store) -> tuple:
    """Files under the data directory (not the database itself) and row counts."""
    files = sorted(
        (str(p.relative_to(s.data_dir)), p.stat().st_size)
        for p in s.data_dir.rglob("*")
        if p.is_file() and not p.name.startswith(("seasnake.sqlite", "seasnake.lock"))
    )
    dirs = sorted(str(p.relative_to(s.data_dir)) for p in s.data_dir.rglob("*") if p.is_dir())
    return files, dirs, s.counts()


@pytest.fixture
def st(tmp_path):
    s = Store(tmp_path / "data")
    yield s
    s.close()


# -- the database file ---------------------------------------------------------------------------


def test_database_is_a_wal_file_with_schema_version(st):
    assert st.db_path == st.data_dir / "seasnake.sqlite" and st.db_path.is_file()
    assert st.journal_mode == "wal"
    # WAL is persistent in the file: an independent connection sees it, and the version
    other = sqlite3.connect(st.db_path)
    try:
        assert other.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert other.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == len(MIGRATIONS)
        tables = {r[0] for r in other.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    finally:
        other.close()
    assert {"terrains", "missions", "runs", "meta"} <= tables
    assert st.schema_version == SCHEMA_VERSION


def test_foreign_keys_are_enforced(st):
    with pytest.raises(sqlite3.IntegrityError):
        with st._tx() as c:
            c.execute(
                "INSERT INTO runs (id, mission_id, mission_name, spec, status, created_at)"
                " VALUES ('r', 'no-such-mission', 'x', '{}', 'queued', 'now')"
            )
    assert st.counts()["runs"] == 0


def test_not_a_database_is_a_store_error(tmp_path):
    d = tmp_path / "data"
    d.mkdir()
    (d / "seasnake.sqlite").write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(StoreError, match="seasnake.sqlite"):
        Store(d)
    Store(tmp_path / "other").close()  # the lock of the failed open was released: no leak


def test_second_store_on_the_same_directory_is_refused(st):
    with pytest.raises(StoreError, match="in use by another open Store"):
        Store(st.data_dir)
    assert st.counts() == {"terrains": 0, "missions": 0, "runs": 0}  # the first one still works


def test_closed_store_refuses_work(tmp_path):
    s = Store(tmp_path)
    s.close()
    with pytest.raises(StoreError, match="closed"):
        s.list_runs()


# -- round trips across a restart ------------------------------------------------------------------


def test_write_close_reopen_read(tmp_path):
    data = box_stl()
    with Store(tmp_path) as s:
        t = s.add_terrain(data, "box.stl", name="the box", up="ned", scale=2.0)
        m = s.add_mission(spec(t["id"], name="box mission", seed=7))
        free = s.add_mission(spec(None, name="open water"))
        r = s.create_run(m["id"])
        s.start_run(r["id"])
        assert s.update_progress(r["id"], 0.5, 12.5, 30.0) is False
        s.write_run_file(r["id"], "summary.json", b'{"a": 1}')
        summary = {"duration_s": 25.0, "coverage_pct": np.float64(81.5), "collisions": np.int64(0),
                   "min_clearance_m": float("nan"), "per_thruster_N": np.array([1.0, 2.0])}
        s.finish_run(r["id"], "completed", summary=summary)
        before = (s.list_terrains(), s.list_missions(), s.list_runs())

    with Store(tmp_path) as s:
        after = (s.list_terrains(), s.list_missions(), s.list_runs())
        assert after == before
        (t2,) = after[0]
        assert t2["id"] == t["id"] and t2["name"] == "the box" and t2["up"] == "ned" and t2["scale"] == 2.0
        assert t2["format"] == "stl_binary" and t2["kind"] == "mesh" and not t2["has_sidecar"]
        assert t2["size_bytes"] == len(data)
        # the stats are the loader's: a box of 1 x 2 x 3 scaled by 2 has area 2 (2 + 6 + 3) 4
        assert t2["stats"]["triangles"] == 12 and t2["stats"]["area_m2"] == pytest.approx(88.0)
        assert s.terrain_file(t["id"]).read_bytes() == data  # the bytes as uploaded
        assert s.terrain_sidecar(t["id"]) is None
        assert s.load_terrain(t["id"]).mesh.area == pytest.approx(88.0)
        assert s.get_mission(m["id"])["spec"] == spec(t["id"], name="box mission", seed=7)
        assert s.get_mission(free["id"])["spec"].terrain is None
        run = s.get_run(r["id"])
        assert run["status"] == "completed" and run["progress"] == 1.0 and run["sim_time_s"] == 12.5
        # JSON has no NaN: a figure that does not apply is null; numpy values are plain numbers
        assert run["summary"] == {"duration_s": 25.0, "coverage_pct": 81.5, "collisions": 0,
                                  "min_clearance_m": None, "per_thruster_N": [1.0, 2.0]}
        assert run["spec"] == s.get_mission(m["id"])["spec"]
        assert run["started_at"] <= run["finished_at"] and run["error"] is None
        assert s.run_files(r["id"]) == ["summary.json"]
        assert s.run_file(r["id"], "summary.json").read_bytes() == b'{"a": 1}'
        assert s.interrupted_at_open == []


def test_timestamps_are_iso8601_utc(st):
    from datetime import datetime, timedelta

    m = st.add_mission(spec())
    for key in ("created_at", "updated_at"):
        ts = datetime.fromisoformat(m[key])
        assert ts.utcoffset() == timedelta(0)


def test_run_keeps_the_spec_it_was_created_with(st):
    m = st.add_mission(spec(name="v1"))
    r = st.create_run(m["id"])
    st.update_mission(m["id"], spec(name="v2", seed=9))
    assert st.get_run(r["id"])["spec"].name == "v1" and st.get_mission(m["id"])["name"] == "v2"
    assert st.get_mission(m["id"])["updated_at"] >= st.get_mission(m["id"])["created_at"]


# -- interrupted runs ------------------------------------------------------------------------------


def test_runs_in_progress_at_close_are_interrupted_on_reopen(tmp_path):
    with Store(tmp_path) as s:
        t = s.add_terrain(box_stl(), "box.stl")
        m = s.add_mission(spec(t["id"]))
        running, queued, done = (s.create_run(m["id"])["id"] for _ in range(3))
        s.start_run(running)
        s.update_progress(running, 0.25, 4.0, 12.0)
        s.start_run(done)
        s.finish_run(done, "failed", error="diverged", last_good_time_s=3.5, summary={"x": 1})
        s.write_run_file(running, "recording.npz", b"partial")
        listing = snapshot(s)

    with Store(tmp_path) as s:
        assert sorted(s.interrupted_at_open) == sorted([running, queued])
        r = s.get_run(running)
        assert r["status"] == "interrupted" and r["error"] == "process stopped while the run was running"
        assert r["progress"] == 0.25 and r["sim_time_s"] == 4.0 and r["finished_at"] is not None
        q = s.get_run(queued)
        assert q["status"] == "interrupted" and q["error"] == "process stopped while the run was queued"
        f = s.get_run(done)
        assert (f["status"], f["error"], f["last_good_time_s"], f["summary"]) == ("failed", "diverged", 3.5, {"x": 1})
        assert snapshot(s) == listing  # terrains, missions, run files all still there
        with pytest.raises(ConflictError, match="interrupted"):
            s.finish_run(running, "completed")


def test_a_dropped_store_releases_its_directory(tmp_path):
    s = Store(tmp_path)
    r = s.create_run(s.add_mission(spec())["id"])["id"]
    s.start_run(r)
    del s  # never closed
    with Store(tmp_path) as s:
        assert s.get_run(r)["status"] == "interrupted"


def test_run_of_a_killed_process_shows_as_interrupted(tmp_path):
    """A real crash: the process dies (os._exit) in the middle of a run, holding the store."""
    script = textwrap.dedent(
        f"""
        import os
        from seasnake.mission.spec import parse_mission
        from seasnake.mission.store import Store
        s = Store({str(tmp_path)!r})
        m = s.add_mission(parse_mission({{"version": 1, "segments": [{{"type": "joystick", "duration_s": 5}}]}}))
        r = s.create_run(m["id"])
        s.start_run(r["id"])
        for i in range(10):
            s.update_progress(r["id"], i / 10, float(i), 10.0 - i)
        print(r["id"], flush=True)
        os._exit(3)
        """
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 3, out.stderr
    run_id = out.stdout.strip()
    with Store(tmp_path) as s:  # the kernel released the directory lock
        r = s.get_run(run_id)
        assert r["status"] == "interrupted" and "while the run was running" in r["error"]
        assert r["progress"] == pytest.approx(0.9) and r["sim_time_s"] == 9.0
        assert len(s.list_missions()) == 1


# -- uploads that fail leave nothing ---------------------------------------------------------------


def test_bad_uploads_leave_directory_and_tables_unchanged(st, monkeypatch):
    st.add_terrain(box_stl(), "good.stl")
    before = snapshot(st)
    png = b"\x89PNG\r\n\x1a\n" + bytes(200)
    truncated = box_stl()[:-30]
    with pytest.raises(TerrainError) as e:
        st.add_terrain(png, "photo.stl")
    assert e.value.check == "format" and "photo.stl" in str(e.value)
    with pytest.raises(TerrainError) as e:
        st.add_terrain(b"", "empty.stl")
    assert e.value.check == "empty"
    with pytest.raises(TerrainError) as e:
        st.add_terrain(truncated, "cut.stl")
    assert e.value.check in ("format", "header_mismatch") and "cut.stl" in str(e.value)
    with pytest.raises(TerrainError) as e:
        st.add_terrain(box_stl(), "box.stl", up="x_up")
    assert e.value.check == "up"
    with pytest.raises(StoreError, match="says 99 triangles, the mesh has 12"):
        st.add_terrain(box_stl(), "box.stl", sidecar={"face": {}, "triangles": 99})
    with pytest.raises(StoreError, match="neither 'face'"):
        st.add_terrain(box_stl(), "box.stl", sidecar={"name": "x"})
    # parsed as the planners read it: errors name the file and the field
    with pytest.raises(StoreError, match=r"sidecar 'box.stl': face.outward_normal_ned: missing"):
        st.add_terrain(box_stl(), "box.stl", sidecar={"face": {}, "triangles": 12})
    with pytest.raises(StoreError, match=r"face.face_index_range: faces up to 40 in a mesh of 12 faces"):
        st.add_terrain(box_stl(), "box.stl", sidecar=wall_sidecar(face_index_range=[0, 40]))
    with pytest.raises(StoreError, match=r"face.outward_normal_ned: must be a unit vector"):
        st.add_terrain(box_stl(), "box.stl", sidecar=wall_sidecar(outward_normal_ned=[0.0, -2.0, 0.0]))
    assert snapshot(st) == before

    # a failure after the mesh file was written (here: writing the sidecar) removes the file
    real = store_mod.write_atomic
    written = []

    def failing(path, content):
        if Path(path).name == "sidecar.json":
            raise OSError(28, "No space left on device")
        written.append(Path(path))
        return real(path, content)

    monkeypatch.setattr(store_mod, "write_atomic", failing)
    with pytest.raises(OSError, match="No space"):
        st.add_terrain(box_stl(), "late.stl", sidecar=wall_sidecar())
    assert len(written) == 1 and not written[0].exists()
    assert snapshot(st) == before

    # and a failure of the insert itself
    monkeypatch.setattr(store_mod, "write_atomic", real)
    monkeypatch.setattr(store_mod, "_display_name", lambda name: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        st.add_terrain(box_stl(), "late.stl")
    assert snapshot(st) == before


def test_size_cap_names_the_file_and_its_size(st):
    data = box_stl()
    before = snapshot(st)
    with pytest.raises(TooLargeError) as e:
        st.add_terrain(data, "big scan.stl", max_bytes=len(data) - 1)
    msg = str(e.value)
    assert "big scan.stl" in msg and f"{len(data)} bytes" in msg and f"{len(data) - 1} bytes" in msg
    assert isinstance(e.value, StoreError) and isinstance(e.value, ValueError)
    assert snapshot(st) == before
    assert st.add_terrain(data, "fits.stl", max_bytes=len(data))["size_bytes"] == len(data)


@pytest.mark.parametrize(
    "filename, stored",
    [
        ("../../evil.stl", "evil.stl"),
        ("..\\..\\windows\\evil.stl", "evil.stl"),
        ("/etc/passwd", "passwd"),
        ("..", "terrain"),
        ("", "terrain"),
        (".bashrc", "bashrc"),
        ("my scan (2).stl", "my_scan_2_.stl"),
        ("a/b/\x00nul.stl", "_nul.stl"),
    ],
)
def test_uploaded_file_names_cannot_leave_their_folder(st, filename, stored):
    t = st.add_terrain(box_stl(), filename)
    path = st.terrain_file(t["id"])
    assert t["filename"] == stored and path.name == stored
    assert path.parent == st.data_dir / "terrains" / t["id"] and path.is_file()
    outside = [p for p in st.data_dir.parent.rglob("*") if p.is_file() and st.data_dir not in p.parents]
    assert outside == []


def test_safe_filename_keeps_the_extension_of_long_names():
    name = safe_filename("x" * 500 + ".stl")
    assert len(name) == 120 and name.endswith(".stl")


def test_run_file_names_must_be_plain(st):
    r = st.create_run(st.add_mission(spec())["id"])
    for bad in ("../escape.txt", "a/b.txt", ".hidden", ""):
        with pytest.raises(StoreError, match="not a plain file name"):
            st.write_run_file(r["id"], bad, b"x")
    assert not (st.data_dir / "runs" / "escape.txt").exists()
    with pytest.raises(NotFoundError, match="run file"):
        st.run_file(r["id"], "recording.npz")


# -- missions: validation before any write ---------------------------------------------------------

GOOD = """
version: 1
name: wall
segments:
  - type: wall_mapping
    standoff_m: 2.5
"""

BAD_MISSIONS = {
    "unknown segment type": ("version: 1\nsegments:\n  - type: teleport\n", "segments.0"),
    "negative spacing": ("version: 1\nsegments:\n  - type: wall_mapping\n    standoff_m: -2.5\n", "standoff_m"),
    "negative overlap": (
        "version: 1\nsegments:\n  - type: lawnmower\n    polygon_ne_m: [[0, 0], [10, 0], [0, 10]]\n"
        "    overlap: -0.2\n",
        "segments.0.lawnmower.overlap",
    ),
    "NaN waypoint": (
        "version: 1\nsegments:\n  - type: waypoints\n    points_ned_m: [[0, 0, 5], [10, .nan, 5]]\n",
        "segments.0.waypoints.points_ned_m.1.1",
    ),
    "wrong version": ("version: 2\nsegments:\n  - type: joystick\n    duration_s: 5\n", "version"),
    "not YAML": ("version: 1\nsegments: [\n", "<yaml>"),
}


@pytest.mark.parametrize("case", sorted(BAD_MISSIONS))
def test_bad_mission_files_fail_with_field_names_and_leave_the_store_untouched(st, case):
    st.add_mission_text(GOOD, "good.yaml")
    text, field = BAD_MISSIONS[case]
    before = snapshot(st)
    with pytest.raises(MissionError) as e:
        st.add_mission_text(text, "upload.yaml")
    assert field in str(e.value) and e.value.source == "upload.yaml"
    assert snapshot(st) == before


def test_mission_with_a_missing_terrain_names_the_field_and_value(st, tmp_path):
    before = snapshot(st)
    for ref in ("0123456789ab", "terrain/nowhere.ply"):
        with pytest.raises(StoreError, match=rf"terrain: no stored terrain with id {ref!r} \(a mission in the store"):
            st.add_mission_text(GOOD + f"terrain: {ref}\n", "upload.yaml")
        with pytest.raises(StoreError, match="terrain"):
            st.add_mission(spec(ref))
    assert snapshot(st) == before
    m = st.add_mission(spec())
    with pytest.raises(StoreError, match="no stored terrain with id 'gone'"):
        st.update_mission(m["id"], spec("gone"))
    assert st.get_mission(m["id"])["spec"] == spec()
    # a stored id is accepted; a file is not, and it is refused as a missing one is (issue 11:
    # the message does not tell whether a path exists)
    mesh = tmp_path / "local.stl"
    mesh.write_bytes(box_stl())
    with pytest.raises(StoreError) as there:
        st.add_mission(spec(str(mesh)))
    with pytest.raises(StoreError) as nowhere:
        st.add_mission(spec(str(tmp_path / "nowhere.stl")))
    assert str(there.value).replace(str(mesh), "X") == str(nowhere.value).replace(str(tmp_path / "nowhere.stl"), "X")
    assert [x["id"] for x in st.list_missions()] == [m["id"]]
    tid = st.add_terrain(box_stl(), "b.stl")["id"]
    assert st.add_mission_text(GOOD + f"terrain: {tid}\n", "ok.yaml")["terrain"] == tid


def test_relative_terrain_paths_are_no_longer_tried_against_the_terrain_dirs(tmp_path):
    """``terrain_dirs`` is ignored: a kept mission names a stored terrain by its id (the server's
    StoreResolver maps the seeded examples' ``terrain/steep_wall.ply`` to the stored id first)."""
    with Store(tmp_path / "data", terrain_dirs=[REPO]) as s:
        for ref in ("terrain/steep_wall.ply", "terrain/none.ply"):
            with pytest.raises(StoreError, match=f"no stored terrain with id '{ref}'"):
                s.add_mission(spec(ref))
        assert s.list_missions() == []


def test_add_mission_text_round_trip(st):
    m = st.add_mission_text(GOOD, "good.yaml")
    assert m["spec"] == load_mission(GOOD, text=True) and m["name"] == "wall"
    assert st.list_missions() == [st.get_mission(m["id"])]


# -- run status --------------------------------------------------------------------------------------


def test_run_status_transitions(st):
    m = st.add_mission(spec())
    r = st.create_run(m["id"])["id"]
    assert st.get_run(r)["status"] == "queued" and st.get_run(r)["progress"] == 0.0
    with pytest.raises(ConflictError, match="queued; it cannot become completed"):
        st.finish_run(r, "completed")
    with pytest.raises(ConflictError, match="only kept for a running run"):
        st.update_progress(r, 0.1, 1.0, 5.0)
    assert st.start_run(r)["started_at"] is not None
    with pytest.raises(ConflictError, match="only a queued run can start"):
        st.start_run(r)
    for bad in ({"fraction": 1.5}, {"fraction": float("nan")}, {"sim_time_s": -1.0}, {"eta_s": float("inf")}):
        args = {"fraction": 0.5, "sim_time_s": 1.0, "eta_s": 2.0, **bad}
        with pytest.raises(StoreError, match=next(iter(bad))):
            st.update_progress(r, **args)
    st.update_progress(r, 0.4, 2.0, None)
    assert (st.get_run(r)["progress"], st.get_run(r)["eta_s"]) == (0.4, None)
    with pytest.raises(StoreError, match="needs an error"):
        st.finish_run(r, "failed")
    with pytest.raises(StoreError, match="finish status"):
        st.finish_run(r, "interrupted")
    for synonym in ("done", "succeeded", "error"):  # only the strings the store writes
        with pytest.raises(StoreError, match=r"finish status must be one of \('completed', 'failed', 'cancelled'\)"):
            st.finish_run(r, synonym)
    with pytest.raises(StoreError, match="last_good_time_s"):
        st.finish_run(r, "failed", error="x", last_good_time_s=float("nan"))
    f = st.finish_run(r, "failed", error="NaN in the joint rates", last_good_time_s=1.8)
    assert (f["status"], f["progress"], f["last_good_time_s"]) == ("failed", 0.4, 1.8)
    assert f["status"] is RunStatus.FAILED and not f["status"].active
    with pytest.raises(ConflictError, match="failed"):
        st.finish_run(r, "cancelled")
    with pytest.raises(NotFoundError, match="no run with id 'nope'"):
        st.start_run("nope")
    with pytest.raises(NotFoundError, match="no mission with id 'nope'"):
        st.create_run("nope")


def test_cancel(st):
    m = st.add_mission(spec())
    q, r = st.create_run(m["id"])["id"], st.create_run(m["id"])["id"]
    assert st.request_cancel(q)["status"] == "cancelled"  # never started
    st.start_run(r)
    assert st.update_progress(r, 0.1, 1.0, 9.0) is False
    assert st.request_cancel(r)["status"] == "running"
    assert st.update_progress(r, 0.2, 2.0, 8.0) is True  # the worker learns it here
    assert st.finish_run(r, "cancelled", last_good_time_s=2.0)["status"] == "cancelled"
    with pytest.raises(ConflictError, match="cancelled"):
        st.request_cancel(r)


def test_concurrent_progress_updates_and_listing(st):
    m = st.add_mission(spec())
    runs = [st.create_run(m["id"])["id"] for _ in range(4)]
    for r in runs:
        st.start_run(r)
    n = 150
    errors: list[BaseException] = []
    writers_done = threading.Event()
    seen = {r: -1.0 for r in runs}
    listings = [0]

    def writer(run_id):
        try:
            for i in range(1, n + 1):
                st.update_progress(run_id, i / n, float(i), float(n - i))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    def reader():
        try:
            while not writers_done.is_set():
                for row in st.list_runs(m["id"]):
                    p = row["progress"]
                    assert 0.0 <= p <= 1.0 and p >= seen[row["id"]]  # never goes backwards
                    assert row["sim_time_s"] == pytest.approx(p * n)  # one row is written at once
                    seen[row["id"]] = p
                listings[0] += 1
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(r,)) for r in runs]
    rt = threading.Thread(target=reader)
    rt.start()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    writers_done.set()
    rt.join()
    assert errors == []
    assert listings[0] > 0
    for r in runs:
        row = st.get_run(r)
        assert (row["progress"], row["sim_time_s"], row["eta_s"]) == (1.0, float(n), 0.0)


# -- migrations --------------------------------------------------------------------------------------


def test_an_appended_migration_upgrades_a_copy_and_keeps_the_data(tmp_path):
    src, copy = tmp_path / "v1", tmp_path / "v2"
    with Store(src) as s:
        t = s.add_terrain(box_stl(), "box.stl")
        m = s.add_mission(spec(t["id"], name="kept"))
        r = s.create_run(m["id"])["id"]
        s.start_run(r)
        s.finish_run(r, "completed", summary={"coverage_pct": 90.0})
    shutil.copytree(src, copy)
    v2 = MIGRATIONS + (
        sql_migration(
            "run notes",
            "ALTER TABLE runs ADD COLUMN note TEXT NOT NULL DEFAULT ''",
            "UPDATE runs SET note = 'from v1'",
        ),
    )
    with Store(copy, migrations=v2) as s:
        assert s.schema_version == 2
        assert s.get_mission(m["id"])["spec"] == spec(t["id"], name="kept")
        assert s.get_run(r)["summary"] == {"coverage_pct": 90.0}
        assert s.terrain_file(t["id"]).read_bytes() == box_stl()
        assert s._query_one("SELECT note FROM runs WHERE id = ?", (r,))[0] == "from v1"
    with sqlite3.connect(copy / "seasnake.sqlite") as c:
        assert c.execute("PRAGMA user_version").fetchone()[0] == 2
    with Store(copy, migrations=v2) as s:  # applied once
        assert s.schema_version == 2
    # the code of version 1 refuses the newer file, and leaves it alone
    with pytest.raises(StoreError, match="schema version 2 is newer than this seasnake knows \\(1\\)"):
        Store(copy)
    with Store(src) as s:  # the original is untouched
        assert s.schema_version == 1 and s.get_run(r)["status"] == "completed"


def test_a_failing_migration_rolls_back(tmp_path):
    with Store(tmp_path) as s:
        m = s.add_mission(spec())

    def broken(conn):
        conn.execute("ALTER TABLE missions ADD COLUMN half TEXT")
        conn.execute("SELECT * FROM no_such_table")

    with pytest.raises(StoreError, match="migration 2 \\(broken\\) failed"):
        Store(tmp_path, migrations=MIGRATIONS + (store_mod.Migration("broken", broken),))
    with Store(tmp_path) as s:
        assert s.schema_version == 1
        cols = [r[1] for r in s._query("PRAGMA table_info(missions)")]
        assert "half" not in cols and s.get_mission(m["id"])["spec"] == spec()


# -- deleting ----------------------------------------------------------------------------------------


def test_delete_rules(st):
    t = st.add_terrain(box_stl(), "box.stl")
    m = st.add_mission(spec(t["id"], name="user"))
    with pytest.raises(ConflictError, match=rf"terrain {t['id']} is used by mission\(s\) {m['id']} \('user'\)"):
        st.delete_terrain(t["id"])
    r = st.create_run(m["id"])["id"]
    st.start_run(r)
    st.write_run_file(r, "recording.npz", b"data")
    with pytest.raises(ConflictError, match=rf"active run\(s\) {r} \(running\)"):
        st.delete_mission(m["id"])
    with pytest.raises(ConflictError, match="running; cancel it"):
        st.delete_run(r)
    st.finish_run(r, "completed", summary={})
    st.delete_mission(m["id"])
    with pytest.raises(NotFoundError, match=f"no mission with id '{m['id']}'"):
        st.get_mission(m["id"])
    kept = st.get_run(r)  # a finished run outlives its mission, with the spec it ran
    assert kept["mission_id"] is None and kept["mission_name"] == "user" and kept["spec"].terrain == t["id"]
    assert st.run_files(r) == ["recording.npz"]
    st.load_terrain(t["id"])  # cached
    st.delete_terrain(t["id"])
    assert not (st.data_dir / "terrains" / t["id"]).exists()
    for call in (st.get_terrain, st.load_terrain, st.terrain_file, st.terrain_sidecar, st.delete_terrain):
        with pytest.raises(NotFoundError, match=f"no terrain with id '{t['id']}'"):
            call(t["id"])
    folder = st.run_dir(r)
    st.delete_run(r)
    assert not folder.exists() and st.counts() == {"terrains": 0, "missions": 0, "runs": 0}
    with pytest.raises(NotFoundError) as e:
        st.delete_run(r)
    assert (e.value.kind, e.value.id) == ("run", r) and isinstance(e.value, StoreError)


def test_terrain_of_an_active_run_cannot_be_deleted(st):
    t = st.add_terrain(box_stl(), "box.stl")
    m = st.add_mission(spec(t["id"]))
    r = st.create_run(m["id"])["id"]
    st.update_mission(m["id"], spec())  # the mission no longer uses it, the queued run does
    with pytest.raises(ConflictError, match=rf"run\(s\) {r} \(queued\)"):
        st.delete_terrain(t["id"])
    st.request_cancel(r)
    st.delete_terrain(t["id"])


def test_leftover_folders_of_a_crash_are_moved_to_quarantine_at_open(tmp_path):
    with Store(tmp_path) as s:
        t = s.add_terrain(box_stl(), "box.stl")
    orphan = tmp_path / "terrains" / "0123456789ab"
    orphan.mkdir()
    (orphan / "half.stl").write_bytes(b"x")
    other = tmp_path / "terrains" / "not-an-id"
    other.mkdir()
    stray = tmp_path / "missions" / "ba9876543210.json"
    stray.parent.mkdir(exist_ok=True)
    stray.write_text("{}")
    with Store(tmp_path) as s:
        assert not orphan.exists() and not stray.exists() and other.exists()  # only names like our ids
        assert s.terrain_file(t["id"]).is_file()
    moved = sorted(p.name for p in (tmp_path / "quarantine").iterdir())
    assert [m for m in moved if m.endswith("terrains-0123456789ab")] and [m for m in moved if m.endswith("ba9876543210.json")]
    assert next((tmp_path / "quarantine").glob("*terrains-0123456789ab")).joinpath("half.stl").read_bytes() == b"x"
    assert "no terrain row with id 0123456789ab" in (tmp_path / "quarantine" / "quarantine.log").read_text()


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
            and p.name != "seasnake.lock"}


def _user_data(tmp_path: Path) -> tuple[Path, dict]:
    """A data directory with a terrain (up/scale not the defaults), a mission, a completed
    run and a cancelled-while-queued one; returns it and its rows."""
    d = tmp_path / "data"
    with Store(d) as s:
        t = s.add_terrain(box_stl(), "box.stl", name="the box", up="ned", scale=2.0)
        m = s.add_mission(spec(t["id"], name="box mission", seed=7))
        r = s.create_run(m["id"])["id"]
        s.start_run(r)
        s.write_run_file(r, "summary.json", b'{"duration_s": 5.0, "run": {"status": "completed"}}')
        s.finish_run(r, "completed", summary={"duration_s": 5.0})
        q = s.create_run(m["id"])["id"]
        s.request_cancel(q)
        rows = {"terrains": s.list_terrains(), "missions": s.list_missions(), "runs": s.list_runs()}
    return d, rows


@pytest.mark.parametrize("damage, problem", [
    ("empty", "the database is empty (0 bytes) while the data directory holds 1 terrain folder, 2 run folders, 1 mission file"),
    ("missing", "the database is missing while the data directory holds 1 terrain folder"),
    ("garbage", "not a SQLite database (file is not a database)"),
    ("no tables", "the database holds no tables while the data directory holds"),
])
def test_a_database_that_cannot_be_trusted_is_refused_and_nothing_is_touched(tmp_path, damage, problem):
    d, _ = _user_data(tmp_path)
    db = d / "seasnake.sqlite"
    if damage == "missing":
        db.unlink()
    elif damage == "empty":
        db.write_bytes(b"")
    elif damage == "garbage":
        db.write_bytes(b"\x00garbage" * 1000)
    else:
        db.unlink()
        c = sqlite3.connect(db)  # a valid SQLite file without tables (another program's)
        c.execute("CREATE TABLE x (a)")
        c.execute("DROP TABLE x")
        c.close()
    before = _files(d)
    with pytest.raises(UnusableDatabaseError) as e:
        Store(d)
    assert e.value.path == db and problem in str(e.value) and "seasnake serve --recover" in str(e.value)
    assert _files(d) == before
    Store(tmp_path / "other").close()  # the directory lock was released


def test_an_empty_database_file_in_a_new_directory_opens_and_seeds(tmp_path):
    d = tmp_path / "data"
    d.mkdir()
    (d / "seasnake.sqlite").write_bytes(b"")
    with Store(d) as s:
        done = s.seed_examples(REPO / "terrain", REPO / "missions")
        assert done["terrains"] and s.counts()["terrains"] == len(done["terrains"])


def test_recover_rebuilds_every_row_from_the_files(tmp_path):
    d, rows = _user_data(tmp_path)
    (d / "seasnake.sqlite").unlink()
    with Store(d, recover=True) as s:
        assert s.list_terrains() == rows["terrains"]  # up, scale, name, stats, created_at as they were
        assert s.list_missions() == rows["missions"]
        got = {r["id"]: r for r in s.list_runs()}
        for r in rows["runs"]:
            g = got[r["id"]]
            for k in ("mission_id", "mission_name", "terrain", "spec", "status", "error", "created_at", "finished_at"):
                assert g[k] == r[k], k
        done = next(g for g in got.values() if g["status"] == "completed")
        assert done["summary"] == {"duration_s": 5.0} and done["progress"] == 1.0
        assert sorted(s.recovery.terrains) == [t["id"] for t in rows["terrains"]] and not s.recovery.quarantined
        assert s.seed_examples(REPO / "terrain", REPO / "missions") == {"terrains": {}, "missions": {}}
    with Store(d) as s:  # a plain open afterwards: the new database is sound
        assert s.counts() == {"terrains": 1, "missions": 1, "runs": 2}


def test_recover_sets_a_damaged_database_aside_and_salvages_its_rows(tmp_path):
    d, rows = _user_data(tmp_path)
    mid = rows["missions"][0]["id"]
    (d / "missions" / f"{mid}.json").unlink()  # only the database still knows the mission
    db = d / "seasnake.sqlite"
    raw = bytearray(db.read_bytes())
    raw[:16] = b"not a header...."  # unreadable as a whole; the pages are still there
    db.write_bytes(bytes(raw))
    with pytest.raises(UnusableDatabaseError, match="not a SQLite database"):
        Store(d)
    with Store(d, recover=True) as s:
        assert "unusable" in s.recovery.database
        assert [m["id"] for m in s.list_missions()] == []  # the header is gone: nothing to salvage
        assert {t["id"] for t in s.list_terrains()} == {rows["terrains"][0]["id"]}
        assert len(s.list_runs()) == 2  # from their folders (mission_id None: the mission is gone)
        assert all(r["mission_id"] is None for r in s.list_runs())
    moved = [p for p in (d / "quarantine").iterdir() if p.name.endswith("seasnake.sqlite")]
    assert len(moved) == 1 and moved[0].read_bytes() == bytes(raw)


# -- examples ----------------------------------------------------------------------------------------


def test_seed_examples_on_first_start(tmp_path):
    with Store(tmp_path) as s:
        done = s.seed_examples(REPO / "terrain", REPO / "missions")
        assert set(done["terrains"]) == {"steep_wall.ply", "pipeline.ply"}
        yamls = sorted(p.name for p in (REPO / "missions").glob("*.yaml"))
        assert sorted(done["missions"]) == yamls and "demo_wall_mapping.yaml" in yamls
        for fname, tid in done["terrains"].items():
            t = s.get_terrain(tid)
            side = json.loads((REPO / "terrain" / fname).with_suffix(".json").read_text())
            assert t["up"] == "ned" and t["has_sidecar"] and s.terrain_sidecar(tid) == side
            assert t["kind"] == {"steep_wall.ply": "wall", "pipeline.ply": "pipeline"}[fname]
            assert t["stats"]["triangles"] == side["triangles"]
            # NED file loaded as NED: the mesh bounds are the sidecar's (the generator's facts)
            np.testing.assert_allclose(s.load_terrain(tid).mesh.bounds, side["bounds_m"], atol=1e-5)
            assert s.terrain_file(tid).read_bytes() == (REPO / "terrain" / fname).read_bytes()
        for yname, mid in done["missions"].items():
            original = load_mission(REPO / "missions" / yname)
            stored = s.get_mission(mid)["spec"]
            if original.terrain is None:
                assert stored == original
            else:
                assert stored.terrain == done["terrains"][Path(original.terrain).name]
                assert stored.model_copy(update={"terrain": original.terrain}) == original
        demo = s.get_mission(done["missions"]["demo_wall_mapping.yaml"])
        assert s.get_terrain(demo["terrain"])["kind"] == "wall"
        assert s.seed_examples(REPO / "terrain", REPO / "missions") == {"terrains": {}, "missions": {}}
        for m in s.list_missions():
            s.delete_mission(m["id"])
        counts = s.counts()
    with Store(tmp_path) as s:  # seeded once: deleted examples do not come back
        assert s.seed_examples(REPO / "terrain", REPO / "missions") == {"terrains": {}, "missions": {}}
        assert s.counts() == counts


def test_seeding_is_all_or_nothing(tmp_path):
    terr, miss = tmp_path / "terrain", tmp_path / "missions"
    terr.mkdir()
    miss.mkdir()
    shutil.copy(REPO / "terrain" / "steep_wall.ply", terr)
    shutil.copy(REPO / "terrain" / "steep_wall.json", terr)
    shutil.copy(REPO / "missions" / "demo_wall_mapping.yaml", miss)
    shutil.copy(REPO / "missions" / "pipeline_inspection.yaml", miss)  # its terrain is not there
    with Store(tmp_path / "data") as s:
        with pytest.raises(StoreError, match="pipeline.ply"):
            s.seed_examples(terr, miss)
        assert s.counts() == {"terrains": 0, "missions": 0, "runs": 0}
        (miss / "pipeline_inspection.yaml").unlink()
        (miss / "broken.yaml").write_text("version: 1\nsegments: []\n")
        with pytest.raises(MissionError, match="segments"):
            s.seed_examples(terr, miss)
        (miss / "broken.yaml").unlink()
        done = s.seed_examples(terr, miss)
        assert list(done["terrains"]) == ["steep_wall.ply"] and list(done["missions"]) == ["demo_wall_mapping.yaml"]
        assert s.counts() == {"terrains": 1, "missions": 1, "runs": 0}


def test_recover_salvages_the_rows_that_still_read_past_a_damaged_page(tmp_path):
    d, rows = _user_data(tmp_path)
    mid = rows["missions"][0]["id"]
    (d / "missions" / f"{mid}.json").unlink()  # only the database still knows the mission
    db = d / "seasnake.sqlite"
    c = sqlite3.connect(db)
    page_size = c.execute("PRAGMA page_size").fetchone()[0]
    root = c.execute("SELECT rootpage FROM sqlite_master WHERE name = 'runs'").fetchone()[0]
    c.close()
    raw = bytearray(db.read_bytes())
    raw[(root - 1) * page_size:(root - 1) * page_size + 8] = b"\xff" * 8  # the runs table's page
    db.write_bytes(bytes(raw))
    with pytest.raises(UnusableDatabaseError, match="quick_check"):
        Store(d)
    with Store(d, recover=True) as s:
        assert "1 mission" not in s.recovery.database and "salvaged" in s.recovery.database
        assert s.list_missions() == rows["missions"]  # salvaged from the damaged database
        assert s.list_terrains() == rows["terrains"]
        got = {r["id"]: (r["status"], r["mission_id"]) for r in s.list_runs()}
        assert got == {r["id"]: (r["status"], mid) for r in rows["runs"]}  # from their folders
    assert (d / "missions" / f"{mid}.json").is_file()  # its copy written again
