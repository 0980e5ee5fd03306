"""``hstv.a2l`` (ASAP2 1.7) for the ECU image of hstv_xcp.h, written from the same structs the
C core reads: a CHARACTERISTIC per field of the calibration and the controller config (the
slip map as one MAP per gear with its two axes), a MEASUREMENT per field of the signals, the
step event and the XCP-on-CAN identifiers.

Addresses are the image's symbol ``hstv_ecu`` as the built object gives it (pyelftools reads
its symbol table) plus each member's offset in that build's layout (cffi's, from the same
compiler). The SIL library's symbol is the default; ``--elf`` takes an ECU's linked binary,
whose ``hstv_ecu`` must have this layout's size (a cross build with another layout is
refused, not guessed)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hstv_hil.canbus.codec import XCP_CMD_ID, XCP_RES_ID
from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.laws import LAW_NAMES
from hstv_hil.signals import Fault, Mode

IMAGE_SYMBOL = "hstv_ecu"
EVENT_NAME = "step_10ms"
#: the structural fields: a write would change what the arrays mean (hstv_xcp.c also refuses
#: a page with counts out of range)
READ_ONLY = {"forward_gears", "slip_speeds", "slip_curvatures"}
_SLIP_ARRAYS = {"slip_speed_m_s", "slip_curvature_1_m", "slip_map"}

_TYPES = {  # C type -> (ASAP2 data type, bytes)
    "double": ("FLOAT64_IEEE", 8),
    "float": ("FLOAT32_IEEE", 4),
    "int": ("SLONG", 4),
    "unsigned int": ("ULONG", 4),
    "uint32_t": ("ULONG", 4),
    "uint16_t": ("UWORD", 2),
    "uint8_t": ("UBYTE", 1),
    "int8_t": ("SBYTE", 1),
    "unsigned long long": ("A_UINT64", 8),
}
_LIMITS = {
    "FLOAT64_IEEE": (-1e9, 1e9),
    "FLOAT32_IEEE": (-1e9, 1e9),
    "SLONG": (-2147483648, 2147483647),
    "ULONG": (0, 4294967295),
    "UWORD": (0, 65535),
    "UBYTE": (0, 255),
    "SBYTE": (-128, 127),
}
_UNITS = (  # name suffix -> unit, longest first
    ("_m_s2", "m/s^2"),
    ("_rad_s", "rad/s"),
    ("_per_s", "1/s"),
    ("_cm3", "cm^3"),
    ("_deg", "deg"),
    ("_m_s", "m/s"),
    ("_1_m", "1/m"),
    ("_1_s", "1/s"),
    ("_s", "s"),
    ("_m", "m"),
)
_TABLES = {  # field -> COMPU_VTAB entries
    "law": list(enumerate(LAW_NAMES)),
    "mode": [(int(m), m.label) for m in Mode],
    "fault": [(int(f), f.label) for f in Fault],
}


def unit_of(name: str) -> str:
    return next((u for suffix, u in _UNITS if name.endswith(suffix)), "-")


@dataclass(frozen=True)
class Item:
    """One A2L object: its name, address, data type, element count and unit."""

    name: str
    address: int
    datatype: str
    count: int
    unit: str
    field: str


def image_base(elf: Path, expected_size: int) -> int:
    """The address of ``hstv_ecu`` in a built object; refused if absent or of another size."""
    from elftools.common.exceptions import ELFError
    from elftools.elf.elffile import ELFFile
    from elftools.elf.sections import SymbolTableSection

    try:
        with elf.open("rb") as f:
            image = ELFFile(f)
            for section in image.iter_sections():
                if not isinstance(section, SymbolTableSection):
                    continue
                for symbol in section.get_symbol_by_name(IMAGE_SYMBOL) or []:
                    size = int(symbol["st_size"])
                    if size != expected_size:
                        raise ConfigError(
                            f"{elf}: {IMAGE_SYMBOL} is {size} bytes, this build's layout "
                            f"{expected_size}: the A2L's offsets would not fit that binary"
                        )
                    return int(symbol["st_value"])
    except (OSError, ELFError) as exc:
        raise ConfigError(f"{elf}: not a readable ELF file ({exc})") from None
    raise ConfigError(f"{elf}: no symbol {IMAGE_SYMBOL} (the ECU image of hstv_xcp.h)")


def sil_library() -> Path:
    from hstv_hil.firmware import build

    return Path(build.load().__file__)


def _fields(ffi: Any, ctype: str) -> Iterator[tuple[str, int, str, int]]:
    """(name, offset, C element type, element count) of a struct's members."""
    for name, field in ffi.typeof(ctype).fields:
        t = field.type
        if t.kind == "array":
            yield name, field.offset, t.item.cname, t.length
        else:
            yield name, field.offset, t.cname, 1


