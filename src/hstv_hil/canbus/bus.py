"""Open a python-can bus from a ``[can]`` config section or CLI flags, with one clear line
when the adapter or its driver is missing."""

from __future__ import annotations

import contextlib
import gc
import logging
import socket
from collections.abc import Iterator
from dataclasses import dataclass

import can

from hstv_hil.canbus.backends import BACKENDS
from hstv_hil.config import ConfigError, build, read_toml, resolve, spec

BITRATES = (125_000, 250_000, 500_000, 1_000_000)
SOCKETCAND_PORT = 29536


CONFIG_INTERFACE = "config"  # python-can's own configuration: can.ini, ~/.canrc, CAN_* env


# python-can's backends log their missing drivers as warnings (to stderr, at import, at open
# and from a half-built bus's __del__); the ConfigError line says it once.
_BACKEND_LOGGERS = ("can", "seeedbus")


@contextlib.contextmanager
def _quiet_backends() -> Iterator[None]:
    loggers = [logging.getLogger(name) for name in _BACKEND_LOGGERS]
    levels = [log.level for log in loggers]
    for log in loggers:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for log, level in zip(loggers, levels, strict=True):
            log.setLevel(level)


@dataclass(frozen=True)
class BusConfig:
    interface: str = spec(
        default="virtual", doc="a python-can interface name, or 'config' for python-can's own"
    )
    channel: str = spec(default="hstv", doc="interface-specific: can0, PCAN_USBBUS1, ws://...")
    bitrate: int = spec("bit/s", default=500_000, doc="125k, 250k, 500k or 1M")

    def __post_init__(self) -> None:
        if self.bitrate not in BITRATES:
            raise ConfigError(
                f"bitrate = {self.bitrate}: must be one of {', '.join(map(str, BITRATES))}"
            )
        if self.interface not in can.VALID_INTERFACES and self.interface != CONFIG_INTERFACE:
            raise ConfigError(
                f"interface = {self.interface!r}: not a python-can interface; known: "
                + ", ".join(sorted(can.VALID_INTERFACES))
            )


def load_bus_config(path: str) -> BusConfig:
    """A TOML file with a ``[can]`` section (interface, channel, bitrate)."""
    source = resolve("can", path)
    table = read_toml(source)
    if "can" not in table:
        raise ConfigError(f"{source}: no [can] section")
    if extra := sorted(set(table) - {"can"}):
        raise ConfigError(f"{source}: {extra[0]}: unknown key (only a [can] section belongs here)")
    if not isinstance(table["can"], dict):
        raise ConfigError(f"{source}: can = {table['can']!r}: must be a [can] table")
    return build(BusConfig, table["can"], f"{source} [can]")


def _check_reachable(config: BusConfig, host: str, port: int) -> None:
    """python-can's socketcand retries for 10 s, logging every attempt: ask once, quickly."""
    try:
        socket.create_connection((host, port), timeout=2.0).close()
    except OSError as exc:
        raise ConfigError(
            f"CAN interface 'socketcand', channel {config.channel!r}: nothing answers on "
            f"{host}:{port} ({exc.strerror or exc}); needs {BACKENDS['socketcand'].needs}"
        ) from None


def open_bus(config: BusConfig) -> can.BusABC:
    """The bus, or a ConfigError naming interface, channel and what is missing."""
    kwargs: dict[str, object] = {"interface": config.interface, "channel": config.channel}
    if config.interface == CONFIG_INTERFACE:
        kwargs = {}  # everything from python-can's configuration files / environment
    elif config.interface == "socketcand":
        channel, _, address = config.channel.partition("@")
        host, _, port = address.partition(":")
        if port and not port.isdigit():
            raise ConfigError(f"channel {config.channel!r}: want CHANNEL@HOST:PORT")
        host, port_number = host or "localhost", int(port or SOCKETCAND_PORT)
        _check_reachable(config, host, port_number)
        kwargs.update(channel=channel, host=host, port=port_number)
    elif config.interface != "virtual":
        kwargs["bitrate"] = config.bitrate
    with _quiet_backends():
        try:
            return can.Bus(**kwargs)  # type: ignore[arg-type]
        except Exception as exc:  # a backend whose driver is missing fails in any way
            # (python-can's kvaser raises NameError without canlib, others TypeError or OSError)
            problem = f"{type(exc).__name__}: {exc}"
        gc.collect()  # the half-built bus's __del__ complains: here, quietly
    backend = BACKENDS.get(config.interface)
    hint = backend.needs if backend else "the adapter's python-can backend and driver"
    where = f" ({backend.get})" if backend and backend.get else ""
    raise ConfigError(
        f"CAN interface {config.interface!r}, channel {config.channel!r}: cannot open "
        f"({problem}); needs {hint}{where}; `hstv-hil doctor` lists every backend"
    )
