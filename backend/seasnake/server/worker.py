"""Run worker: each run simulates in its own child process, so the API and the viewer stay
responsive (the simulation loop is pure Python and would hold the GIL in a thread).

Design::

    API thread      RunWorker.submit(run_id)      queue (FIFO, in memory) --+
    API thread      RunWorker.cancel(run_id)      store.request_cancel + Event.set
    supervisor      one thread: starts queued runs (at most ``max_workers`` at a time), waits on
    thread          the children's pipes and sentinels, writes progress and results to the store
    child process   run_mission(spec) -> writes the run's files (atomic) into store.run_dir(id)
                    -> sends {"type": "result", ...}; polls the cancel Event; never opens the
                    Store (its flock allows one Store per data directory)

Messages from a child (over a one-way ``multiprocessing.Pipe``): ``progress`` (fraction,
sim_time_s, eta_s; at most every ``PROGRESS_PERIOD_S`` of wall time) and one ``result``
(status, reason, last_good_time_s, summary, files). A child that exits without a result
(crash, kill) fails its run with the exit code. A cancelled child that does not stop within
``cancel_grace_s`` is terminated and its run finished as cancelled.

Processes come from the ``forkserver`` context with the runner preloaded (a child starts in
tens of milliseconds, from a clean single-threaded server, not from the uvicorn process), or
from ``spawn`` (about 2 s of imports per run) if asked.

Shutdown (``close``): queued runs stay queued, running children get the cancel Event and
``shutdown_grace_s`` to write what they have, then are terminated; their rows are left as they
are, so the next Store open marks them ``interrupted`` (partial files are kept).
"""

from __future__ import annotations

import json
import logging
import multiprocessing as mp
import multiprocessing.connection as mpc
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from seasnake.errors import SeasnakeError
from seasnake.mission.recording import plain_json
from seasnake.mission.store import ConflictError, NotFoundError, Store, StoreError

log = logging.getLogger("seasnake.server.worker")

PROGRESS_PERIOD_S = 0.2
"""Smallest wall-clock spacing of progress messages from a child, s."""

REPO_DIR = Path(__file__).resolve().parents[3]

PRELOAD = ["seasnake.server.worker", "seasnake.mission.runner", "seasnake.mission.outputs",
           "seasnake.mission.exports", "seasnake.mission.plots"]
"""Modules the fork server imports once (a failed import there is ignored, the child imports)."""


class WorkerError(SeasnakeError, RuntimeError):
    """The run worker refused an operation (closed, bad settings)."""


# --------------------------------------------------------------------------------------------
# the child process


def _send(conn, msg: dict) -> None:
    try:
        conn.send(msg)
    except (BrokenPipeError, EOFError, OSError):
        pass  # the parent is gone; nothing to tell


def _world_of(job: dict, spec):
    from seasnake.mission.runner import World, resolve_terrain
    from seasnake.world.terrain import load_terrain_file

    t = job.get("terrain")
    if t is None:  # no terrain, or a mission naming a mesh file
        return resolve_terrain(spec, REPO_DIR)
    terrain = load_terrain_file(
        t["path"], t["filename"], up=t["up"], scale=t["scale"], max_triangles=t["max_triangles"]
    )
    return World(terrain, t["sidecar"], t["label"])


def _write_outputs(result, out_dir: Path, robot, world, spec, plots: bool) -> tuple[list[str], str | None]:
    """The run's files. ``mission.outputs.write_run_outputs`` when it exists (recording.npz,
    summary.json, csv, mcap, plots); recording.npz and summary.json are always there (written
    here if the full set failed). Returns (file names, error of the full set or None)."""
    from seasnake.mission.recording import write_atomic

    err = None
    try:
        from seasnake.mission.outputs import write_run_outputs
    except ImportError:
        write_run_outputs = None
    if write_run_outputs is not None:
        try:
            mesh = world.terrain.mesh if world.terrain is not None else None
            write_run_outputs(result, out_dir, robot=robot, terrain_mesh=mesh, spec=spec, plots=plots)
        except Exception as exc:  # keep the recording even if an export or a plot fails
            err = f"outputs: {type(exc).__name__}: {exc}"
    if not (out_dir / "recording.npz").is_file():
        result.recording.save_npz(out_dir / "recording.npz")
    if not (out_dir / "summary.json").is_file():
        summary = {**result.summary, "status": result.status, "reason": result.reason}
        write_atomic(out_dir / "summary.json", json.dumps(plain_json(summary), indent=1).encode())
    names = sorted(p.name for p in out_dir.iterdir() if p.is_file() and not p.name.startswith("."))
    return names, err


