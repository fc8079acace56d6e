"""The real server for the reliability suite (issue 11): ``seasnake serve`` as a subprocess on
free loopback ports with a temporary data directory, spoken to over HTTP with httpx. Every
server started here is stopped by the fixture that started it (SIGTERM, then SIGKILL)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

START_TIMEOUT_S = 90.0
STOP_TIMEOUT_S = 20.0
PORT_TRIES = 3


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class LiveServer:
    """A running ``seasnake serve``: its addresses, process, data directory and log."""

    port: int
    viewer_port: int | None
    data_dir: Path
    log_path: Path
    proc: subprocess.Popen
    args: tuple[str, ...] = ()
    client: httpx.Client = field(init=False)

    def __post_init__(self):
        self.client = httpx.Client(base_url=self.base, timeout=30.0)

    @property
    def base(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def origin(self) -> str:
        """The dashboard's own origin (what a browser on the dashboard sends)."""
        return self.base

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def alive(self) -> bool:
        """The process runs and /api/health answers 200."""
        if self.proc.poll() is not None:
            return False
        try:
            return self.client.get("/api/health", timeout=10.0).status_code == 200
        except httpx.HTTPError:
            return False

    def request(self, method: str, path: str, **kw) -> httpx.Response:
        return self.client.request(method, path, **kw)

    def stop(self, sig: int = signal.SIGTERM) -> int | None:
        """Stop with ``sig`` (SIGTERM: a clean shutdown; SIGKILL: a crash); the exit code,
        None when it had to be killed after STOP_TIMEOUT_S."""
        self.client.close()
        p = self.proc
        if p.poll() is not None:
            return p.returncode
        p.send_signal(sig)
        try:
            return p.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)
            return None


def launch(data_dir: Path, log_path: Path, *extra: str, wait: bool = True) -> LiveServer:
    """Start ``seasnake serve`` (API and viewer) on free loopback ports over ``data_dir``
    (retried on new ports if one was taken between the pick and the bind), in a session of
    its own so that its run children can be found. ``wait``: until /api/health answers; a
    server that exits instead raises AssertionError with its log."""
    for attempt in range(PORT_TRIES):
        port = free_port()
        viewer_port = free_port()
        while viewer_port == port:
            viewer_port = free_port()
        cmd = [sys.executable, "-m", "seasnake.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
               "--viewer-port", str(viewer_port), "--data-dir", str(data_dir), *extra]
        log = open(log_path, "ab")
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"}, start_new_session=True)
        log.close()
        srv = LiveServer(port, viewer_port, data_dir, log_path, proc, tuple(extra))
        if not wait:
            return srv
        t0 = time.monotonic()
        while True:
            if proc.poll() is not None:
                if "already in use" in srv.log() and attempt < PORT_TRIES - 1:
                    break  # try other ports
                raise AssertionError(f"seasnake serve exited with code {proc.returncode}:\n{srv.log()[-4000:]}")
            if time.monotonic() - t0 > START_TIMEOUT_S:
                srv.stop(signal.SIGKILL)
                raise AssertionError(f"no /api/health at {srv.base} after {START_TIMEOUT_S} s:\n{srv.log()[-4000:]}")
            try:
                if srv.client.get("/api/health", timeout=2.0).status_code == 200:
                    return srv
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
    raise AssertionError("could not start seasnake serve on free ports")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """One server per test module, over a fresh data directory (seeded on first start)."""
    tmp = tmp_path_factory.mktemp("serve")
    srv = launch(tmp / "data", tmp / "serve.log")
    yield srv
    srv.stop()
    kill_group(srv)


@pytest.fixture
def fresh_server(tmp_path):
    """A server of its own for a test that breaks or restarts it; ``fresh_server()`` starts
    it (extra CLI args allowed), and every one started is stopped at the end."""
    started: list[LiveServer] = []

    def start(*extra: str, data_dir: Path | None = None, wait: bool = True) -> LiveServer:
        srv = launch(data_dir or tmp_path / "data", tmp_path / "serve.log", *extra, wait=wait)
        started.append(srv)
        return srv

    yield start
    for srv in started:
        srv.stop()
        kill_group(srv)


def kill_group(srv: LiveServer) -> None:
    """SIGKILL whatever is left of the server's process group (its session: run children)."""
    try:
        os.killpg(srv.proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
