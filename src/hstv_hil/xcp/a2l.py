"""What the XCP master needs of an A2L file: each MEASUREMENT's and CHARACTERISTIC's address,
data type, element count, unit and value table, the axes of a MAP, and the XCP-on-CAN
identifiers. A small ASAP2 reader (tokens and /begin ... /end blocks), not a full one: the
suite checks our generated files with pya2ldb, an independent reader."""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

from hstv_hil.config import ConfigError

_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|/\*.*?\*/|//[^\n]*|\S+', re.S)
#: ASAP2 data type -> struct format (little-endian: BYTE_ORDER MSB_LAST)
FORMATS = {
    "UBYTE": "B",
    "SBYTE": "b",
    "UWORD": "H",
    "SWORD": "h",
    "ULONG": "I",
    "SLONG": "i",
    "A_UINT64": "Q",
    "A_INT64": "q",
    "FLOAT32_IEEE": "f",
    "FLOAT64_IEEE": "d",
}


@dataclass(frozen=True)
class Variable:
    """A measurement or a characteristic (``kind`` VALUE, VAL_BLK, MAP, AXIS_PTS or
    MEASUREMENT)."""

    name: str
    kind: str
    address: int
    datatype: str
    count: int
    unit: str
    limits: tuple[float, float]
    read_only: bool = False
    table: dict[int, str] = field(default_factory=dict)
    axes: tuple[str, ...] = ()  # a MAP's x then y axis (AXIS_PTS names)

    @property
    def size(self) -> int:
        return self.count * struct.calcsize(FORMATS[self.datatype])

    def unpack(self, data: bytes) -> tuple[float | int, ...]:
        return struct.unpack(f"<{self.count}{FORMATS[self.datatype]}", data)

    def pack(self, values: tuple[float | int, ...]) -> bytes:
        if len(values) != self.count:
            raise ConfigError(f"{self.name}: {self.count} values, got {len(values)}")
        lo, hi = self.limits
        for v in values:
            if not lo <= v <= hi:
                raise ConfigError(f"{self.name} = {v}: outside its limits [{lo:g}, {hi:g}]")
        kind = FORMATS[self.datatype]
        cast = [v if kind in "fd" else int(v) for v in values]
        return struct.pack(f"<{self.count}{kind}", *cast)

    def label(self, value: float | int) -> str:
        return self.table.get(int(value), "") if self.table else ""


@dataclass(frozen=True)
class Description:
    path: Path
    measurements: dict[str, Variable]
    characteristics: dict[str, Variable]
    can_id_master: int
    can_id_slave: int
    event: str

    def find(self, name: str) -> Variable:
        found = self.measurements.get(name) or self.characteristics.get(name)
        if found is None:
            known = sorted(self.measurements) + sorted(self.characteristics)
            close = [k for k in known if name in k][:5]
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ConfigError(f"{self.path.name}: no measurement or characteristic {name!r}{hint}")
        return found


class _Block:
    def __init__(self, keyword: str, args: list[str]) -> None:
        self.keyword, self.args = keyword, args
        self.children: list[_Block] = []

    def child(self, keyword: str) -> _Block | None:
        return next((c for c in self.children if c.keyword == keyword), None)

    def walk(self, keyword: str) -> list[_Block]:
        found = [c for c in self.children if c.keyword == keyword]
        for c in self.children:
            found += c.walk(keyword)
        return found


def _parse(text: str, path: Path) -> _Block:
    root = _Block("ROOT", [])
    stack = [root]
    tokens = [t for t in _TOKEN.findall(text) if not t.startswith(("/*", "//"))]
    i = 0
    while i < len(tokens):
        t = tokens[i]
        if t == "/begin":
            block = _Block(tokens[i + 1], [])
            stack[-1].children.append(block)
            stack.append(block)
            i += 2
            continue
        if t == "/end":
            if len(stack) == 1 or stack[-1].keyword != tokens[i + 1]:
                raise ConfigError(f"{path}: /end {tokens[i + 1]} without its /begin")
            stack.pop()
            i += 2
            continue
        stack[-1].args.append(t.strip('"') if t.startswith('"') else t)
        i += 1
    if len(stack) != 1:
        raise ConfigError(f"{path}: /begin {stack[-1].keyword} is never ended")
    return root


def _keyword(block: _Block, keyword: str, default: str | None = None) -> str | None:
    """The value after a keyword among a block's own arguments (e.g. ECU_ADDRESS 0x...)."""
    args = block.args
    return args[args.index(keyword) + 1] if keyword in args[:-1] else default


def read(path: Path) -> Description:
    try:
        root = _parse(path.read_text(encoding="latin-1"), path)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the A2L ({exc.strerror})") from None
    units = {b.args[0]: b.args[4] if len(b.args) > 4 else "" for b in root.walk("COMPU_METHOD")}
    vtabs = {
        b.args[0]: {int(b.args[i]): b.args[i + 1] for i in range(4, len(b.args) - 1, 2)}
        for b in root.walk("COMPU_VTAB")
    }
    tables = {
        b.args[0]: vtabs.get(_keyword(b, "COMPU_TAB_REF") or "", {})
        for b in root.walk("COMPU_METHOD")
    }
    measurements = {}
    for b in root.walk("MEASUREMENT"):
        name, _, datatype, conv = b.args[:4]
        address = _keyword(b, "ECU_ADDRESS")
        if address is None:
            continue  # a virtual measurement: nothing to read
        measurements[name] = Variable(
            name, "MEASUREMENT", int(address, 0), datatype,
            int(_keyword(b, "ARRAY_SIZE", "1") or 1), units.get(conv, ""),
            (float(b.args[6]), float(b.args[7])), table=tables.get(conv, {}),
        )  # fmt: skip
    layouts = {}
    for b in root.walk("RECORD_LAYOUT"):
        for keyword in ("FNC_VALUES", "AXIS_PTS_X"):
            if keyword in b.args:
                layouts[b.args[0]] = b.args[b.args.index(keyword) + 2]
    characteristics = {}
    for b in root.walk("AXIS_PTS"):
        name, _, address, _, layout, _, conv, points, lo, hi = b.args[:10]
        characteristics[name] = Variable(
            name, "AXIS_PTS", int(address, 0), layouts[layout], int(points), units.get(conv, ""),
            (float(lo), float(hi)),
        )  # fmt: skip
    for b in root.walk("CHARACTERISTIC"):
        name, _, kind, address, layout, _, conv, lo, hi = b.args[:9]
        axes = tuple(a.args[a.args.index("AXIS_PTS_REF") + 1] for a in b.walk("AXIS_DESCR"))
        count: int = 1
        if kind == "MAP":
            for axis in axes:
                count *= characteristics[axis].count
        else:
            count = int(_keyword(b, "NUMBER", "1") or 1)
        characteristics[name] = Variable(
            name, kind, int(address, 0), layouts[layout], count, units.get(conv, ""),
            (float(lo), float(hi)), "READ_ONLY" in b.args, tables.get(conv, {}), axes,
        )  # fmt: skip
    can = root.walk("XCP_ON_CAN")
    if not can:
        raise ConfigError(f"{path}: no IF_DATA XCP_ON_CAN (the CAN identifiers)")
    events = root.walk("EVENT")
    return Description(
        path,
        measurements,
        characteristics,
        int(_keyword(can[0], "CAN_ID_MASTER") or "-1", 0),
        int(_keyword(can[0], "CAN_ID_SLAVE") or "-1", 0),
        events[0].args[0] if events else "",
    )