def child_main(job: dict, conn, cancel) -> None:
    """Entry point of a run's child process. ``job``: {run_id, spec (MissionSpec JSON),
    terrain (None or {path, filename, up, scale, max_triangles, sidecar, label}), out_dir,
    plots (bool: write the PNG plots)};
    ``conn``: the sending end of a Pipe; ``cancel``: a multiprocessing Event."""
    out_dir = Path(job["out_dir"])
    try:
        from seasnake.mission.runner import load_robot_for, run_mission
        from seasnake.mission.spec import MissionSpec

        spec = MissionSpec.model_validate_json(job["spec"])
        last = [0.0]

        def progress(p) -> None:
            now = time.monotonic()
            if now - last[0] >= PROGRESS_PERIOD_S or p.fraction >= 1.0:
                last[0] = now
                _send(conn, {"type": "progress", "fraction": float(p.fraction), "sim_time_s": float(p.sim_time_s),
                             "eta_s": None if p.eta_s is None else float(p.eta_s),
                             "segment": int(p.segment), "n_segments": int(p.n_segments)})

        try:
            robot = load_robot_for(spec, REPO_DIR)
            world = _world_of(job, spec)
            result = run_mission(spec, world=world, base_dir=REPO_DIR, robot=robot, progress=progress,
                                 cancel=cancel.is_set)
        except SeasnakeError as exc:  # planning (GuidanceError, MissionRunError, TerrainError)
            _send(conn, {"type": "result", "status": "failed", "reason": f"planning: {exc}",
                         "last_good_time_s": None, "summary": None, "files": []})
            return
        files, out_err = _write_outputs(result, out_dir, robot, world, spec, bool(job.get("plots", True)))
        summary = dict(result.summary)
        if out_err is not None:
            summary["outputs_error"] = out_err
        reason = result.reason
        if result.status == "cancelled" and not reason:
            reason = "cancelled"
        _send(conn, {"type": "result", "status": result.status, "reason": reason,
                     "last_good_time_s": float(result.last_good_time_s), "summary": plain_json(summary),
                     "files": files})
    except BaseException as exc:  # anything else: the run fails with the reason, never silently
        tb = traceback.format_exc(limit=6)
        _send(conn, {"type": "result", "status": "failed", "reason": f"{type(exc).__name__}: {exc}",
                     "last_good_time_s": None, "summary": None, "files": [], "traceback": tb})
    finally:
        try:
            conn.close()
        except OSError:
            pass


# --------------------------------------------------------------------------------------------
# the parent


@dataclass(eq=False)
class _Active:
    run_id: str
    process: Any  # multiprocessing Process
    conn: Any  # receiving end
    cancel: Any  # Event
    started: float
    result: dict | None = None
    cancel_at: float | None = None
    last_progress: dict = field(default_factory=dict)


def _context(start_method: str):
    if start_method not in ("forkserver", "spawn"):
        raise WorkerError(f"start_method must be 'forkserver' or 'spawn', got {start_method!r}")
    ctx = mp.get_context(start_method)
    if start_method == "forkserver":
        # imported once in the fork server; every child forks from it with the runner loaded
        ctx.set_forkserver_preload(PRELOAD)
    return ctx


def _alive(process) -> bool:
    """is_alive() of a child that may already be closed (a closed one is not alive)."""
    try:
        return process.is_alive()
    except ValueError:
        return False


def _join(process, timeout_s: float) -> None:
    try:
        process.join(timeout=timeout_s)
    except ValueError:
        pass  # closed: it was reaped already


