"""``seasnake serve``: the dashboard and API (uvicorn) and the 3D viewer (viser) in one process.

Binds loopback (127.0.0.1) unless told otherwise; any other ``--host`` prints a warning on
stderr that the API has no authentication. The banner names the addresses actually bound.
Requests are checked by ``origins.OriginPolicy`` (Host and Origin, ``--allow-origin``).

Both ports are checked before anything starts: the API socket is bound here and handed to
uvicorn (no window for another program to take it), the viewer port is test-bound and
released just before viser binds it. A port that is taken fails at once with a ServeError
naming it.

Data directory: ``--data-dir``, else ``$SEASNAKE_DATA_DIR``, else ``$XDG_DATA_HOME/seasnake``,
else ``~/.local/share/seasnake``.
"""

from __future__ import annotations

import errno
import os
import signal
import socket
import sys
import threading
from pathlib import Path
from typing import Sequence

from seasnake.errors import SeasnakeError
from seasnake.server.origins import WILDCARD_HOSTS, OriginPolicy, OriginValueError, is_loopback, normalize_origin



GRACEFUL_SHUTDOWN_S = 3.0
"""On SIGTERM/Ctrl-C, s that open requests (a slow upload streaming in) get before they are cut."""
CANCEL_GRACE_S = 10.0
"""Default of ``--cancel-grace``: s a cancelled run gets to write its partial outputs and stop."""


class ServeError(SeasnakeError, RuntimeError):
    """The server cannot start (a port in use, the data directory locked); the message says
    which and what to do."""


def default_data_dir() -> Path:
    """``$SEASNAKE_DATA_DIR``, else ``$XDG_DATA_HOME/seasnake``, else ``~/.local/share/seasnake``."""
    env = os.environ.get("SEASNAKE_DATA_DIR")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_DATA_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".local" / "share"
    return base / "seasnake"


