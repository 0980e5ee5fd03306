"""``hstv-hil bus serve``: one CAN bus shared by several processes (simulator, an ECU
process, a logger) through python-can-remote's WebSocket server.

The server opens the configured bus once per client (python-can's virtual bus by default:
the clients then share one in-process channel of the server, which is the single-PC bus).
python-can-remote has no authentication, so the server listens on loopback unless an
explicit ``--host`` says otherwise, and then a warning is printed (docs/bench.md, "Security").
"""

from __future__ import annotations

import ipaddress
import ssl
from pathlib import Path

from can_remote import DEFAULT_PORT
from can_remote.server import RemoteServer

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
        f"serving the bus on {host}: python-can-remote has no authentication, anyone who "
        "reaches this port can send ECU_Command frames"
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


def make_server(
    bus: BusConfig, host: str, port: int, context: ssl.SSLContext | None
) -> RemoteServer:
    """The server, listening (not yet serving); the bus is opened once first so that a
    missing adapter is one line now rather than an error in each client later."""
    open_bus(bus).shutdown()
    config: dict[str, object] = {}
    if bus.interface != CONFIG_INTERFACE:
        config = {"interface": bus.interface, "channel": bus.channel}
        if bus.interface != "virtual":
            config["bitrate"] = bus.bitrate
    if not 0 < port < 65536:
        raise ConfigError(f"--port {port}: must be 1 .. 65535")
    try:
        return RemoteServer(host, port, ssl_context=context, **config)
    except OSError as exc:
        raise ConfigError(f"cannot listen on {host}:{port} ({exc.strerror or exc})") from None


def client_url(host: str, port: int, tls: bool) -> str:
    shown = LOOPBACK if host in ("0.0.0.0", "::") else host
    return f"ws{'s' if tls else ''}://{shown}:{port}/"


__all__ = ["DEFAULT_PORT", "LOOPBACK", "client_url", "exposure_warning", "make_server"]
