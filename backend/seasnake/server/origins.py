"""Who may talk to ``seasnake serve`` (issue 11): only requests addressed to this server
(``Host``: the DNS-rebinding guard) and, from a browser, only pages of this server's own
origins (``Origin``, else ``Sec-Fetch-Site``) plus the ``--allow-origin`` values. The API has
no authentication; these checks keep the web pages a user visits from driving it.

The rules (:meth:`OriginPolicy.check`; the API's :class:`OriginGuard` and the viewer's
websocket handshake in ``viewer.py`` apply them):

- ``Host`` not one of the bound names with the listener's port: **421** Misdirected Request.
- ``Origin`` present and not ours: **403**, whatever the method (a cross-origin read as well
  as a write; ``Origin: null`` too).
- no ``Origin``, ``Sec-Fetch-Site: cross-site`` (or ``same-site`` on a state-changing
  method): **403** on ``/api`` and on every state-changing request; a cross-site navigation
  to the dashboard's pages stays allowed.
- neither header (curl, the CLI, scripts, tests' clients): allowed.

Own names: ``127.0.0.1``, ``localhost``, ``[::1]`` and the ``--host`` value; for a wildcard
``--host`` (``0.0.0.0``, ``::``) also this machine's host name (and ``NAME.local``) and any IP
address of its own interfaces. Own origins: ``http://NAME:PORT`` for those names and the API
and viewer ports. An ``--allow-origin`` value is also accepted as a ``Host`` (a reverse proxy
that forwards its own name).
"""

from __future__ import annotations

import dataclasses
import functools
import ipaddress
import logging
import socket
from dataclasses import dataclass
from typing import Callable
from urllib.parse import urlsplit

log = logging.getLogger("seasnake.server")

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
WILDCARD_HOSTS = ("", "0.0.0.0", "::")
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_DEFAULT_PORT = {"http": 80, "https": 443}


class OriginValueError(ValueError):
    """An ``--allow-origin`` value that is not ``scheme://host[:port]``."""


@dataclass(frozen=True)
class Refusal:
    """Why a request is refused: HTTP status, the header at fault, its value, the message."""

    status: int
    header: str
    value: str | None
    message: str


def parse_origin(value: str) -> tuple[str, str, int] | None:
    """(scheme, host, port) of a serialized origin ``http(s)://host[:port]`` (host lower
    case, IPv6 without brackets, the default port filled in); None for anything else
    (``null``, a path, user info)."""
    try:
        u = urlsplit(value.strip())
        port = u.port
    except ValueError:
        return None
    if u.scheme not in _DEFAULT_PORT or not u.hostname or u.path not in ("", "/") or u.query or u.fragment \
            or "@" in u.netloc:
        return None
    return u.scheme, u.hostname.lower(), port or _DEFAULT_PORT[u.scheme]


def parse_host(value: str) -> tuple[str, int | None] | None:
    """(name, port or None) of a ``Host`` header (``name[:port]``, ``[v6][:port]``); None
    when it is not one."""
    if not value or any(c in value for c in "@/?#\\ "):
        return None
    try:
        u = urlsplit("//" + value)
        port = u.port
    except ValueError:
        return None
    return (u.hostname.lower(), port) if u.hostname else None


def netloc(name: str, port: int) -> str:
    """``name:port`` with IPv6 addresses in brackets."""
    return f"[{name}]:{port}" if ":" in name else f"{name}:{port}"


