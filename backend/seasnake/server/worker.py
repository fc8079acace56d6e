"""Run worker: each run simulates in its own child process, so the API and the viewer stay
responsive (the simulation loop is pure Python and would hold the GIL in a thread).

Design::

    API thread      RunWorker.submit(run_id)      queue (FIFO, in memory) --+
    API thread      RunWorker.cancel(run_id)      store.request_cancel + CancelFlag.set
    supervisor      one thread: starts queued runs (at most ``max_workers`` at a time), waits on
    thread          the children's pipes and sentinels, writes progress and results to the store
    child process   mission.execute.execute_run (the run and its files, as ``seasnake run``;
                    atomic writes into store.run_dir(id)) -> sends {"type": "result", ...};
                    polls the cancel flag; one BLAS thread (``child_threads``); never opens
                    the Store (its flock allows one Store per data directory)

Messages from a child (over a one-way ``multiprocessing.Pipe``): ``progress`` (fraction,
sim_time_s, eta_s; at most every ``PROGRESS_PERIOD_S`` of wall time) and one ``result``
(status, reason, last_good_time_s, summary, files). A child that exits without a result
(crash, kill) fails its run with the exit code. A cancelled child that does not stop within
``cancel_grace_s`` gets SIGTERM, then SIGKILL to its process group ``KILL_GRACE_S`` later (a
stopped one, SIGSTOP, at once), and its run is finished as cancelled: the slot is free again.

A child never outlives the server nor writes into a run that is gone: it runs in a process
group of its own, has a parent-death signal (Linux ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: its
parent is the fork server, which exits with the server) and a watchdog thread that exits at
once when the server's end of its pipe closes (``kill -9`` of the server included). Before it
writes its outputs, and between them, it checks that the server is there, the run folder exists
and the run is still ``running`` in the database (read-only); otherwise it writes nothing. The
parent refuses a result for a run that is no longer running (``Store.finish_run``). A run
whose outputs could not be written (disk full, ...) is ``failed`` with the reason.

Processes come from the ``forkserver`` context with the runner preloaded (a child starts in
tens of milliseconds, from a clean single-threaded server, not from the uvicorn process), or
from ``spawn`` (about 2 s of imports per run) if asked.

What a child reads: the job names the terrain by the store's own file for the run's stored
terrain id (``mission.resolve.StoreResolver`` resolved the mission's reference in the parent;
a run whose mission names anything else fails to start) and the robot by a bundled name; no
path from a mission reaches a child. Memory: a child may allocate ``memory_limit_bytes``
(``RUN_MEMORY_LIMIT_BYTES``, or ``$SEASNAKE_RUN_MEMORY_LIMIT_MB``) beyond the address space it
starts with (``limit_memory``: RLIMIT_AS); a run that needs more fails with "out of memory"
and the limit, the server and the other runs carry on.

Shutdown (``close``): queued runs stay queued, running children get the cancel flag and
``shutdown_grace_s`` to write what they have, then are terminated; their rows are left as they
are, so the next Store open marks them ``interrupted`` (partial files are kept).
"""

from __future__ import annotations

import ctypes
import errno
import logging
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import select
import signal
import sqlite3
import sys
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

from seasnake.errors import SeasnakeError
from seasnake.mission.recording import plain_json
from seasnake.mission.status import RunStatus
from seasnake.mission.store import ConflictError, NotFoundError, Store, StoreError

log = logging.getLogger("seasnake.server.worker")

PROGRESS_PERIOD_S = 0.2
"""Smallest wall-clock spacing of progress messages from a child, s."""

KILL_GRACE_S = 2.0
"""After the SIGTERM of a child that ignored its cancel, s until SIGKILL to its process group."""

EXIT_SERVER_GONE = 86
"""Exit code of a child whose server went away (its watchdog saw the pipe close)."""

TEST_FAULT_ENV = "SEASNAKE_TEST_FAULT"
"""Set only by tests, read in the run child: ``enospc`` makes every file the child writes fail
as on a full disk (``os.fsync`` raises ENOSPC), to prove that such a run ends ``failed``."""

PR_SET_PDEATHSIG = 1

PRELOAD = ["seasnake.server.child_threads", "seasnake.server.worker", "seasnake.mission.execute",
           "seasnake.mission.outputs", "seasnake.mission.exports", "seasnake.mission.plots"]
