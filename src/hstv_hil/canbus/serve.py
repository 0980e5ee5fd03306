"""``hstv-hil bus serve``: one CAN bus shared by several processes (simulator, an ECU
process, a logger) through python-can-remote's WebSocket server, behind our own guard.

The server opens the configured bus once per client (python-can's virtual bus by default:
the clients then share one in-process channel of the server, which is the single-PC bus).
python-can-remote's own server has no authentication and also serves files: it joins the
request path to its web folder unchecked (``GET /../../../etc/passwd`` climbs out), and any
web page the user visits may open a WebSocket to it (browsers send cross-origin WebSocket
requests) whose frames then reach the bus. The guard (``GuardedHandler``, docs/bench.md
"Security"):

- only the WebSocket endpoint: every other request is 404, no file is ever served;
- a random token as the URL's path (``ws://127.0.0.1:P/<token>/``), compared in constant
  time; the stock client sends the URL's path but drops a query string, so the token is
  the path, and clients pass it inside ``--channel``;
- a browser's Origin refused unless named with ``--allow-origin`` (tools send none);
- loopback only, unless ``--insecure-listen`` (then a warning); every connection logged.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
import socket
import ssl
import sys
from collections.abc import Callable
from http.server import HTTPServer
from pathlib import Path

from can_remote import DEFAULT_PORT
from can_remote.server import ClientRequestHandler, RemoteServer

from hstv_hil.canbus.bus import CONFIG_INTERFACE, BusConfig, open_bus
from hstv_hil.config import ConfigError

LOOPBACK = "127.0.0.1"


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a name that may resolve anywhere


def exposure_warning(host: str, tls: bool) -> str | None:
    """The line to print when the bus is reachable from other machines."""
    if is_loopback(host):
        return None
    return (
        f"serving the bus on {host}: anyone on the network who reaches this port and learns "
        "the token (sent in clear) can send ECU_Command frames"
        + ("" if tls else " (and the traffic is not encrypted: --cert/--key add TLS)")
        + "; an SSH tunnel to a loopback server is the safe way (docs/bench.md)"
    )


def tls_context(cert: Path | None, key: Path | None) -> ssl.SSLContext | None:
    if cert is None:
        if key is not None:
            raise ConfigError("--key needs --cert (the certificate in PEM format)")
        return None
    context = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    try:
        context.load_cert_chain(certfile=str(cert), keyfile=str(key) if key else None)
    except (OSError, ssl.SSLError) as exc:
        raise ConfigError(f"--cert {cert}: cannot load the certificate / key ({exc})") from None
    return context


def new_token() -> str:
    return secrets.token_urlsafe(16)


class GuardedHandler(ClientRequestHandler):  # type: ignore[misc]
    """python-can-remote's request handler with only its WebSocket endpoint, behind the
    token and the Origin check; ``server`` is a :class:`GuardedServer`."""

    server: GuardedServer

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        reason = self.server.refusal(
            self.path,
            self.headers.get("Upgrade", "").lower() == "websocket",
            self.headers.get("Origin"),
        )
        peer = self.address_string()
        if reason is not None:
            self.server.log(f"refused {peer}: {reason}")
            self.send_error(404 if reason.startswith("not a WebSocket") else 403)
            return
        self.server.log(f"connection from {peer}")
        self.start_websocket()

    def do_HEAD(self) -> None:  # noqa: N802
        self.send_error(404)

    def do_POST(self) -> None:  # noqa: N802
        self.send_error(404)


class GuardedServer(RemoteServer):  # type: ignore[misc]
    """RemoteServer with :class:`GuardedHandler` in place of its own handler."""

    def __init__(
        self,
        host: str,
        port: int,
        token: str,
        allowed_origins: tuple[str, ...] = (),
        ssl_context: ssl.SSLContext | None = None,
        config: dict[str, object] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        # RemoteServer.__init__ hard-codes its handler: do what it does with ours
        self.config = config or {}
        self.clients: list[object] = []
        self.token = token
        self.allowed_origins = allowed_origins
        self.log = log or (lambda line: print(f"bus serve: {line}", file=sys.stderr, flush=True))
        HTTPServer.__init__(self, (host, port), GuardedHandler)
        if ssl_context is not None:
            plain: socket.socket = self.socket  # type: ignore[has-type]
            self.socket = ssl_context.wrap_socket(plain, server_side=True)

    def refusal(self, path: str, websocket: bool, origin: str | None) -> str | None:
        """Why a request is refused, or None to accept it."""
        if not websocket:
            return "not a WebSocket request (no files are served)"
        given = path.split("?", 1)[0].strip("/")
        if not hmac.compare_digest(given.encode(), self.token.encode()):
            return "wrong or missing token in the URL"
        if origin is not None and origin not in self.allowed_origins:
            return f"Origin {origin!r} not allowed (--allow-origin)"
        return None


def make_server(
    bus: BusConfig,
    host: str,
    port: int,
    context: ssl.SSLContext | None,
    token: str,
    allowed_origins: tuple[str, ...] = (),
    insecure_listen: bool = False,
) -> GuardedServer:
    """The server, listening (not yet serving); the bus is opened once first so that a
    missing adapter is one line now rather than an error in each client later."""
    if not host or (not is_loopback(host) and not insecure_listen):
        shown = repr(host) if host else "'' (every address)"
        raise ConfigError(
            f"--host {shown}: not a loopback address; the bus would be reachable from the "
            "network. Give --insecure-listen to do it anyway, or use an SSH tunnel to a "
            "loopback server (docs/bench.md, 'Security')"
        )
    if not 0 <= port < 65536:
        raise ConfigError(f"--port {port}: must be 1 .. 65535 (or 0: any free port)")
    if len(token) < 16 or not all(c.isalnum() or c in "-_" for c in token):
        raise ConfigError("--token: at least 16 characters of letters, digits, - and _")
    open_bus(bus).shutdown()
    config: dict[str, object] = {}
    if bus.interface != CONFIG_INTERFACE:
        config = {"interface": bus.interface, "channel": bus.channel}
        if bus.interface != "virtual":
            config["bitrate"] = bus.bitrate
    try:
        return GuardedServer(host, port, token, allowed_origins, context, config)
    except OSError as exc:
        raise ConfigError(f"cannot listen on {host}:{port} ({exc.strerror or exc})") from None


def client_url(host: str, port: int, tls: bool, token: str) -> str:
    shown = LOOPBACK if host in ("0.0.0.0", "::") else host
    if ":" in shown:
        shown = f"[{shown}]"
    return f"ws{'s' if tls else ''}://{shown}:{port}/{token}/"


__all__ = [
    "DEFAULT_PORT",
    "LOOPBACK",
    "GuardedServer",
    "client_url",
    "exposure_warning",
    "make_server",
    "new_token",
]
