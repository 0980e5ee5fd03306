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