"""Modules the fork server imports once, in this order (a failed import there is ignored, the
child imports): ``child_threads`` first, so numpy loads with one BLAS thread."""

RUN_MEMORY_LIMIT_BYTES = 4 * 2**30
"""Address space a run child may allocate beyond what it starts with (the imported libraries'
mappings, about 0.8 GB of mostly untouched virtual memory), bytes: 4 GiB. Measured on the
2-core machine with every export and plot: the demo wall mapping (1664 s simulated) in a run
child peaks at 0.42 GB resident, 0.38 GB of address space past its 0.79 GB start (0.48 GB
resident through ``seasnake run``); the longest mission the bounds allow (``mission.bounds``:
two 6 h joystick segments, 12 h) through ``seasnake run`` at 2.53 GB resident, 2.89 GB virtual,
about 2.1 GB past its start; a 5039 s wall mapping at 0.65 GB resident (about 52 kB more per
simulated second than the demo: 12 h of wall mapping would need about 2.5 GB). The limit
leaves the longest legal run about twice what it needs."""

MEMORY_LIMIT_ENV = "SEASNAKE_RUN_MEMORY_LIMIT_MB"
"""When set, the default ``memory_limit_bytes`` in MiB instead (0: no limit)."""

M_ARENA_MAX = -8  # glibc mallopt parameter


def default_memory_limit() -> int | None:
    """``$SEASNAKE_RUN_MEMORY_LIMIT_MB`` MiB when set (0: None, no limit), else
    RUN_MEMORY_LIMIT_BYTES; WorkerError for a value that is not a whole number >= 0."""
    env = os.environ.get(MEMORY_LIMIT_ENV)
    if env is None or not env.strip():
        return RUN_MEMORY_LIMIT_BYTES
    if not env.strip().isdigit():
        raise WorkerError(f"${MEMORY_LIMIT_ENV} must be a whole number of MiB (0: no limit), got {env!r}")
    return int(env) * 2**20 or None


def _address_space_bytes() -> int:
    """This process's present virtual size (``/proc/self/statm``), bytes; 0 where unknown."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def limit_memory(extra_bytes: int | None) -> int | None:
    """Limit this process's address space (RLIMIT_AS, soft and hard) to its present size plus
    ``extra_bytes`` (None: no limit); returns the limit set, bytes. An allocation past it fails
    (numpy raises MemoryError) instead of growing until the host's OOM killer picks a victim.
    Also caps glibc's malloc arenas at 2 (each thread's arena reserves 64 MB of address space)."""
    if extra_bytes is None:
        return None
    import resource

    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None).mallopt(M_ARENA_MAX, 2)
        except (OSError, AttributeError):
            pass
    limit = _address_space_bytes() + int(extra_bytes)
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return limit


def _size(n: int) -> str:
    """``'4 GiB'``, ``'200 MiB'``."""
    return f"{n / 2**30:.3g} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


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
    from seasnake.mission.world import World
    from seasnake.world.sidecar import parse_sidecar
    from seasnake.world.terrain import load_terrain_file

    t = job.get("terrain")
    if t is None:  # the mission names no terrain (the parent refused any other reference)
        return World()
    terrain = load_terrain_file(
        t["path"], t["filename"], up=t["up"], scale=t["scale"], max_triangles=t["max_triangles"]
    )
    side = t["sidecar"]
    return World(terrain, None if side is None else parse_sidecar(side, t["filename"], len(terrain.mesh.faces)), t["label"])


class _RunGone(BaseException):
    """The run's outputs must not be written (the server or the run is gone); the message says
    why. A BaseException: the exporters' ``except Exception`` lets it through."""


def _pipe_closed(fd: int, timeout_ms: int = 0) -> bool:
    """The reading end of the pipe whose writing end is ``fd`` is closed (Linux: POLLERR)."""
    p = select.poll()
    p.register(fd, select.POLLERR | select.POLLHUP)
    return any(ev & (select.POLLERR | select.POLLHUP | select.POLLNVAL) for _, ev in p.poll(timeout_ms))


