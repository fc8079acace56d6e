"""Faults that lose nothing (issue 11, item 5), each against the real ``seasnake serve``.

The cases, numbered (the issue's closing note lists them with their results):

F1  a brand-new empty data directory still seeds the examples
F2  ``kill -9`` of the server mid-run: its run child (in a process group of its own) dies
    within seconds, and after the restart the run shows ``interrupted`` and its folder gets
    no writes
F3  an empty (0 bytes) ``seasnake.sqlite`` beside terrain/run folders: refused, named, nothing
    deleted
F4  a missing ``seasnake.sqlite`` beside the folders: refused, named, nothing deleted
F5  garbage bytes in ``seasnake.sqlite``: refused, named, the file untouched
F6  a corrupted page in a real database after a clean stop: ``PRAGMA quick_check`` reports it,
    refused, named, the file untouched
F7  ``--recover`` over that corrupted database: the bad file moved to quarantine/ byte for
    byte, terrains, missions and runs listed again
F8  ``--recover`` over a missing database: the index rebuilt from the folders (a terrain
    without its ``.meta.json`` from its mesh and sidecar), an unreadable terrain folder and a
    run folder without a record moved to quarantine/ with the reason, nothing deleted
F9  cancel of a SIGSTOPped run child: killed within the grace period + a margin, the run
    ``cancelled``, the worker slot free (the queued second run starts and completes)
F10 a run whose outputs fail to write (disk full, injected: ``SEASNAKE_TEST_FAULT=enospc``)
    ends ``failed`` with the reason, without server paths
F11 SIGTERM while a slow chunked upload streams in: the server exits 0 within a few seconds
    and the upload leaves nothing on disk
"""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import socket
import sqlite3
import threading
import time
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

import pytest

from seasnake.mission.store import DB_NAME, LOCK_NAME, META_NAME, QUARANTINE_DIR, Store
from seasnake.server.worker import RunWorker

REPO = Path(__file__).resolve().parents[2]
REFUSE_TIMEOUT_S = 60.0
CANCEL_GRACE_S = 1.5
KILL_GRACE_S = 2.0  # worker.KILL_GRACE_S
SUPERVISOR_TICK_S = 0.5


def joystick_yaml(duration_s: float, name: str = "joystick") -> str:
    return (f"version: 1\nname: {name}\nsensor_noise: false\nstart: {{position_ned_m: [0, 0, 20]}}\n"
            f"segments:\n  - type: joystick\n    duration_s: {duration_s}\n"
            f"    schedule: [{{t_start_s: 0.5, t_end_s: {duration_s}, surge: 1.0}}]\n")


# -- helpers -----------------------------------------------------------------------------------


def snapshot(root: Path) -> dict[str, tuple[int, str]]:
    """Every file under ``root``: relative path -> (size, sha256)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            out[str(p.relative_to(root))] = (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def stat_snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root``: relative path -> (size, mtime_ns)."""
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*")) if p.is_file()}


@dataclass(frozen=True)
class Proc:
    pid: int
    ppid: int
    pgrp: int
    state: str


def session_processes(sid: int) -> list[Proc]:
    """Live (not zombie) processes of session ``sid`` (the server is its session's leader)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        rest = stat[stat.rindex(")") + 2:].split()
        state, ppid, pgrp, session = rest[0], int(rest[1]), int(rest[2]), int(rest[3])
        if session == sid and state not in ("Z", "X"):
            out.append(Proc(int(d), ppid, pgrp, state))
    return out


def run_children(server_pid: int) -> list[Proc]:
    """The server's run children: in its session, each the leader of a process group of its own."""
    return [p for p in session_processes(server_pid) if p.pid != server_pid and p.pgrp == p.pid]


