"""Which names the service answers to (``Host``) and which web pages may stream from it (``Origin``).

Why
---
* **DNS rebinding.** A web page at ``http://evil.example`` can make its own name resolve to
  ``127.0.0.1`` (or the service's LAN address) and then read the service as if it were same-origin:
  the browser sends ``Host: evil.example:8000``. Refusing every request whose ``Host`` is not one of
  the service's own names closes that door (:class:`HostCheck`, every HTTP request and websocket).
* **Cross-site websockets and event streams.** A browser lets any page open ``ws://127.0.0.1:8000/ws``
  (websockets are not subject to CORS) and sends the page's ``Origin``. The ``/ws`` route and the
  Firebase-compatible event stream refuse an ``Origin`` that is not the service's own
  (:func:`refused_origin`; 403, websocket close code 4403). A request without ``Origin`` comes from a
  program (firmware, curl, Python), not from a page, and is let through: the tokens guard it.

Rules
-----
* The allowed hosts are ``ABHSMC_ALLOWED_HOSTS`` (default ``localhost, 127.0.0.1, ::1``), always
  extended with the bind address ``ABHSMC_HOST``. Only the host part of ``Host`` is compared (any port),
  case-insensitively, a trailing dot ignored.
* Bound to every interface (``0.0.0.0`` or ``::``), the service also answers to any IP literal
  (``Host: 192.168.1.10:8000``): a rebinding page always sends its own *name*, never an address, so an
  address cannot be a rebinding request, and the robots on the LAN reach the service by address.
  Names (``robots.lab``) must still be listed.
* ``*`` in the list turns the check off (behind a reverse proxy that checks ``Host`` itself).
* An ``Origin`` is allowed when its host is the request's own (the page was served by this service
  under an allowed name), one of the listed names (not merely an IP literal), or the origin is one of
  ``ABHSMC_CORS_ORIGINS``. ``Origin: null`` (a sandboxed frame, a ``file://`` page) is refused.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from urllib.parse import urlsplit

from starlette.requests import HTTPConnection

#: the names the service always answers to (besides its bind address)
DEFAULT_ALLOWED_HOSTS: tuple[str, ...] = ("localhost", "127.0.0.1", "::1")
#: bind addresses meaning "every interface"
WILDCARD_BINDS = frozenset({"0.0.0.0", "::", ""})
#: websocket close code for a refused ``Origin`` (the websocket counterpart of HTTP 403)
CLOSE_FORBIDDEN_ORIGIN = 4403
SETTING = "ABHSMC_ALLOWED_HOSTS"

_NAME_RE = re.compile(r"^[a-z0-9_]([a-z0-9_-]{0,62})(\.[a-z0-9_]([a-z0-9_-]{0,62}))*\Z")
_MAX_HOST_HEADER = 300


def _ip(text: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        return ipaddress.ip_address(text)
    except ValueError:
        return None


def normalise_host_entry(entry: str) -> str:
    """One ``ABHSMC_ALLOWED_HOSTS`` entry in the form :class:`HostPolicy` compares with.

    A host name or an IP address (IPv6 with or without brackets), or ``*``; lower-cased, a trailing dot
    dropped.

    Raises
    ------
    ValueError
        For an entry with a scheme, a port, a path or characters no host name has; the message says how
        to write it.
    """
    text = entry.strip().lower()
    if text == "*":
        return text
    if "://" in text or "/" in text:
        raise ValueError(f"allowed host {entry!r}: give the host name only, without scheme or path "
                         "(e.g. robots.lab or 192.168.1.10)")
    if text.startswith("[") and text.endswith("]"):
        text = text[1:-1]
    ip = _ip(text)
    if ip is not None:
        return str(ip)
    if ":" in text:
        raise ValueError(f"allowed host {entry!r}: give the host without a port (every port of an allowed "
                         "host is allowed)")
    text = text.rstrip(".")
    if not text or len(text) > 253 or not _NAME_RE.match(text):
        raise ValueError(f"allowed host {entry!r} is not a host name or an IP address")
    return text


def host_of(authority: str) -> str | None:
    """The host part of a ``Host`` header value (``name[:port]``, ``[v6]:port``, ``v4:port``), normalised
    like :func:`normalise_host_entry`; None if the value is not a well-formed host and port."""
    text = authority.strip().lower()
    if not text or len(text) > _MAX_HOST_HEADER:
        return None
    if text.startswith("["):
        end = text.find("]")
        if end < 0:
            return None
        host, rest = text[1:end], text[end + 1:]
        if rest and not (rest[0] == ":" and (rest[1:].isdigit() or rest == ":") and len(rest) <= 6):
            return None
        ip = _ip(host)
        return str(ip) if ip is not None and ip.version == 6 else None
    host, sep, port = text.partition(":")
    if sep and port and not (port.isdigit() and len(port) <= 5):
        return None  # also a bare IPv6 address, which a Host header must bracket (an empty port is valid)
    ip = _ip(host)
    if ip is not None:
        return str(ip)
    host = host.rstrip(".")
    if not host or len(host) > 253 or not _NAME_RE.match(host):
        return None
    return host


def _origin_parts(origin: str) -> tuple[str, str] | None:
    """``(normalised origin, host)`` of an ``Origin`` header value, None if it is not ``http(s)://host``."""
    if len(origin) > _MAX_HOST_HEADER + 16:
        return None
    try:
        parts = urlsplit(origin.strip())
        port = parts.port
    except ValueError:
        return None
    if parts.scheme not in ("http", "https") or parts.path not in ("", "/") or parts.query or parts.username:
        return None
    host = host_of(parts.netloc)
    if host is None:
        return None
    shown = f"[{host}]" if ":" in host else host
    return (f"{parts.scheme}://{shown}" + (f":{port}" if port is not None else "")), host


