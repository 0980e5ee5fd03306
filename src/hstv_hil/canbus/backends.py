"""What each python-can backend needs on this machine, found or not, and where to get it
(``hstv-hil doctor``; ``open_bus``'s error line names the same need)."""

from __future__ import annotations

import ctypes.util
import importlib.util
import socket
import sys
from dataclasses import dataclass
from pathlib import Path

#: Linux's ARPHRD_CAN: the type of a SocketCAN interface in /sys/class/net/*/type.
ARPHRD_CAN = 280


@dataclass(frozen=True)
class Backend:
    needs: str  # what the interface needs, one line (the error line of open_bus)
    # the vendor's shared library as python-can looks for it: a find_library name, or a file
    # it loads as is (kvaser: libcanlib.so)
    library: str | None = None
    module: str | None = None  # a Python package it needs
    platforms: tuple[str, ...] = ("linux", "win32", "darwin")
    get: str = ""  # where to get what is missing


BACKENDS: dict[str, Backend] = {
    "socketcan": Backend(
        "a SocketCAN interface (`ip link set can0 up type can bitrate 500000`)",
        platforms=("linux",),
        get="the adapter's kernel driver (PEAK, Kvaser, candleLight ship in Linux); a virtual "
        "one for CI: `sudo modprobe vcan && sudo ip link add dev vcan0 type vcan && sudo ip "
        "link set vcan0 up` (docs/ci.md)",
    ),
    "pcan": Backend(
        "PEAK's PCAN-Basic driver (libpcanbasic)",
        library="pcanbasic",
        get="Linux: PCAN-Basic for Linux from peak-system.com (`make && sudo make install` in "
        "its libpcanbasic folder; the adapter itself also works through socketcan); Windows: "
        "the PEAK driver package",
    ),
    "kvaser": Backend(
        "Kvaser CANlib (kvaser drivers + canlib)",
        library="libcanlib.so",
        get="Linux: 'Kvaser Linux Drivers and SDK' (linuxcan) from kvaser.com, `make && sudo "
        "make install` (gives libcanlib.so); Windows: 'Kvaser Drivers for Windows'",
    ),
    "vector": Backend(
        "Vector XL Driver Library and a configured application channel",
        platforms=("win32",),
        get="Vector's XL Driver Library (Windows only); map the channel in Vector Hardware Config",
    ),
    "ixxat": Backend(
        "the IXXAT VCI driver",
        platforms=("win32",),
        get="HMS IXXAT VCI 4 (Windows)",
    ),
    "gs_usb": Backend(
        "pyusb and libusb (pip install gs_usb)",
        library="usb-1.0",
        module="usb",
        get="`pip install gs_usb pyusb` and libusb-1.0 (Debian/Ubuntu: libusb-1.0-0; Fedora: "
        "libusb1)",
    ),
    "slcan": Backend(
        "pyserial and the adapter's serial port (e.g. /dev/ttyACM0)",
        module="serial",
        get="`pip install pyserial`; the port readable by you (group dialout)",
    ),
    "remote": Backend(
        "a python-can-remote server at that address: `hstv-hil bus serve` (loopback; "
        "docs/bench.md, no authentication)",
        module="can_remote",
        get="`pip install python-can-remote` (a dependency of hstv-hil)",
    ),
    "virtual": Backend("nothing (python-can's in-process virtual bus)"),
    "socketcand": Backend(
        "a socketcand daemon; channel as CHANNEL@HOST:PORT (default localhost:29536)",
        platforms=("linux", "darwin", "win32"),
        get="socketcand on the machine with the adapter (github.com/linux-can/socketcand)",
    ),
}


@dataclass(frozen=True)
class BackendFact:
    interface: str
    ok: bool
    detail: str  # what was found, or what is missing
    fix: str  # empty when ok


def socketcan_interfaces() -> list[str]:
    """The CAN network interfaces this Linux machine has (can0, vcan0, ...)."""
    found = []
    for path in sorted(Path("/sys/class/net").glob("*/type")):
        try:
            if int(path.read_text().strip()) == ARPHRD_CAN:
                found.append(path.parent.name)
        except (OSError, ValueError):
            continue
    return found


def _library(name: str) -> str | None:
    if not name.endswith(".so"):
        return ctypes.util.find_library(name)
    try:
        ctypes.CDLL(name)
    except OSError:
        return None
    return name


def backend_fact(interface: str) -> BackendFact:
    backend = BACKENDS[interface]
    if sys.platform not in backend.platforms:
        return BackendFact(interface, False, f"not on {sys.platform}", backend.get)
    if backend.module is not None and importlib.util.find_spec(backend.module) is None:
        return BackendFact(
            interface, False, f"Python package {backend.module!r} missing", backend.get
        )
    if backend.library is not None:
        found = _library(backend.library)
        if found is None:
            return BackendFact(interface, False, f"{backend.library} not found", backend.get)
        return BackendFact(interface, True, f"{found} found", "")
    if interface == "socketcan":
        if not hasattr(socket, "AF_CAN"):
            return BackendFact(interface, False, "this Python has no AF_CAN", backend.get)
        names = socketcan_interfaces()
        if not names:
            return BackendFact(interface, False, "no CAN network interface", backend.get)
        return BackendFact(interface, True, "interfaces: " + ", ".join(names), "")
    return BackendFact(interface, True, "available", "")


def backend_facts() -> list[BackendFact]:
    return [backend_fact(name) for name in BACKENDS]