class RunWorker:
    """Executes queued runs of ``store`` in child processes, at most ``max_workers`` at a time
    (default 1: this leaves a core for the API and the viewer on a 2-core machine).
    ``plots``: write the PNG plots of each run (about 2-3 s of matplotlib per run).

    ``start()`` launches the supervisor thread; ``submit(run_id)`` queues a run the store created;
    ``cancel(run_id)`` cancels a queued or running run; ``close()`` stops (see the module doc).
    """

    def __init__(
        self,
        store: Store,
        *,
        max_workers: int = 1,
        start_method: str = "forkserver",
        cancel_grace_s: float = 10.0,
        shutdown_grace_s: float = 2.0,
        plots: bool = True,
    ):
        if not isinstance(max_workers, int) or max_workers < 1:
            raise WorkerError(f"max_workers must be an integer >= 1, got {max_workers!r}")
        self.store = store
        self.max_workers = max_workers
        self.start_method = start_method
        self.cancel_grace_s = float(cancel_grace_s)
        self.shutdown_grace_s = float(shutdown_grace_s)
        self.plots = bool(plots)
        self._ctx = _context(start_method)
        self._queue: deque[str] = deque()
        self._active: dict[str, _Active] = {}
        self._lock = threading.Lock()
        self._wake_r, self._wake_w = mp.Pipe(duplex=False)
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        self.on_finish: Callable[[str], None] | None = None
        """Called (supervisor thread) with the run id after a run was finished in the store."""

    # -- public --------------------------------------------------------------------------------

    def start(self) -> "RunWorker":
        if self._thread is not None:
            return self
        self._thread = threading.Thread(target=self._loop, name="seasnake-run-supervisor", daemon=True)
        self._thread.start()
        return self

    def submit(self, run_id: str) -> None:
        """Queue a run (status ``queued`` in the store)."""
        with self._lock:
            if self._closed:
                raise WorkerError("the run worker is closed; no new runs")
            self._queue.append(run_id)
        self._wake()

    def cancel(self, run_id: str) -> dict:
        """Cancel a run: a queued one is cancelled at once, a running one is asked to stop (its
        child finishes it as cancelled, keeping the partial recording). Returns the run row."""
        row = self.store.request_cancel(run_id)
        with self._lock:
            a = self._active.get(run_id)
            if a is not None:
                a.cancel.set()
                a.cancel_at = a.cancel_at or time.monotonic()
            try:
                self._queue.remove(run_id)
            except ValueError:
                pass
        self._wake()
        return row

    def status(self) -> dict:
        """{'queued': [run ids], 'running': [run ids], 'max_workers': n, 'start_method': str}."""
        with self._lock:
            return {"queued": list(self._queue), "running": list(self._active),
                    "max_workers": self.max_workers, "start_method": self.start_method}

    def pids(self) -> dict[str, int]:
        """Child process id per running run (tests, diagnostics)."""
        with self._lock:
            return {rid: a.process.pid for rid, a in self._active.items() if a.process.pid is not None}

    def close(self) -> None:
        """Stop the supervisor; running children get ``shutdown_grace_s`` to stop, then are
        terminated. Their runs stay running/queued in the store (interrupted at the next open)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stopping.set()
        self._wake()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        # read the children only now: the supervisor may have reaped (and closed) some of them
        # while it was stopping, and a closed Process object cannot be joined
        with self._lock:
            active = list(self._active.values())
        for a in active:
            a.cancel.set()
        deadline = time.monotonic() + self.shutdown_grace_s
        for a in active:
            _join(a.process, max(0.0, deadline - time.monotonic()))
        for a in active:
            if _alive(a.process):
                a.process.terminate()
                _join(a.process, 2.0)
            if _alive(a.process):
                a.process.kill()
                _join(a.process, 2.0)
            self._release(a)
        with self._lock:
            self._active.clear()
        for c in (self._wake_r, self._wake_w):
            c.close()

    # -- supervisor ----------------------------------------------------------------------------

    def _wake(self) -> None:
        with self._lock:
            if not self._closed or self._stopping.is_set():
                try:
                    self._wake_w.send_bytes(b"")
                except OSError:
                    pass

    def _warm_up(self) -> None:
        """Start the fork server now (it imports the runner, ~2 s), not at the first run."""
        if self.start_method == "forkserver":
            try:
                from multiprocessing import forkserver

                forkserver.ensure_running()
            except Exception:
                log.exception("starting the fork server (the first run will try again)")

    def _loop(self) -> None:
        self._warm_up()
        while not self._stopping.is_set():
            try:
                self._start_queued()
                with self._lock:
                    active = list(self._active.values())
                waitables = [self._wake_r] + [a.conn for a in active] + [a.process.sentinel for a in active]
                ready = mpc.wait(waitables, timeout=0.5)
                if self._stopping.is_set():
                    return
                if self._wake_r in ready:
                    while self._wake_r.poll():
                        self._wake_r.recv_bytes()
                for a in active:
                    self._drain(a)
                    if not a.process.is_alive():
                        self._reap(a)
                    elif a.cancel_at is not None and time.monotonic() - a.cancel_at > self.cancel_grace_s:
                        log.warning("run %s: no stop %.0f s after cancel; terminating", a.run_id, self.cancel_grace_s)
                        a.process.terminate()
            except Exception:  # the supervisor must survive a bad message or a store hiccup
                log.exception("run supervisor")
                time.sleep(0.2)

    def _start_queued(self) -> None:
        while True:
            with self._lock:
                if self._closed or len(self._active) >= self.max_workers or not self._queue:
                    return
                run_id = self._queue.popleft()
            try:
                self._launch(run_id)
            except (NotFoundError, ConflictError):
                continue  # deleted or cancelled while queued
            except Exception as exc:
                log.exception("run %s: could not start", run_id)
                self._finish(run_id, "failed", error=f"could not start the run: {type(exc).__name__}: {exc}")

    def _job(self, run: dict) -> dict:
        spec = run["spec"]
        terrain = None
        if spec.terrain is not None and self.store.has_terrain(spec.terrain):
            t = self.store.get_terrain(spec.terrain)
            s = t["stats"]
            terrain = {
                "path": str(self.store.terrain_file(t["id"])),
                "filename": t["filename"],
                "up": t["up"],
                "scale": t["scale"],
                "max_triangles": max(5_000_000, s["triangles"] + s["removed_degenerate"] + s["removed_duplicate"]),
                "sidecar": self.store.terrain_sidecar(t["id"]),
                "label": t["name"],
            }
        return {"run_id": run["id"], "spec": spec.model_dump_json(), "terrain": terrain,
                "out_dir": str(self.store.run_dir(run["id"])), "plots": self.plots}

    def _launch(self, run_id: str) -> None:
        run = self.store.get_run(run_id)
        if run["status"] != "queued":
            raise ConflictError(f"run {run_id} is {run['status']}")
        job = self._job(run)
        self.store.start_run(run_id)
        recv, send = self._ctx.Pipe(duplex=False)
        cancel = self._ctx.Event()
        p = self._ctx.Process(target=child_main, args=(job, send, cancel), name=f"seasnake-run-{run_id}", daemon=True)
        try:
            p.start()
        except BaseException:
            recv.close()
            send.close()
            raise
        send.close()  # the child holds the only sending end: EOF once it exits
        a = _Active(run_id, p, recv, cancel, time.monotonic())
        if run["cancel_requested"]:
            cancel.set()
            a.cancel_at = time.monotonic()
        with self._lock:
            self._active[run_id] = a
        log.info("run %s: started in process %s", run_id, p.pid)

    def _drain(self, a: _Active) -> None:
        try:
            while a.conn.poll():
                msg = a.conn.recv()
                self._handle(a, msg)
        except (EOFError, OSError):
            pass

    def _handle(self, a: _Active, msg: dict) -> None:
        kind = msg.get("type")
        if kind == "progress":
            a.last_progress = msg
            try:
                frac = min(max(float(msg["fraction"]), 0.0), 1.0)
                stop = self.store.update_progress(a.run_id, frac, max(0.0, msg["sim_time_s"]), msg["eta_s"])
            except (ConflictError, NotFoundError, StoreError):
                return
            if stop and not a.cancel.is_set():
                a.cancel.set()
                a.cancel_at = time.monotonic()
        elif kind == "result":
            a.result = msg
            if msg.get("traceback"):
                log.error("run %s failed in the worker:\n%s", a.run_id, msg["traceback"])

    def _reap(self, a: _Active) -> None:
        a.process.join(timeout=1.0)
        self._drain(a)
        r = a.result
        if r is not None:
            status = r["status"]
            error = r["reason"]
            if status == "completed":
                error = None
            elif not error:
                error = status
            self._finish(a.run_id, status, summary=r.get("summary"), error=error,
                         last_good_time_s=r.get("last_good_time_s"))
        elif a.cancel_at is not None:
            self._finish(a.run_id, "cancelled", error="cancelled (the worker process was stopped)",
                         last_good_time_s=a.last_progress.get("sim_time_s"))
        else:
            code = a.process.exitcode
            self._finish(a.run_id, "failed",
                         error=f"the worker process exited with code {code} before reporting a result",
                         last_good_time_s=a.last_progress.get("sim_time_s"))
        with self._lock:  # out of the active set before its Process object is closed (pids())
            self._active.pop(a.run_id, None)
        self._release(a)

    def _release(self, a: _Active) -> None:
        try:
            a.conn.close()
        except OSError:
            pass
        try:
            a.process.close()
        except ValueError:
            pass  # still running (close after terminate failed); leave it to the OS

    def _finish(self, run_id: str, status: str, **kw) -> None:
        try:
            self.store.finish_run(run_id, status, **kw)
        except (ConflictError, NotFoundError) as exc:
            log.warning("run %s: could not finish as %s: %s", run_id, status, exc)
            return
        except StoreError as exc:  # e.g. a summary the store cannot keep: finish without it
            log.error("run %s: %s; finishing without the summary", run_id, exc)
            kw.pop("summary", None)
            if status == "completed":
                status, kw["error"] = "failed", f"the summary could not be stored: {exc}"
            self.store.finish_run(run_id, status, **kw)
        if self.on_finish is not None:
            try:
                self.on_finish(run_id)
            except Exception:
                log.exception("run %s: on_finish hook", run_id)