@dataclass(frozen=True)
class HostPolicy:
    """The allowed hosts and origins of one service (built once from the settings).

    Parameters
    ----------
    names : frozenset of str
        Normalised allowed host names and addresses (:func:`normalise_host_entry`).
    any_host : bool
        ``*`` was listed: every ``Host`` is served and only the same-origin rule applies to ``Origin``.
    any_ip : bool
        The service is bound to every interface: any IP-literal ``Host`` is served too.
    cors_origins : frozenset of str
        Origins (``scheme://host[:port]``) let through as configured for CORS.
    """

    names: frozenset[str]
    any_host: bool = False
    any_ip: bool = False
    cors_origins: frozenset[str] = frozenset()
    #: ``Host`` header values already found served (at most 256; the check then costs one set look-up)
    _served: set[str] = field(default_factory=set, compare=False, repr=False)

    @classmethod
    def build(cls, allowed_hosts: Iterable[str], bind_host: str, cors_origins: Iterable[str] = ()) -> HostPolicy:
        """The policy of a service bound to ``bind_host`` with the given ``ABHSMC_ALLOWED_HOSTS`` entries."""
        names = {normalise_host_entry(h) for h in allowed_hosts}
        bind = bind_host.strip().lower()
        any_ip = bind in WILDCARD_BINDS
        if not any_ip:
            names.add(normalise_host_entry(bind))
        origins = set()
        for o in cors_origins:
            parts = _origin_parts(o)
            if parts is not None:
                origins.add(parts[0])
        any_host = "*" in names
        names.discard("*")
        return cls(frozenset(names), any_host=any_host, any_ip=any_ip, cors_origins=frozenset(origins))

    @classmethod
    def from_settings(cls, settings) -> HostPolicy:
        """:meth:`build` from a :class:`backend.core.settings.Settings`."""
        return cls.build(settings.allowed_hosts, settings.host, settings.cors_origins)

    def describe(self) -> str:
        """The allowed hosts as a user reads them (banner, error messages)."""
        shown = sorted(self.names)
        if self.any_ip:
            shown.append("any IP address")
        if self.any_host:
            shown.append("any host (*)")
        return ", ".join(shown)

    def host_allowed(self, host: str) -> bool:
        """True if the normalised ``host`` (:func:`host_of`) is one this service answers to."""
        if self.any_host or host in self.names:
            return True
        return self.any_ip and _ip(host) is not None

    def refused_host(self, header: str | None) -> str | None:
        """None if a request with this ``Host`` header value is served, else the reason (for a 400)."""
        if self.any_host:
            return None
        if header is not None and header in self._served:  # the service's own names, seen before
            return None
        reason = self._refused_host(header)
        if reason is None and header is not None:
            if len(self._served) >= 256:
                self._served.clear()
            self._served.add(header)
        return reason

    def _refused_host(self, header: str | None) -> str | None:
        if header is None:
            return f"the request has no Host header; send 'Host: <one of {self.describe()}>[:port]'"
        host = host_of(header)
        if host is None:
            return f"Host header {header[:80]!r} is not a host name or address with an optional port"
        if self.host_allowed(host):
            return None
        return (f"Host {host[:80]!r} is not a name of this service (allowed: {self.describe()}); if you reach "
                f"it under that name, add it to {SETTING} (comma-separated)")

    def refused_origin(self, origin: str | None, request_host: str | None) -> str | None:
        """None if a page of ``origin`` may stream from this service, else the reason (for a 403 / 4403).

        ``request_host`` is the request's ``Host`` header value (already checked by :class:`HostCheck`)."""
        if origin is None:
            return None  # not a browser page: firmware, curl, a program; the tokens guard it
        parts = _origin_parts(origin)
        if parts is None:
            return (f"Origin {origin[:80]!r} is not a web page of this service; open the dashboard from the "
                    f"service itself, or add the page's host to {SETTING}")
        normalised, host = parts
        own = host_of(request_host) if request_host is not None else None
        if host == own or host in self.names or normalised in self.cors_origins:
            return None
        return (f"Origin {normalised[:80]!r} is not a page of this service (allowed hosts: {self.describe()}); "
                f"to let that page stream, add {host[:80]!r} to {SETTING}")