def items(base: int) -> tuple[list[Item], list[Item]]:
    """The characteristics (calibration page) and measurements (signals) at ``base``."""
    from hstv_hil.firmware import build

    ffi = build.load().ffi
    page = base + ffi.offsetof("hstv_ecu_t", "page")
    signals = base + ffi.offsetof("hstv_ecu_t", "signals")
    characteristics = []
    for prefix, ctype in (("cal", "hstv_calibration_t"), ("cfg", "hstv_config_t")):
        at = page + ffi.offsetof("hstv_cal_page_t", prefix)
        for name, offset, cname, count in _fields(ffi, ctype):
            datatype = _TYPES[cname][0]
            characteristics.append(
                Item(f"{prefix}.{name}", at + offset, datatype, count, unit_of(name), name)
            )
    measurements = [
        Item(name, signals + offset, _TYPES[cname][0], count, unit_of(name), name)
        for name, offset, cname, count in _fields(ffi, "hstv_signals_t")
        if not name.startswith("spare")
    ]
    return characteristics, measurements


def _compu(unit: str) -> str:
    return "CM_" + "".join(c if c.isalnum() else "_" for c in unit)


def write(path: Path, cal: Calibration, source: str, elf: Path | None = None) -> Path:
    """Write the A2L for ``elf`` (default: the SIL library) and return which binary it fits."""
    from hstv_hil.firmware import build

    binary = elf or sil_library()
    base = image_base(binary, int(build.load().ffi.sizeof("hstv_ecu_t")))
    path.write_text(text(cal, base, f"{source}; addresses of {binary.name}"))
    return binary


def text(cal: Calibration, base: int, source: str) -> str:
    from hstv_hil.firmware import build

    ffi = build.load().ffi
    characteristics, measurements = items(base)
    by_name = {c.name: c for c in characteristics}
    units = sorted({i.unit for i in characteristics + measurements} | {"-", "1/m", "m/s"})
    out = [
        "ASAP2_VERSION 1 71",
        f'/begin PROJECT hstv "hstv-hil ECU image ({source})"',
        '  /begin HEADER "generated by hstv-hil firmware export: do not edit"',
        '    VERSION "1"',
        "  /end HEADER",
        '  /begin MODULE hstv "the curvilinear-motion controller with XCP on CAN"',
        '    /begin MOD_PAR ""',
        *_segments(ffi, base),
        "    /end MOD_PAR",
        '    /begin MOD_COMMON ""',
        "      BYTE_ORDER MSB_LAST",
        "      ALIGNMENT_BYTE 1",
        "      ALIGNMENT_WORD 1",
        "      ALIGNMENT_LONG 1",
        "      ALIGNMENT_FLOAT32_IEEE 1",
        "      ALIGNMENT_FLOAT64_IEEE 1",
        "    /end MOD_COMMON",
        *_if_data(),
    ]
    for unit in units:
        out += [
            f'    /begin COMPU_METHOD {_compu(unit)} "{unit}" IDENTICAL "%12.6" "{unit}"',
            "    /end COMPU_METHOD",
        ]
    for table, entries in _TABLES.items():
        out += [
            f'    /begin COMPU_METHOD CM_{table} "{table}" TAB_VERB "%4.0" ""',
            f"      COMPU_TAB_REF VT_{table}",
            "    /end COMPU_METHOD",
            f'    /begin COMPU_VTAB VT_{table} "{table}" TAB_VERB {len(entries)}',
            *(f'      {v} "{label}"' for v, label in entries),
            "    /end COMPU_VTAB",
        ]
    for datatype in sorted({i.datatype for i in characteristics}):
        out += [
            f"    /begin RECORD_LAYOUT RL_{datatype}",
            f"      FNC_VALUES 1 {datatype} ROW_DIR DIRECT",
            "    /end RECORD_LAYOUT",
        ]
    out += [
        "    /begin RECORD_LAYOUT RL_AXIS_FLOAT64_IEEE",
        "      AXIS_PTS_X 1 FLOAT64_IEEE INDEX_INCR DIRECT",
        "    /end RECORD_LAYOUT",
    ]
    for c in characteristics:
        if c.field not in _SLIP_ARRAYS:
            out += _characteristic(c)
    out += _slip_maps(cal, by_name)
    for m in measurements:
        out += _measurement(m)
    out += ["  /end MODULE", "/end PROJECT", ""]
    return "\n".join(out)


