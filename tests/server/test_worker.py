"""The run worker: runs simulate in child processes (never in the caller's process), report
progress, can be cancelled (keeping the partial recording), queue one at a time, fail with the
reason (planning error, crashed child), and leave interrupted runs behind when it stops."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest

from seasnake.mission.recording import Recording
from seasnake.mission.spec import parse_mission
from seasnake.mission.store import Store
from seasnake.server.worker import RunWorker, WorkerError


def joystick(duration_s: float, name: str = "joystick") -> dict:
    return {"version": 1, "name": name, "sensor_noise": False, "start": {"position_ned_m": [0.0, 0.0, 20.0]},
            "segments": [{"type": "joystick", "duration_s": duration_s,
                          "schedule": [{"t_start_s": 0.5, "t_end_s": duration_s, "surge": 1.0}]}]}


def wait_for(pred, timeout_s: float, what: str, step_s: float = 0.02):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        v = pred()
        if v:
            return v
        time.sleep(step_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def finished(store: Store, run_id: str, timeout_s: float = 60.0) -> dict:
    return wait_for(lambda: (r := store.get_run(run_id))["status"] not in ("queued", "running") and r,
                    timeout_s, f"run {run_id} to finish")


def simulating(store: Store, run_id: str, min_sim_s: float = 1.0, timeout_s: float = 60.0) -> dict:
    return wait_for(lambda: (r := store.get_run(run_id))["status"] == "running" and (r["sim_time_s"] or 0) >= min_sim_s and r,
                    timeout_s, f"run {run_id} to simulate {min_sim_s} s")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie still answers kill(0); it has exited though
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.fixture
def store(tmp_path):
    s = Store(tmp_path / "data")
    yield s
    s.close()


@pytest.fixture
def worker(store):
    w = RunWorker(store, plots=False).start()
    yield w
    w.close()


def test_a_run_completes_in_a_child_process_with_its_files(store, worker):
    m = store.add_mission(parse_mission(joystick(6.0)))
    r = store.create_run(m["id"])
    worker.submit(r["id"])
    pid = wait_for(lambda: worker.pids().get(r["id"]), 30.0, "the run's child process")
    assert pid != os.getpid()
    done = finished(store, r["id"])
    assert done["status"] == "completed", done["error"]
    assert done["progress"] == 1.0 and done["error"] is None
    assert done["summary"]["duration_s"] == pytest.approx(6.0, abs=0.25)
    files = store.run_files(r["id"])
    assert {"recording.npz", "summary.json"} <= set(files)
    rec = Recording.load_npz(store.run_file(r["id"], "recording.npz"))
    assert rec.t[-1] == pytest.approx(6.0, abs=0.25)
    # surge from 0.5 s on: the head moved north, at the depth it started
    assert rec["p_n"][-1, 0] > 0.5
    assert rec["p_n"][-1, 2] == pytest.approx(20.0, abs=0.5)
    assert worker.status()["running"] == [] and not alive(pid)


def test_cancel_stops_the_child_and_keeps_the_partial_recording(store, worker):
    m = store.add_mission(parse_mission(joystick(600.0, "long")))
    r = store.create_run(m["id"])
    worker.submit(r["id"])
    seen = simulating(store, r["id"], 1.0)
    pid = worker.pids()[r["id"]]
    worker.cancel(r["id"])
    done = finished(store, r["id"], 30.0)
    assert done["status"] == "cancelled"
    assert done["error"]
    rec = Recording.load_npz(store.run_file(r["id"], "recording.npz"))
    assert seen["sim_time_s"] - 0.5 <= rec.t[-1] < 600.0
    assert done["last_good_time_s"] == pytest.approx(rec.t[-1], abs=0.5)
    wait_for(lambda: not alive(pid), 5.0, "the cancelled child to exit")


def test_runs_queue_and_run_one_at_a_time(store, worker):
    m = store.add_mission(parse_mission(joystick(4.0)))
    a, b = store.create_run(m["id"]), store.create_run(m["id"])
    worker.submit(a["id"])
    worker.submit(b["id"])
    wait_for(lambda: store.get_run(a["id"])["status"] == "running", 30.0, "the first run to start")
    assert store.get_run(b["id"])["status"] == "queued"
    ra, rb = finished(store, a["id"]), finished(store, b["id"])
    assert ra["status"] == rb["status"] == "completed"
    assert rb["started_at"] >= ra["finished_at"]


def test_cancel_a_queued_run_never_starts_it(store, worker):
    m = store.add_mission(parse_mission(joystick(600.0, "long")))
    a, b = store.create_run(m["id"]), store.create_run(m["id"])
    worker.submit(a["id"])
    worker.submit(b["id"])
    wait_for(lambda: store.get_run(a["id"])["status"] == "running", 30.0, "the first run to start")
    assert worker.cancel(b["id"])["status"] == "cancelled"
    worker.cancel(a["id"])
    assert finished(store, a["id"], 30.0)["status"] == "cancelled"
    time.sleep(0.3)
    rb = store.get_run(b["id"])
    assert rb["status"] == "cancelled" and rb["started_at"] is None
    assert store.run_files(b["id"]) == []


def test_a_planning_error_fails_the_run_with_the_reason(store, worker):
    doc = {"version": 1, "name": "wall without terrain", "segments": [{"type": "wall_mapping"}]}
    m = store.add_mission(parse_mission(doc))
    r = store.create_run(m["id"])
    worker.submit(r["id"])
    done = finished(store, r["id"])
    assert done["status"] == "failed"
    assert "planning" in done["error"] and "terrain" in done["error"]
    assert "recording.npz" not in store.run_files(r["id"])


def test_a_crashed_child_fails_its_run_with_the_exit_code(store, worker):
    m = store.add_mission(parse_mission(joystick(600.0, "long")))
    r = store.create_run(m["id"])
    worker.submit(r["id"])
    seen = simulating(store, r["id"], 0.5)
    os.kill(worker.pids()[r["id"]], signal.SIGKILL)
    done = finished(store, r["id"], 10.0)
    assert done["status"] == "failed"
    assert f"code {-signal.SIGKILL}" in done["error"]
    assert done["last_good_time_s"] >= seen["sim_time_s"]
    # the worker goes on with the next run
    m2 = store.add_mission(parse_mission(joystick(2.0)))
    r2 = store.create_run(m2["id"])
    worker.submit(r2["id"])
    assert finished(store, r2["id"])["status"] == "completed"


def test_closing_leaves_a_running_run_interrupted_at_the_next_open(tmp_path):
    data = tmp_path / "data"
    s = Store(data)
    w = RunWorker(s, plots=False, shutdown_grace_s=1.0).start()
    m = s.add_mission(parse_mission(joystick(600.0, "long")))
    r = s.create_run(m["id"])
    w.submit(r["id"])
    simulating(s, r["id"], 0.5)
    pid = w.pids()[r["id"]]
    w.close()
    assert not alive(pid)
    assert s.get_run(r["id"])["status"] == "running"  # left as it was, not finished
    with pytest.raises(WorkerError, match="closed"):
        w.submit(r["id"])
    s.close()
    with Store(data) as s2:
        assert s2.get_run(r["id"])["status"] == "interrupted"


def test_bad_settings_are_refused(store):
    with pytest.raises(WorkerError, match="max_workers"):
        RunWorker(store, max_workers=0)
    with pytest.raises(WorkerError, match="start_method"):
        RunWorker(store, start_method="fork")