def _watch_server(fd: int, done: threading.Event) -> None:
    """Watchdog thread of a child: exit at once (no outputs, no cleanup) when the server's end
    of the result pipe closes, i.e. the server died."""
    while not done.is_set():
        try:
            if _pipe_closed(fd, 500) and not done.is_set():
                os._exit(EXIT_SERVER_GONE)
        except (OSError, ValueError):
            return


def _die_with_server(conn, done: threading.Event, death_signal: bool = True) -> None:
    """A process group of its own, the parent-death signal (Linux; ``death_signal``: only
    where the parent is the fork server: a spawned child's parent is the server's supervisor
    thread, whose exit at shutdown must not kill the child before its grace) and the pipe
    watchdog."""
    try:
        os.setpgid(0, 0)
    except OSError:
        pass
    if death_signal and sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if os.getppid() == 1 or _pipe_closed(conn.fileno()):  # gone before the signal was set
        os._exit(EXIT_SERVER_GONE)
    threading.Thread(target=_watch_server, args=(conn.fileno(), done), name="seasnake-run-watchdog",
                     daemon=True).start()


def _inject_test_fault() -> None:
    if os.environ.get(TEST_FAULT_ENV) == "enospc":
        def _full_disk(fd):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        os.fsync = _full_disk


def _why_not_write(job: dict, conn) -> str | None:
    """Why the child must not write the run's outputs now, or None. Reads the run's status from
    the database read-only (the Store, and its lock, stay with the server)."""
    if os.getppid() == 1 or _pipe_closed(conn.fileno()):
        return "the server stopped"
    if not Path(job["out_dir"]).is_dir():
        return "the run's folder was deleted"
    db = job.get("db_path")
    if not db:
        return None
    try:
        c = sqlite3.connect(f"{Path(db).as_uri()}?mode=ro", uri=True, timeout=5.0)
        try:
            row = c.execute("SELECT status FROM runs WHERE id = ?", (job["run_id"],)).fetchone()
        finally:
            c.close()
    except sqlite3.Error:
        return None  # cannot tell: the server refuses a late result anyway
    if row is None:
        return "the run was deleted"
    if row[0] != RunStatus.RUNNING:
        return f"the run is {row[0]}"
    return None


def child_main(job: dict, conn, cancel) -> None:
    """Entry point of a run's child process. ``job``: {run_id, spec (MissionSpec JSON),
    terrain (None or {path, filename, up, scale, max_triangles, sidecar, label}), out_dir,
    plots (bool: write the PNG plots)};
    ``conn``: the sending end of a Pipe; ``cancel``: a CancelFlag (``is_set()``)."""
    out_dir = Path(job["out_dir"])
    done = threading.Event()
    _die_with_server(conn, done, bool(job.get("death_signal", True)))
    _inject_test_fault()
    try:
        from seasnake.server.child_threads import pin_threads

        pin_threads()
        limit_memory(job.get("memory_limit_bytes"))
        from seasnake.mission.execute import execute_run
        from seasnake.mission.resolve import bundled_model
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

        def check(stage: str) -> None:
            why = _why_not_write(job, conn)
            if why is not None:
                raise _RunGone(why)

        try:
            robot = bundled_model(spec)
            world = _world_of(job, spec)
            run = execute_run(spec, world, out_dir, robot=robot, progress=progress, cancel=cancel.is_set,
                              plots=bool(job.get("plots", True)), check=check)
        except SeasnakeError as exc:  # planning (GuidanceError, MissionRunError, TerrainError)
            _send(conn, {"type": "result", "status": str(RunStatus.FAILED), "reason": f"planning: {exc}",
                         "last_good_time_s": None, "summary": None, "files": []})
            return
        except _RunGone as gone:
            _send(conn, {"type": "result", "status": str(RunStatus.FAILED), "reason": f"outputs not written: {gone}",
                         "last_good_time_s": None, "summary": None, "files": []})
            return
        _send(conn, {"type": "result", "status": str(run.status), "reason": run.reason,
                     "last_good_time_s": float(run.result.last_good_time_s), "summary": plain_json(run.summary),
                     "files": list(run.files)})
    except MemoryError:  # past limit_memory: the arrays are freed as the stack unwinds
        extra = job.get("memory_limit_bytes")
        limit = f"the {_size(extra)} a run may allocate (${MEMORY_LIMIT_ENV})" if extra else "the memory there is"
        _send(conn, {"type": "result", "status": str(RunStatus.FAILED), "reason": f"out of memory: the run needed more than {limit}",
                     "last_good_time_s": None, "summary": None, "files": []})
    except BaseException as exc:  # anything else: the run fails with the reason, never silently
        tb = traceback.format_exc(limit=6)
        _send(conn, {"type": "result", "status": str(RunStatus.FAILED), "reason": f"{type(exc).__name__}: {exc}",
                     "last_good_time_s": None, "summary": None, "files": [], "traceback": tb})
    finally:
        done.set()  # the watchdog must not take the pipe's closing for the server's death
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
    cancel: Any  # CancelFlag
    started: float
    result: dict | None = None
    cancel_at: float | None = None
    term_at: float | None = None  # SIGTERM sent (cancel not heeded)
    killed: bool = False  # SIGKILL sent
    last_progress: dict = field(default_factory=dict)