@functools.lru_cache(maxsize=256)
def is_local_address(name: str) -> bool:
    """Whether ``name`` is an IP address of one of this machine's interfaces (a socket can
    bind it); host names are not resolved (resolving them is what DNS rebinding abuses)."""
    try:
        ip = ipaddress.ip_address(name)
    except ValueError:
        return False
    if ip.is_unspecified or ip.is_multicast:
        return False
    with socket.socket(socket.AF_INET6 if ip.version == 6 else socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((str(ip), 0))
        except OSError:
            return False
    return True


def is_loopback(host: str) -> bool:
    """Whether binding ``host`` keeps the server on this machine (127.0.0.0/8, ::1, localhost)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def normalize_origin(value: str) -> str:
    """``--allow-origin`` value as browsers send it (``https://lab.example``); raises
    OriginValueError for anything that is not ``http(s)://host[:port]``."""
    o = parse_origin(value)
    if o is None or value.strip() in ("*", "null"):
        raise OriginValueError(f"--allow-origin {value!r}: expected an origin like https://lab.example or http://host:8000 "
                               "(scheme, host and optional port; no path, no wildcard)")
    scheme, host, port = o
    shown = f"[{host}]" if ":" in host else host
    return f"{scheme}://{shown}" + ("" if port == _DEFAULT_PORT[scheme] else f":{port}")


@dataclass(frozen=True)
class OriginPolicy:
    """The names, ports and extra origins of one ``seasnake serve``.

    bind_host: the ``--host`` value; api_port, viewer_port: the bound ports (viewer None: no
    viewer); allow_origins: ``--allow-origin`` values (any form :func:`normalize_origin` takes);
    bound_address: the address the socket got (``--host`` a name: what it resolved to).
    """

    bind_host: str
    api_port: int
    viewer_port: int | None = None
    allow_origins: tuple[str, ...] = ()
    bound_address: str | None = None
    names: frozenset[str] = dataclasses.field(init=False)
    extra: frozenset[tuple[str, str, int]] = dataclasses.field(init=False)

    def __post_init__(self):
        host = self.bind_host.strip("[]").lower()
        names = set(LOOPBACK_NAMES)
        if host in WILDCARD_HOSTS:
            me = socket.gethostname().lower()
            names |= {me, f"{me}.local"}
        else:
            names.add(host)
        if self.bound_address and self.bound_address not in WILDCARD_HOSTS:
            names.add(self.bound_address.lower())
        object.__setattr__(self, "allow_origins", tuple(normalize_origin(o) for o in self.allow_origins))
        object.__setattr__(self, "names", frozenset(names))
        object.__setattr__(self, "extra", frozenset(parse_origin(o) for o in self.allow_origins))

    @property
    def wildcard(self) -> bool:
        return self.bind_host.strip("[]") in WILDCARD_HOSTS

    @property
    def ports(self) -> tuple[int, ...]:
        return (self.api_port,) if self.viewer_port is None else (self.api_port, self.viewer_port)

    def with_viewer_port(self, port: int) -> "OriginPolicy":
        return OriginPolicy(self.bind_host, self.api_port, port, self.allow_origins, self.bound_address)

    def own_name(self, name: str) -> bool:
        return name in self.names or (self.wildcard and is_local_address(name))

    def host_ok(self, value: str | None, port: int) -> bool:
        """Whether a ``Host`` header addresses this server's listener on ``port``."""
        h = parse_host(value or "")
        if h is None:
            return False
        name, p = h
        if self.own_name(name) and (p or 80) == port:
            return True
        return any(name == eh and (p or _DEFAULT_PORT[es]) == ep for es, eh, ep in self.extra)

    def origin_ok(self, value: str) -> bool:
        """Whether an ``Origin`` header is one of this server's pages or an allowed origin."""
        o = parse_origin(value)
        if o is None:
            return False
        scheme, name, port = o
        return o in self.extra or (scheme == "http" and port in self.ports and self.own_name(name))

    def examples(self, port: int) -> str:
        """Two addresses that are ours, for messages."""
        return f"http://127.0.0.1:{port}, http://localhost:{port}"

    def check(self, *, port: int, method: str, path: str, host: str | None, origin: str | None,
              fetch_site: str | None) -> Refusal | None:
        """The refusal for a request to the listener on ``port``, or None when it may go on."""
        if not self.host_ok(host, port):
            return Refusal(421, "Host", host, (
                f"Host header {host!r} is not an address of this server ({self.examples(port)}): refused "
                "(a page whose name resolves to this machine, DNS rebinding, cannot use it)"))
        changes = method.upper() not in SAFE_METHODS
        if origin is not None:
            if not self.origin_ok(origin):
                return Refusal(403, "Origin", origin, (
                    f"Origin header {origin!r} is not one of this server's origins ({self.examples(self.api_port)}): "
                    "a page of another site cannot use seasnake (start it with --allow-origin ORIGIN to allow one)"))
            return None
        site = (fetch_site or "").lower()
        api = path == "/api" or path.startswith("/api/")
        if (site == "cross-site" and (changes or api)) or (site == "same-site" and changes):
            return Refusal(403, "Sec-Fetch-Site", fetch_site, (
                f"Sec-Fetch-Site header {fetch_site!r} without an Origin header: a request from another site, refused"))
        return None


class OriginGuard:
    """ASGI middleware: every HTTP (and websocket) request to the API goes through
    ``policy().check``; a refused one is answered with the API's JSON error body (its problem
    names the header) before anything is read, and logged. ``policy`` returns the policy in
    force (None: no checks, as for an app built without ``seasnake serve``). Responses also
    forbid framing by other sites (``frame-ancestors 'self'``: no clickjacking)."""

    def __init__(self, app, *, policy: Callable[[], OriginPolicy | None]):
        self.app, self.policy = app, policy

    async def __call__(self, scope, receive, send):
        policy = self.policy() if scope["type"] in ("http", "websocket") else None
        if policy is None:
            return await self.app(scope, receive, send)
        headers: dict[str, str] = {}
        for k, v in scope.get("headers") or []:  # a repeated header: its values joined, so they fail the checks
            name = k.decode("latin-1").lower()
            headers[name] = f"{headers[name]}, {v.decode('latin-1')}" if name in headers else v.decode("latin-1")
        refusal = policy.check(port=policy.api_port, method=scope.get("method", "GET"), path=scope.get("path", "/"),
                               host=headers.get("host"), origin=headers.get("origin"),
                               fetch_site=headers.get("sec-fetch-site"))
        if refusal is not None:
            log.warning("refused %s %s: %s", scope.get("method", "WEBSOCKET"), scope.get("path"), refusal.message)
            return await self._refuse(scope, send, refusal)

        async def framed_send(msg):
            if msg["type"] == "http.response.start":
                msg = {**msg, "headers": [*msg.get("headers", []),
                                          (b"content-security-policy", b"frame-ancestors 'self'"),
                                          (b"x-frame-options", b"SAMEORIGIN")]}
            await send(msg)

        return await self.app(scope, receive, framed_send if scope["type"] == "http" else send)

    @staticmethod
    async def _refuse(scope, send, refusal: Refusal):
        if scope["type"] == "websocket":  # closed before accept: the server answers 403
            await send({"type": "websocket.close", "code": 1008})
            return
        from fastapi.responses import JSONResponse  # here: the viewer imports this module without FastAPI's app

        from seasnake.server.routers.deps import detail

        what = {"Host": "not this server's address", "Origin": "not one of this server's origins"}.get(
            refusal.header, "a request from another site without an Origin header")
        body = JSONResponse(status_code=refusal.status, content={"detail": detail(
            refusal.message, [(refusal.header, what, refusal.value)],
            "HostError" if refusal.header == "Host" else "OriginError")})
        await send({"type": "http.response.start", "status": refusal.status, "headers": body.raw_headers})
        await send({"type": "http.response.body", "body": body.body})