def _family(host: str) -> socket.AddressFamily:
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def bind_socket(host: str, port: int, what: str, option: str) -> socket.socket:
    """A listening-ready TCP socket bound to (host, port); ServeError if the port is taken.
    SO_REUSEADDR as uvicorn and viser set it: a port in TIME_WAIT is free, a listening one is not."""
    if not isinstance(port, int) or not 0 <= port <= 65535:
        raise ServeError(f"{option} must be a port number 0-65535, got {port!r}")
    # IPPROTO_TCP named: asyncio sets TCP_NODELAY only on sockets that say so; without it Nagle
    # holds a keep-alive response's body behind its headers for the client's delayed ACK (40 ms)
    sock = socket.socket(_family(host), socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except socket.gaierror as exc:  # before OSError: it is one
        sock.close()
        raise ServeError(f"{what}: unknown host {host!r} ({exc}); check --host") from None
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise ServeError(
                f"{what} port {port} on {host} is already in use (another seasnake serve?); "
                f"stop that program or choose another port with {option}"
            ) from None
        if exc.errno == errno.EADDRNOTAVAIL:
            raise ServeError(f"{what}: cannot bind address {host!r} ({exc.strerror}); check --host") from None
        if exc.errno == errno.EACCES:
            raise ServeError(f"{what} port {port} on {host}: permission denied (ports < 1024 need root); use {option}") from None
        raise ServeError(f"{what} port {port} on {host}: cannot bind: {exc}") from None
    return sock


def _url(host: str, port: int) -> str:
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else host
    if ":" in shown:
        shown = f"[{shown}]"
    return f"http://{shown}:{port}/"


def banner(address: str, port: int, viewer_port: int | None, data: Path) -> str:
    """The start-up line: the address actually bound (``address``, from the socket) and, for a
    wildcard, where a browser can reach it."""
    viewer = f", 3D viewer {_url(address, viewer_port)}" if viewer_port is not None else ""
    if address not in WILDCARD_HOSTS:
        return f"seasnake: dashboard {_url(address, port)} (API docs {_url(address, port)}docs{viewer}); data in {data}"
    family = "IPv6" if ":" in address else "IPv4"
    bound = f"{'[::]' if ':' in address else address}:{port}"
    vbound = f", 3D viewer {'[::]' if ':' in address else address}:{viewer_port}" if viewer_port is not None else ""
    return (f"seasnake: listening on every {family} interface: dashboard and API {bound}{vbound}; open "
            f"{_url('127.0.0.1', port)} on this machine, http://{socket.gethostname()}:{port}/ or this machine's "
            f"address from others (API docs {_url('127.0.0.1', port)}docs); data in {data}")


def exposure_warning(host: str, address: str, port: int, viewer_port: int | None) -> str | None:
    """The stderr warning for a non-loopback bind (None on loopback)."""
    if is_loopback(address):
        return None
    ports = f"ports {port} and {viewer_port}" if viewer_port is not None else f"port {port}"
    where = "every interface" if address in WILDCARD_HOSTS else address
    return (f"seasnake serve: WARNING: --host {host} listens on {where}, not only on this machine. The API and the "
            f"3D viewer have no authentication: anyone who can reach {ports} can read, create, run and delete "
            "missions, terrains and runs. Use --host 127.0.0.1 unless every machine on this network is trusted.")


class _Stopped(Exception):
    """SIGTERM after uvicorn's clean shutdown."""


def _raise_stopped(signum, frame):
    raise _Stopped()


def serve(
    host: str = "127.0.0.1",
    port: int = 8000,
    viewer_port: int | None = 8080,
    data_dir: str | Path | None = None,
    *,
    max_workers: int = 1,
    log_level: str = "info",
    allow_origins: Sequence[str] = (),
    recover: bool = False,
    cancel_grace_s: float = CANCEL_GRACE_S,
) -> None:
    """Run the server until interrupted (Ctrl-C / SIGTERM: runs in progress are stopped and show
    as interrupted at the next start). viewer_port None: no 3D viewer. data_dir None:
    :func:`default_data_dir`. allow_origins: origins besides the server's own whose pages may
    use the API and the viewer (``--allow-origin``). Raises ServeError (port taken, data
    directory in use, a bad origin) before serving anything.

    The data directory's database is checked first (``store.check_database``): missing or
    empty beside existing terrain/run folders, not a database, or failing ``PRAGMA
    quick_check``, it is a ServeError naming the file, with nothing changed. recover: rebuild
    the index from the files on disk instead (``--recover``, ``mission.recovery``).
    cancel_grace_s: how long a cancelled run may take to stop before it is killed. SIGTERM
    waits at most ``GRACEFUL_SHUTDOWN_S`` for open requests (a slow upload) before closing them."""
    import uvicorn

    from seasnake.server.app import create_app

    data = Path(data_dir).expanduser() if data_dir is not None else default_data_dir()
    try:
        allow_origins = tuple(normalize_origin(o) for o in allow_origins)
    except OriginValueError as exc:
        raise ServeError(str(exc)) from None
    if not recover:
        from seasnake.mission.store import UnusableDatabaseError, check_database

        try:
            check_database(data)
        except UnusableDatabaseError as exc:
            raise ServeError(str(exc)) from None
    if viewer_port is not None and viewer_port == port and port != 0:
        raise ServeError(f"--port and --viewer-port are both {port}; they need two different ports")
    sock = bind_socket(host, port, "API", "--port")
    try:
        if viewer_port is not None:
            probe = bind_socket(host, viewer_port, "viewer", "--viewer-port")
            viewer_port = probe.getsockname()[1]  # port 0: the free port the system gave
            probe.close()
        address, port = sock.getsockname()[:2]
        policy = OriginPolicy(host, port, viewer_port, allow_origins, bound_address=address)
        app = create_app(data, viewer_port=viewer_port, viewer_host=host, max_workers=max_workers,
                         origin_policy=policy, recover=recover, cancel_grace_s=cancel_grace_s)
        config = uvicorn.Config(app, host=host, port=port, log_level=log_level, lifespan="on",
                                timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S)
        server = uvicorn.Server(config)
        warning = exposure_warning(host, address, port, viewer_port)
        if warning is not None:
            print(warning, file=sys.stderr, flush=True)
        print(banner(address, port, viewer_port, data), flush=True)
        # uvicorn shuts down cleanly on SIGINT/SIGTERM, then re-raises the signal to the handler
        # that was installed before it: make SIGTERM end like Ctrl-C (exit 0), not kill us
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGTERM, _raise_stopped) if main else None
        try:
            server.run(sockets=[sock])
        except (KeyboardInterrupt, _Stopped):
            pass  # a clean shutdown asked by Ctrl-C or SIGTERM
        except SystemExit as exc:  # uvicorn exits this way when the lifespan fails
            err = app.state.startup_error
            if err is not None:
                raise ServeError(f"seasnake serve could not start: {err}") from err
            raise ServeError(f"seasnake serve stopped: uvicorn exited with code {exc.code}") from None
        finally:
            if main:
                signal.signal(signal.SIGTERM, previous)
    finally:
        sock.close()
    err = app.state.startup_error
    if err is not None:
        raise ServeError(f"seasnake serve could not start: {err}") from err