def _segments(ffi: Any, base: int) -> list[str]:
    rows = []
    for member, ctype, kind, desc in (
        ("page", "hstv_cal_page_t", "DATA", "the calibration page (RAM)"),
        ("signals", "hstv_signals_t", "VARIABLES", "the measurements"),
    ):
        address, size = base + ffi.offsetof("hstv_ecu_t", member), ffi.sizeof(ctype)
        rows += [
            f'      /begin MEMORY_SEGMENT {member} "{desc}" {kind} RAM INTERN 0x{address:X} '
            f"0x{size:X} -1 -1 -1 -1 -1",
            "      /end MEMORY_SEGMENT",
        ]
    return rows


def _if_data() -> list[str]:
    from hstv_hil.canbus.bus import BusConfig

    return [
        "    /begin IF_DATA XCP",
        "      /begin PROTOCOL_LAYER 0x0104 1000 1000 0 0 0 0 0 8 8 BYTE_ORDER_MSB_LAST "
        "ADDRESS_GRANULARITY_BYTE",
        "        OPTIONAL_CMD GET_COMM_MODE_INFO OPTIONAL_CMD GET_ID OPTIONAL_CMD SET_MTA "
        "OPTIONAL_CMD UPLOAD OPTIONAL_CMD SHORT_UPLOAD OPTIONAL_CMD DOWNLOAD_NEXT "
        "OPTIONAL_CMD SHORT_DOWNLOAD",
        "        OPTIONAL_CMD GET_DAQ_PROCESSOR_INFO OPTIONAL_CMD GET_DAQ_RESOLUTION_INFO "
        "OPTIONAL_CMD GET_DAQ_EVENT_INFO OPTIONAL_CMD FREE_DAQ OPTIONAL_CMD ALLOC_DAQ "
        "OPTIONAL_CMD ALLOC_ODT OPTIONAL_CMD ALLOC_ODT_ENTRY",
        "        COMMUNICATION_MODE_SUPPORTED BLOCK MASTER 42 0",
        "      /end PROTOCOL_LAYER",
        "      /begin DAQ DYNAMIC 4 1 0 OPTIMISATION_TYPE_DEFAULT ADDRESS_EXTENSION_FREE "
        "IDENTIFICATION_FIELD_TYPE_ABSOLUTE GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE 7 "
        "NO_OVERLOAD_INDICATION",
        "        /begin TIMESTAMP_SUPPORTED 10 SIZE_WORD UNIT_1MS",
        "        /end TIMESTAMP_SUPPORTED",
        f'        /begin EVENT "{EVENT_NAME}" "step" 0 DAQ 255 10 6 0',
        "        /end EVENT",
        "      /end DAQ",
        "      /begin XCP_ON_CAN 0x0100",
        f"        CAN_ID_MASTER 0x{XCP_CMD_ID:X}",
        f"        CAN_ID_SLAVE 0x{XCP_RES_ID:X}",
        f"        BAUDRATE {BusConfig().bitrate}",
        "      /end XCP_ON_CAN",
        "    /end IF_DATA",
    ]