class CancelFlag:
    """A run's cancel request, shared with its child: one byte of shared memory read and written
    without a lock. (A multiprocessing Event has a lock that the child takes in ``is_set``; a
    child stopped or killed while holding it would block the server's ``set`` for good.)"""

    def __init__(self, ctx):
        self._flag = ctx.RawValue(ctypes.c_ubyte, 0)

    def set(self) -> None:
        self._flag.value = 1

    def is_set(self) -> bool:
        return bool(self._flag.value)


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


def _signal_group(process, sig: int) -> None:
    """``sig`` to the child's process group (itself and anything it started), or to the child
    alone while it has no group of its own yet; a child already gone is no error."""
    pid = process.pid
    if pid is None or not _alive(process):
        return
    try:
        if os.getpgid(pid) == pid:
            os.killpg(pid, sig)
        else:
            os.kill(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _stopped(pid: int | None) -> bool:
    """The process is stopped (SIGSTOP, or traced); Linux /proc, else False."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (OSError, TypeError):
        return False
    return stat[stat.rindex(")") + 2:][:1] in ("T", "t")


def _join(process, timeout_s: float) -> None:
    try:
        process.join(timeout=timeout_s)
    except ValueError:
        pass  # closed: it was reaped already


class RunWorker:
    """Executes queued runs of ``store`` in child processes, at most ``max_workers`` at a time
    (default 1: this leaves a core for the API and the viewer on a 2-core machine).
    ``plots``: write the PNG plots of each run (about 2-3 s of matplotlib per run).
    ``memory_limit_bytes``: address space a run child may allocate beyond what it starts with
    (``limit_memory``; "default": ``default_memory_limit()``, None: no limit).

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
        memory_limit_bytes: int | None | Literal["default"] = "default",
    ):
        if not isinstance(max_workers, int) or max_workers < 1:
            raise WorkerError(f"max_workers must be an integer >= 1, got {max_workers!r}")
        self.store = store
        self.max_workers = max_workers
        self.start_method = start_method
        self.cancel_grace_s = float(cancel_grace_s)
        self.shutdown_grace_s = float(shutdown_grace_s)
        self.plots = bool(plots)
        if memory_limit_bytes == "default":
            memory_limit_bytes = default_memory_limit()
        if memory_limit_bytes is not None and (not isinstance(memory_limit_bytes, int) or memory_limit_bytes <= 0):
            raise WorkerError(f"memory_limit_bytes must be a positive integer or None, got {memory_limit_bytes!r}")
        self.memory_limit_bytes = memory_limit_bytes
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
                _signal_group(a.process, signal.SIGTERM)
                _signal_group(a.process, signal.SIGCONT)
                _join(a.process, KILL_GRACE_S)
            if _alive(a.process):
                _signal_group(a.process, signal.SIGKILL)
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
                    elif a.cancel_at is not None:
                        self._escalate(a)
            except Exception:  # the supervisor must survive a bad message or a store hiccup
                log.exception("run supervisor")
                time.sleep(0.2)

    def _escalate(self, a: _Active) -> None:
        """A cancelled child still running: SIGTERM after ``cancel_grace_s``, SIGKILL to its
        process group ``KILL_GRACE_S`` later; a stopped child SIGKILL at once (it cannot stop
        by itself, and it holds a worker slot)."""
        now = time.monotonic()
        if a.term_at is None and now - a.cancel_at > self.cancel_grace_s:
            a.term_at = now
            if _stopped(a.process.pid):  # SIGSTOP: it cannot heed SIGTERM; it blocks the slot
                log.warning("run %s: stopped (SIGSTOP) %.1f s after cancel; killing", a.run_id, self.cancel_grace_s)
                _signal_group(a.process, signal.SIGKILL)
                a.killed = True
                return
            log.warning("run %s: no stop %.1f s after cancel; terminating", a.run_id, self.cancel_grace_s)
            _signal_group(a.process, signal.SIGTERM)
        elif a.term_at is not None and not a.killed and now - a.term_at > KILL_GRACE_S:
            log.warning("run %s: still there %.1f s after SIGTERM; killing", a.run_id, KILL_GRACE_S)
            _signal_group(a.process, signal.SIGKILL)
            a.killed = True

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
                self._finish(run_id, RunStatus.FAILED, error=f"could not start the run: {type(exc).__name__}: {exc}")

    def _job(self, run: dict) -> dict:
        from seasnake.mission.resolve import StoreResolver

        # a stored terrain id and a bundled robot, or MissionRefError (the run fails to start)
        spec = StoreResolver(self.store).check(run["spec"])
        terrain = None
        if spec.terrain is not None:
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
                "out_dir": str(self.store.run_dir(run["id"])), "plots": self.plots,
                "db_path": str(self.store.db_path), "death_signal": self.start_method == "forkserver"}

    def _launch(self, run_id: str) -> None:
        run = self.store.get_run(run_id)
        if run["status"] != RunStatus.QUEUED:
            raise ConflictError(f"run {run_id} is {run['status']}")
        job = self._job(run)
        job["memory_limit_bytes"] = self.memory_limit_bytes
        self.store.start_run(run_id)
        recv, send = self._ctx.Pipe(duplex=False)
        cancel = CancelFlag(self._ctx)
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
        # out of the active set before the run is finished in the store (a caller that sees it
        # finished sees a free slot) and before its Process object is closed (pids())
        with self._lock:
            self._active.pop(a.run_id, None)
        r = a.result
        if r is not None:
            status = RunStatus(r["status"])
            error = r["reason"]
            if status == RunStatus.COMPLETED:
                error = None
            elif not error:
                error = status
            self._finish(a.run_id, status, summary=r.get("summary"), error=error,
                         last_good_time_s=r.get("last_good_time_s"))
        elif a.cancel_at is not None:
            how = "killed" if a.killed else "terminated" if a.term_at is not None else "stopped"
            self._finish(a.run_id, RunStatus.CANCELLED,
                         error=f"cancelled (the worker process was {how}"
                               + (f" {self.cancel_grace_s:g} s after the cancel" if a.term_at is not None else "") + ")",
                         last_good_time_s=a.last_progress.get("sim_time_s"))
        else:
            code = a.process.exitcode
            hint = ""
            if code is not None and code < 0 and self.memory_limit_bytes is not None:
                hint = (f" (killed by signal {-code}; a run may allocate {_size(self.memory_limit_bytes)}, and a native "
                        "library that cannot get memory may end this way)")
            self._finish(a.run_id, RunStatus.FAILED,
                         error=f"the worker process exited with code {code} before reporting a result{hint}",
                         last_good_time_s=a.last_progress.get("sim_time_s"))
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

    def _finish(self, run_id: str, status: RunStatus, **kw) -> None:
        try:
            self.store.finish_run(run_id, status, **kw)
        except (ConflictError, NotFoundError) as exc:
            log.warning("run %s: could not finish as %s: %s", run_id, status, exc)
            return
        except StoreError as exc:  # e.g. a summary the store cannot keep: finish without it
            log.error("run %s: %s; finishing without the summary", run_id, exc)
            kw.pop("summary", None)
            if status == RunStatus.COMPLETED:
                status, kw["error"] = RunStatus.FAILED, f"the summary could not be stored: {exc}"
            self.store.finish_run(run_id, status, **kw)
        if self.on_finish is not None:
            try:
                self.on_finish(run_id)
            except Exception:
                log.exception("run %s: on_finish hook", run_id)
