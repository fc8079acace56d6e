"""The run worker's share of issue 11 (items 2 and 4): a run child reads no path a mission
names (the parent resolves the stored terrain and the bundled robot), and it runs under an
address-space limit (RLIMIT_AS) that a legal mission past a small limit hits as a clean
"out of memory" failure, while the worker carries on."""

from __future__ import annotations

import multiprocessing as mp
import resource
import time
from pathlib import Path

import pytest

from seasnake.mission.resolve import MissionRefError
from seasnake.mission.spec import parse_mission
from seasnake.mission.store import Store
from seasnake.server import worker as W
from seasnake.server.worker import RunWorker, WorkerError

REPO = Path(__file__).resolve().parents[2]


def joystick(duration_s: float, **changes) -> dict:
    return {"version": 1, "name": "joystick", "sensor_noise": False, "start": {"position_ned_m": [0.0, 0.0, 20.0]},
            "segments": [{"type": "joystick", "duration_s": duration_s}], **changes}


def finished(store: Store, run_id: str, timeout_s: float = 120.0) -> dict:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        r = store.get_run(run_id)
        if r["status"] not in ("queued", "running"):
            return r
        time.sleep(0.05)
    raise AssertionError(f"run {run_id} did not finish in {timeout_s} s")


@pytest.fixture
def store(tmp_path):
    s = Store(tmp_path / "data")
    yield s
    s.close()


def _child(extra: int, conn) -> None:
    import numpy as np

    limit = W.limit_memory(extra)
    got = resource.getrlimit(resource.RLIMIT_AS)
    try:
        np.ones(2 * extra // 8)  # twice what the limit leaves
        over = "allocated"
    except MemoryError:
        over = "MemoryError"
    small = float(np.ones(extra // 80).sum())  # a tenth of it still works
    conn.send((limit, got, over, small))


def test_limit_memory_sets_rlimit_as_and_an_allocation_past_it_raises_memoryerror():
    ctx = mp.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_child, args=(256 * 2**20, send))
    p.start()
    limit, got, over, small = recv.recv()
    p.join(30)
    assert got == (limit, limit) and limit > 256 * 2**20
    assert over == "MemoryError" and small == 256 * 2**20 // 80
    assert resource.getrlimit(resource.RLIMIT_AS)[0] == resource.RLIM_INFINITY  # this process untouched
    assert W.limit_memory(None) is None


def test_the_default_limit_and_its_environment_override(monkeypatch):
    monkeypatch.delenv(W.MEMORY_LIMIT_ENV, raising=False)
    assert W.default_memory_limit() == W.RUN_MEMORY_LIMIT_BYTES == 4 * 2**30
    monkeypatch.setenv(W.MEMORY_LIMIT_ENV, "300")
    assert W.default_memory_limit() == 300 * 2**20
    monkeypatch.setenv(W.MEMORY_LIMIT_ENV, "0")
    assert W.default_memory_limit() is None
    monkeypatch.setenv(W.MEMORY_LIMIT_ENV, "lots")
    with pytest.raises(WorkerError, match="SEASNAKE_RUN_MEMORY_LIMIT_MB"):
        W.default_memory_limit()


def test_bad_memory_limits_are_refused(store):
    for bad in (0, -1, 1.5, "4G"):
        with pytest.raises(WorkerError, match="memory_limit_bytes"):
            RunWorker(store, memory_limit_bytes=bad)


def test_a_run_past_the_limit_fails_out_of_memory_and_the_next_run_completes(store):
    w = RunWorker(store, plots=True, memory_limit_bytes=200 * 2**20).start()
    try:
        big = store.add_mission(parse_mission(joystick(2 * 3600.0, name="two hours")))  # 0.25 GB of rows
        rid = store.create_run(big["id"])["id"]
        w.submit(rid)
        r = finished(store, rid)
        assert r["status"] == "failed" and r["error"].startswith("out of memory"), r
        assert "200 MiB" in r["error"] and W.MEMORY_LIMIT_ENV in r["error"]
        small = store.add_mission(parse_mission(joystick(5.0, name="short")))
        rid = store.create_run(small["id"])["id"]
        w.submit(rid)
        r = finished(store, rid)
        assert r["status"] == "completed", r
        assert "recording.npz" in store.run_files(rid)
    finally:
        w.close()


def test_a_run_naming_a_path_fails_to_start_and_no_child_reads_it(store, tmp_path):
    """A mission kept before references were checked (the store refuses such a row now, so the
    test writes it as an older seasnake did) cannot start: the job is never built."""
    secret = tmp_path / "secret.ply"
    secret.write_text("not for the run")
    w = RunWorker(store, plots=False)
    for field, value in (("terrain", str(secret)), ("robot", "/etc/passwd"), ("terrain", "../../etc/passwd")):
        run = {"id": "r", "spec": parse_mission(joystick(2.0, **{field: value}))}
        with pytest.raises(MissionRefError) as e:
            w._job(run)
        assert [p for p, _, _ in e.value.problems] == [field]
        assert str(tmp_path) not in str(e.value).replace(value, "")
    # a stored terrain's name maps to its id, and the job carries the store's own file
    t = store.add_terrain((REPO / "terrain" / "pipeline.ply").read_bytes(), "pipeline.ply", name="pipeline", up="ned")
    run = store.get_run(store.create_run(store.add_mission(parse_mission(joystick(2.0)))["id"])["id"])
    job = w._job({**run, "spec": parse_mission(joystick(2.0, terrain="terrain/pipeline.ply"))})
    assert job["terrain"]["path"] == str(store.terrain_file(t["id"]))
    assert f'"terrain":"{t["id"]}"' in job["spec"]