def _conversion(i: Item) -> str:
    return f"CM_{i.field}" if i.field in _TABLES else _compu(i.unit)


def _limits(i: Item) -> tuple[float, float]:
    """The type's range, or a value table's."""
    if i.field in _TABLES:
        codes = [v for v, _ in _TABLES[i.field]]
        return min(codes), max(codes)
    return _LIMITS[i.datatype]


def _characteristic(c: Item) -> list[str]:
    lo, hi = _limits(c)
    kind = "VALUE" if c.count == 1 else "VAL_BLK"
    rows = [
        f'    /begin CHARACTERISTIC {c.name} "{c.field}" {kind} 0x{c.address:X} '
        f"RL_{c.datatype} 0 {_conversion(c)} {lo} {hi}"
    ]
    if c.count > 1:
        rows.append(f"      NUMBER {c.count}")
    if c.field in READ_ONLY:
        rows.append("      READ_ONLY")
    return [*rows, "    /end CHARACTERISTIC"]


def gear_slot(gear: str) -> int:
    from hstv_hil.firmware.cconfig import SLIP_MAPS

    return SLIP_MAPS - 1 if gear == "R" else int(gear) - 1


def _slip_maps(cal: Calibration, by_name: dict[str, Item]) -> list[str]:
    """Per gear with a map: its two axes as AXIS_PTS and the map (x: curvature, y: speed;
    the C table is speed-major, so x runs fastest: ROW_DIR)."""
    from hstv_hil.control.calibration import SLIP_MAP_MAX_POINTS as N

    rows: list[str] = []
    for m in cal.slip_map:
        g = gear_slot(m.gear)
        ns, nk = len(m.speed_m_s), len(m.curvature_1_m)
        v_axis = by_name["cal.slip_speed_m_s"].address + 8 * g * N
        k_axis = by_name["cal.slip_curvature_1_m"].address + 8 * g * N
        table = by_name["cal.slip_map"].address + 8 * g * N * N
        for axis, address, n, unit in (
            ("speed", v_axis, ns, "m/s"),
            ("curvature", k_axis, nk, "1/m"),
        ):
            rows += [
                f'    /begin AXIS_PTS cal.slip_{axis}.g{m.gear} "gear {m.gear} slip map {axis} '
                f'axis" 0x{address:X} NO_INPUT_QUANTITY RL_AXIS_FLOAT64_IEEE 0 {_compu(unit)} '
                f"{n} 0 1e9",
                "    /end AXIS_PTS",
            ]
        rows += [
            f'    /begin CHARACTERISTIC cal.slip_map.g{m.gear} "gear {m.gear}: k_cmd / k_req '
            f'over curvature and speed" MAP 0x{table:X} RL_FLOAT64_IEEE 0 {_compu("-")} 0 10',
            f"      /begin AXIS_DESCR COM_AXIS NO_INPUT_QUANTITY {_compu('1/m')} {nk} 0 1e9",
            f"        AXIS_PTS_REF cal.slip_curvature.g{m.gear}",
            "      /end AXIS_DESCR",
            f"      /begin AXIS_DESCR COM_AXIS NO_INPUT_QUANTITY {_compu('m/s')} {ns} 0 1e9",
            f"        AXIS_PTS_REF cal.slip_speed.g{m.gear}",
            "      /end AXIS_DESCR",
            "    /end CHARACTERISTIC",
        ]
    return rows


def _measurement(m: Item) -> list[str]:
    lo, hi = _limits(m)
    rows = [
        f'    /begin MEASUREMENT {m.name} "{m.field}" {m.datatype} {_conversion(m)} 0 0 {lo} {hi}',
        f"      ECU_ADDRESS 0x{m.address:X}",
    ]
    if m.count > 1:
        rows.append(f"      ARRAY_SIZE {m.count}")
    return [*rows, "    /end MEASUREMENT"]