def _header(scope, name: bytes) -> str | None:
    """The first value of a header in an ASGI scope (latin-1), None if absent."""
    for k, v in scope.get("headers", ()):
        if k == name:
            return v.decode("latin-1")
    return None


class HostCheck:
    """ASGI middleware: an HTTP request or websocket whose ``Host`` is not allowed gets 400 with a JSON
    body saying which setting to change; nothing of it reaches a route.

    A websocket is refused at the handshake (HTTP 400 with the same body, where the server supports
    the ASGI websocket denial response; else the server's plain 403)."""

    def __init__(self, app, policy: HostPolicy):
        self.app = app
        self.policy = policy

    async def __call__(self, scope, receive, send):
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        reason = self.policy.refused_host(_header(scope, b"host"))
        if reason is None:
            return await self.app(scope, receive, send)
        body = json.dumps({"detail": reason, "setting": SETTING}).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
        if kind == "http":
            await send({"type": "http.response.start", "status": 400, "headers": headers})
            await send({"type": "http.response.body", "body": body})
            return
        if "websocket.http.response" in scope.get("extensions", {}):
            await send({"type": "websocket.http.response.start", "status": 400, "headers": headers})
            await send({"type": "websocket.http.response.body", "body": body})
        else:
            await send({"type": "websocket.close", "code": 1008})


def _policy(conn: HTTPConnection) -> HostPolicy:
    state = conn.app.state
    policy = getattr(state, "host_policy", None)
    if policy is None:
        policy = HostPolicy.from_settings(state.settings)
        state.host_policy = policy
    return policy


def refused_origin(conn: HTTPConnection) -> str | None:
    """None if the request's ``Origin`` may stream from this service (or it has none), else the reason.

    Called by the streaming routes (``/ws``, the Firebase-compatible event stream)::

        if (why := refused_origin(request)) is not None: return error(403, why)
    """
    return _policy(conn).refused_origin(conn.headers.get("origin"), conn.headers.get("host"))


async def close_if_foreign_origin(ws) -> bool:
    """Close an accepted websocket with code 4403 and the reason if its ``Origin`` is refused; True if it
    was closed (the route then returns)."""
    if refused_origin(ws) is None:
        return False
    # a close reason holds at most 123 bytes: the origin (shortened) and the setting to change
    origin = (ws.headers.get("origin") or "")[:48]
    reason = f"Origin {origin!r} is not a page of this service; see {SETTING}"
    with contextlib.suppress(Exception):
        await ws.close(code=CLOSE_FORBIDDEN_ORIGIN, reason=reason.encode()[:123].decode("utf-8", "ignore"))
    return True
