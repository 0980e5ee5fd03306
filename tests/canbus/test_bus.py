"""Opening buses from config files and flags."""

from __future__ import annotations

from pathlib import Path

import pytest

from hstv_hil.canbus.bus import BusConfig, load_bus_config, open_bus
from hstv_hil.config import CONFIG_ROOTS, ConfigError

SHIPPED = sorted({p.stem for r in CONFIG_ROOTS for p in (r / "can").glob("*.toml")})


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_bus_configs_load(name: str) -> None:
    cfg = load_bus_config(name)
    assert cfg.bitrate in (125_000, 250_000, 500_000, 1_000_000)


def test_virtual_bus_opens(tmp_path: Path) -> None:
    bus = open_bus(load_bus_config("virtual"))
    try:
        assert bus.channel_info
    finally:
        bus.shutdown()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('interface = "virtual"\n', r"no \[can\] section"),
        ('[can]\ninterface = "virtual"\nbitrate = 600000\n', "bitrate = 600000: must be one of"),
        ('[can]\ninterface = "carrier-pigeon"\n', "not a python-can interface"),
        ("[can]\nspeed = 1\n", "speed: unknown key"),
    ],
)
def test_bad_bus_configs(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bus.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_bus_config(str(path))


def test_a_missing_adapter_is_one_line_naming_what_to_install() -> None:
    with pytest.raises(ConfigError) as exc:
        open_bus(BusConfig(interface="socketcan", channel="hstv-no-such-if"))
    text = str(exc.value)
    assert "'socketcan', channel 'hstv-no-such-if': cannot open" in text and "needs" in text
    assert "\n" not in text


@pytest.mark.parametrize("interface", ["kvaser", "pcan", "ixxat", "vector", "gs_usb"])
def test_a_missing_vendor_driver_is_one_line(interface: str) -> None:
    """python-can's backends fail in their own ways without their drivers (kvaser: a
    NameError); the user gets one line naming the interface and what to install."""
    with pytest.raises(ConfigError, match=rf"CAN interface '{interface}', channel '0'"):
        open_bus(BusConfig(interface=interface, channel="0")).shutdown()


def test_bus_config_errors_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "b.toml"
    bad.write_text("can = 3\n")
    with pytest.raises(ConfigError, match=r"can = 3: must be a \[can\] table"):
        load_bus_config(str(bad))
    bad.write_bytes(b'[can]\ninterface = "virtual\xff"\n')
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        load_bus_config(str(bad))
    with pytest.raises(ConfigError, match="CHANNEL@HOST:PORT"):
        open_bus(BusConfig(interface="socketcand", channel="can0@localhost:x"))