def wait_for(pred, timeout_s: float, what: str, period_s: float = 0.05):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        v = pred()
        if v:
            return v
        time.sleep(period_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def post(srv, path: str, **kw):
    headers = {"origin": srv.origin, **kw.pop("headers", {})}
    return srv.request("POST", path, headers=headers, **kw)


def add_mission(srv, yaml_text: str) -> dict:
    r = post(srv, "/api/missions", content=yaml_text, headers={"content-type": "text/yaml"})
    assert r.status_code == 201, r.text
    return r.json()


def start_run(srv, mission_id: str) -> dict:
    r = post(srv, "/api/runs", json={"mission_id": mission_id})
    assert r.status_code == 202, r.text
    return r.json()


def run_of(srv, run_id: str) -> dict:
    r = srv.request("GET", f"/api/runs/{run_id}")
    assert r.status_code == 200, r.text
    return r.json()


def wait_run(srv, run_id: str, pred, timeout_s: float = 60.0) -> dict:
    return wait_for(lambda: (lambda r: r if pred(r) else None)(run_of(srv, run_id)), timeout_s,
                    f"run {run_id} to reach the expected state")


def simulating(run: dict) -> bool:
    return run["status"] == "running" and (run["sim_time_s"] or 0.0) >= 1.0


def finished(run: dict) -> bool:
    return run["status"] not in ("queued", "running")


def ids(srv, what: str) -> set[str]:
    r = srv.request("GET", f"/api/{what}")
    assert r.status_code == 200, r.text
    return {x["id"] for x in r.json()}


def refused(fresh_server, data: Path, *args: str) -> tuple[int, str]:
    """Start a server that must refuse: (exit code, its output)."""
    srv = fresh_server(*args, data_dir=data, wait=False)
    code = srv.proc.wait(timeout=REFUSE_TIMEOUT_S)
    return code, srv.log()


def assert_refused(code: int, out: str, db: Path, problem: str) -> None:
    assert code == 2, out
    assert f"seasnake serve: {db}: " in out, out  # the file, named in full
    assert problem in out, out
    assert "--recover" in out and "nothing was changed or deleted" in out, out
    assert "Traceback" not in out, out


# -- a data directory as a user has it: examples, a mission, a finished run ----------------------


@dataclass(frozen=True)
class Populated:
    data: Path
    terrains: frozenset[str]
    missions: frozenset[str]
    runs: frozenset[str]


@pytest.fixture(scope="module")
def populated(tmp_path_factory) -> Populated:
    """Seeded examples, a mission and its completed run, written by the real Store and run
    worker and closed cleanly (the database checkpointed: no -wal file)."""
    data = tmp_path_factory.mktemp("populated") / "data"
    with Store(data, terrain_dirs=[REPO]) as st:
        st.seed_examples(REPO / "terrain", REPO / "missions")
        m = st.add_mission_text(joystick_yaml(2.0, "short"))
        r = st.create_run(m["id"])
        w = RunWorker(st, plots=False).start()
        try:
            w.submit(r["id"])
            wait_for(lambda: st.get_run(r["id"])["status"] not in ("queued", "running"), 60.0, "the run")
        finally:
            w.close()
        assert st.get_run(r["id"])["status"] == "completed", st.get_run(r["id"])["error"]
        pop = Populated(data, frozenset(t["id"] for t in st.list_terrains()),
                        frozenset(x["id"] for x in st.list_missions()), frozenset(x["id"] for x in st.list_runs()))
    assert not (data / f"{DB_NAME}-wal").exists()
    return pop


def copy_of(pop: Populated, tmp_path: Path) -> Path:
    dest = tmp_path / "data"
    shutil.copytree(pop.data, dest)
    return dest


# -- F1, F2 --------------------------------------------------------------------------------------


def test_f1_f2_kill_9_mid_run_leaves_no_child_and_no_writes_after_restart(fresh_server, tmp_path):
    data = tmp_path / "data"
    srv = fresh_server(data_dir=data)
    # F1: a new, empty data directory is seeded as before
    assert len(ids(srv, "terrains")) == 2 and len(ids(srv, "missions")) >= 3
    m = add_mission(srv, joystick_yaml(600.0, "long"))
    run = start_run(srv, m["id"])
    wait_run(srv, run["id"], simulating)
    children = run_children(srv.proc.pid)
    assert len(children) == 1, children  # the run child, leader of its own process group
    child = children[0]
    folder = data / "runs" / run["id"]
    assert folder.is_dir()

    srv.stop(signal.SIGKILL)
    t0 = time.monotonic()
    wait_for(lambda: not session_processes(srv.proc.pid), 5.0, "every process of the killed server to exit")
    assert time.monotonic() - t0 < 5.0
    assert not Path(f"/proc/{child.pid}").exists() or Path(f"/proc/{child.pid}/stat").read_text().split(") ")[1][0] in "ZX"
    before = stat_snapshot(folder)

    again = fresh_server(data_dir=data)
    r = run_of(again, run["id"])
    assert r["status"] == "interrupted" and "running" in r["error"], r
    time.sleep(3.0)
    assert stat_snapshot(folder) == before  # nothing wrote into the run after the kill
    assert not run_children(again.proc.pid)
    assert again.alive()


# -- F3 to F6: a database that cannot be trusted is refused, nothing is touched ------------------


def test_f3_empty_database_beside_folders_is_refused_and_nothing_deleted(fresh_server, tmp_path, populated):
    data = copy_of(populated, tmp_path)
    (data / DB_NAME).write_bytes(b"")
    before = snapshot(data)
    code, out = refused(fresh_server, data)
    assert_refused(code, out, data / DB_NAME, "the database is empty (0 bytes) while the data directory holds "
                   "2 terrain folders, 1 run folder")
    assert snapshot(data) == before


def test_f4_missing_database_beside_folders_is_refused_and_nothing_deleted(fresh_server, tmp_path, populated):
    data = copy_of(populated, tmp_path)
    (data / DB_NAME).unlink()
    before = snapshot(data)
    code, out = refused(fresh_server, data)
    assert_refused(code, out, data / DB_NAME, "the database is missing while the data directory holds")
    assert snapshot(data) == before and not (data / DB_NAME).exists()


def test_f5_garbage_database_is_refused_and_left_as_it_is(fresh_server, tmp_path, populated):
    data = copy_of(populated, tmp_path)
    (data / DB_NAME).write_bytes(os.urandom(64 * 1024))
    before = snapshot(data)
    code, out = refused(fresh_server, data)
    assert_refused(code, out, data / DB_NAME, "not a SQLite database (file is not a database)")
    assert snapshot(data) == before


def corrupt_a_middle_page(db: Path) -> int:
    """Overwrite the header of a b-tree page in the middle of ``db``; returns its number."""
    raw = bytearray(db.read_bytes())
    page_size = int.from_bytes(raw[16:18], "big")
    page_size = 65536 if page_size == 1 else page_size
    n = len(raw) // page_size
    assert n >= 6, f"{db}: only {n} pages"
    pages = [i for i in range(2, n + 1) if raw[(i - 1) * page_size] in (0x02, 0x05, 0x0A, 0x0D)]
    page = min(pages, key=lambda i: abs(i - n // 2))
    at = (page - 1) * page_size
    raw[at:at + 8] = b"\xff" * 8  # no valid page type, cell count 65535
    db.write_bytes(bytes(raw))
    return page


def test_f6_f7_corrupted_page_is_reported_at_start_and_recover_rebuilds(fresh_server, tmp_path, populated):
    data = copy_of(populated, tmp_path)
    db = data / DB_NAME
    corrupt_a_middle_page(db)
    with closing(sqlite3.connect(db)) as c:  # the check the server runs finds it
        first = c.execute("PRAGMA quick_check").fetchone()[0]
    assert first != "ok"
    bad = db.read_bytes()
    before = snapshot(data)
    code, out = refused(fresh_server, data)
    # F6: refused, naming the file and the check's first message
    assert_refused(code, out, db, "the database failed PRAGMA quick_check: ")
    assert first in out
    assert snapshot(data) == before

    # F7: --recover moves the damaged file aside, byte for byte, and lists everything again
    srv = fresh_server("--recover", data_dir=data)
    moved = [p for p in (data / QUARANTINE_DIR).iterdir() if p.name.endswith(DB_NAME)]
    assert len(moved) == 1 and moved[0].read_bytes() == bad
    assert ids(srv, "terrains") == populated.terrains
    assert ids(srv, "missions") == populated.missions
    assert ids(srv, "runs") == populated.runs
    (rid,) = populated.runs
    r = run_of(srv, rid)
    assert r["status"] == "completed" and {"recording.npz", "summary.json"} <= set(r["files"]), r
    assert "recovery:" in srv.log() and "unusable" in srv.log()
    for rel in before:  # every file is still there (the database in quarantine)
        assert (data / rel).is_file() or rel == DB_NAME, rel
    assert srv.alive()


# -- F8: --recover over a missing database -------------------------------------------------------


def test_f8_recover_rebuilds_the_index_and_quarantines_what_it_cannot_read(fresh_server, tmp_path, populated):
    data = copy_of(populated, tmp_path)
    (data / DB_NAME).unlink()
    legacy = sorted(populated.terrains)[0]
    (data / "terrains" / legacy / META_NAME).unlink()  # a terrain from before the .meta.json copies
    junk_t = data / "terrains" / "0123456789ab"
    junk_t.mkdir()
    (junk_t / "junk.stl").write_bytes(b"solid nothing\nthis is not a mesh\n")
    junk_r = data / "runs" / "ba9876543210"
    junk_r.mkdir()
    (junk_r / "notes.txt").write_text("a run folder without its record\n")
    before = snapshot(data)

    srv = fresh_server("--recover", data_dir=data)
    assert ids(srv, "terrains") == populated.terrains
    assert ids(srv, "missions") == populated.missions
    assert ids(srv, "runs") == populated.runs
    t = srv.request("GET", f"/api/terrains/{legacy}").json()
    assert t["up"] == "ned" and t["has_sidecar"] and t["kind"] in ("wall", "pipeline"), t
    q = data / QUARANTINE_DIR
    log = (q / "quarantine.log").read_text()
    assert "terrains/0123456789ab" in log and "does not load" in log, log
    assert "runs/ba9876543210" in log and "mission spec is unknown" in log, log
    assert not junk_t.exists() and not junk_r.exists()
    qt = [p for p in q.iterdir() if p.name.endswith("terrains-0123456789ab")]
    qr = [p for p in q.iterdir() if p.name.endswith("runs-ba9876543210")]
    assert len(qt) == len(qr) == 1
    assert (qt[0] / "junk.stl").read_bytes() == b"solid nothing\nthis is not a mesh\n"
    assert (qr[0] / "notes.txt").read_text() == "a run folder without its record\n"
    # nothing lost: every file is where it was, or moved into quarantine/ with its bytes
    after = snapshot(data)
    for rel, (size, digest) in before.items():
        if rel == LOCK_NAME:  # the running server's pid
            continue
        if rel.startswith(("terrains/0123456789ab", "runs/ba9876543210")):
            rel = next(k for k in after if k.startswith(QUARANTINE_DIR) and k.endswith(Path(rel).name))
        assert after.get(rel) == (size, digest), rel
    assert "recovery: indexed again 2 terrain(s)" in srv.log()
    assert srv.alive()
    # and it stays recovered: a plain start afterwards opens the rebuilt database
    srv.stop()
    again = fresh_server(data_dir=data)
    assert ids(again, "runs") == populated.runs and ids(again, "terrains") == populated.terrains


# -- F9: cancel of a stopped child ---------------------------------------------------------------


def test_f9_cancel_kills_a_sigstopped_child_and_frees_the_slot(fresh_server, tmp_path):
    srv = fresh_server("--cancel-grace", str(CANCEL_GRACE_S), data_dir=tmp_path / "data")
    long = add_mission(srv, joystick_yaml(600.0, "long"))
    short = add_mission(srv, joystick_yaml(2.0, "short"))
    a = start_run(srv, long["id"])
    wait_run(srv, a["id"], simulating)
    b = start_run(srv, short["id"])  # waits for the only worker slot
    (child,) = run_children(srv.proc.pid)
    os.kill(child.pid, signal.SIGSTOP)
    wait_for(lambda: Path(f"/proc/{child.pid}/stat").read_text().split(") ")[1][0] == "T", 5.0, "the stop")
    time.sleep(0.5)
    assert run_of(srv, b["id"])["status"] == "queued"

    t0 = time.monotonic()
    r = post(srv, f"/api/runs/{a['id']}/cancel")
    assert r.status_code == 200, r.text
    budget = CANCEL_GRACE_S + KILL_GRACE_S + 2 * SUPERVISOR_TICK_S + 2.0
    done = wait_run(srv, a["id"], finished, budget + 5.0)
    took = time.monotonic() - t0
    assert done["status"] == "cancelled" and "killed" in done["error"], done
    assert took < budget, took
    assert child not in session_processes(srv.proc.pid)
    # the slot is free: the queued run starts and completes
    rb = wait_run(srv, b["id"], finished, 60.0)
    assert rb["status"] == "completed", rb
    assert srv.alive()


# -- F10: outputs that cannot be written ---------------------------------------------------------


def test_f10_a_run_whose_outputs_fail_to_write_ends_failed_with_the_reason(fresh_server, tmp_path, monkeypatch):
    monkeypatch.setenv("SEASNAKE_TEST_FAULT", "enospc")  # read by the run child only
    data = tmp_path / "data"
    srv = fresh_server(data_dir=data)
    m = add_mission(srv, joystick_yaml(2.0, "disk full"))
    run = start_run(srv, m["id"])
    done = wait_run(srv, run["id"], finished, 60.0)
    assert done["status"] == "failed", done
    assert "outputs: No space left on device (ENOSPC) writing recording.npz" in done["error"], done
    assert str(data) not in done["error"] and str(tmp_path) not in done["error"]
    assert done["files"] == []  # nothing half-written is offered
    assert not [p for p in (data / "runs" / run["id"]).iterdir() if p.name.endswith(".tmp")]
    assert srv.alive()


# -- F11: SIGTERM during a slow upload -----------------------------------------------------------


def test_f11_sigterm_stops_the_server_during_a_slow_chunked_upload(fresh_server, tmp_path):
    data = tmp_path / "data"
    srv = fresh_server(data_dir=data)
    terrains_before = sorted(p.name for p in (data / "terrains").iterdir())
    stop = threading.Event()
    sent = [0]
    sock = socket.create_connection(("127.0.0.1", srv.port), timeout=10)

    def chunk(b: bytes) -> bytes:
        return f"{len(b):x}\r\n".encode() + b + b"\r\n"

    def trickle():
        try:
            sock.sendall(
                f"POST /api/terrains HTTP/1.1\r\nHost: 127.0.0.1:{srv.port}\r\nOrigin: {srv.origin}\r\n"
                "Content-Type: multipart/form-data; boundary=XyZ\r\nTransfer-Encoding: chunked\r\n\r\n".encode()
                + chunk(b'--XyZ\r\nContent-Disposition: form-data; name="file"; filename="slow.stl"\r\n'
                        b"Content-Type: application/octet-stream\r\n\r\nsolid slow\n"))
            while not stop.is_set():
                sock.sendall(chunk(b"facet normal 0 0 1\n" * 8))
                sent[0] += 1
                time.sleep(0.1)
        except OSError:
            pass

    th = threading.Thread(target=trickle, daemon=True)
    th.start()
    wait_for(lambda: sent[0] >= 10, 10.0, "the upload to be streaming")
    t0 = time.monotonic()
    srv.proc.send_signal(signal.SIGTERM)
    code = srv.proc.wait(timeout=20)
    took = time.monotonic() - t0
    stop.set()
    sock.close()
    th.join(5)
    assert code == 0, srv.log()[-3000:]
    assert took < 8.0, took
    assert sent[0] > 10  # it was still streaming when the signal came
    assert sorted(p.name for p in (data / "terrains").iterdir()) == terrains_before
