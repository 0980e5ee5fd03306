"""TOML configuration -> frozen, validated dataclasses.

Every configurable dataclass declares its fields with :func:`spec`, which records the unit and
the allowed range. :func:`build` turns a TOML table into such a dataclass and reports the first
problem as one :class:`ConfigError` naming the file, the dotted field, the value and what is
allowed: a user mistake never reaches the user as a traceback.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import operator
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

_PACKAGE_DIR = Path(__file__).resolve().parent
#: Where the shipped configs live: the repository's ``configs/`` in a source checkout, the
#: copy inside the package in an installed wheel.
CONFIG_ROOTS: tuple[Path, ...] = (_PACKAGE_DIR.parents[1] / "configs", _PACKAGE_DIR / "_configs")


class ConfigError(ValueError):
    """A configuration problem, phrased for the user (file, field, value, what is allowed)."""


def spec(
    unit: str = "",
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    doc: str = "",
    default: Any = dataclasses.MISSING,
) -> Any:
    """A dataclass field with a unit and range checked by :func:`build`."""
    meta = {"unit": unit, "gt": gt, "ge": ge, "le": le, "lt": lt, "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def _range_text(meta: Mapping[str, Any]) -> str:
    parts = []
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(key) is not None:
            parts.append(f"{sym} {meta[key]:g}")
    return " and ".join(parts)


def _check_range(value: float, meta: Mapping[str, Any]) -> bool:
    checks = (("gt", operator.gt), ("ge", operator.ge), ("lt", operator.lt), ("le", operator.le))
    return all(meta.get(k) is None or bool(ok(value, meta[k])) for k, ok in checks)


def _type_name(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "a whole number"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    if typing.get_origin(tp) is tuple:
        return f"a list of {_type_name(typing.get_args(tp)[0])}s"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return str(tp)


def field_rows(cls: type, prefix: str = "") -> list[str]:
    """Markdown table rows (key | default | unit | allowed | meaning) of a config dataclass,
    nested tables as dotted keys: the documented defaults, from the code itself."""
    rows = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(hints[f.name]):
            rows += field_rows(hints[f.name], f"{key}.")
            continue
        default = f.default
        shown = "" if default is dataclasses.MISSING else f"`{default!r}`".replace("'", '"')
        if isinstance(default, bool):
            shown = f"`{str(default).lower()}`"  # as TOML writes it
        meta = f.metadata
        doc = meta.get("doc", "").replace("|", "\\|")
        rows.append(f"| `{key}` | {shown} | {meta.get('unit', '')} | {_range_text(meta)} | {doc} |")
    return rows


def _convert(value: Any, tp: Any, where: str, meta: Mapping[str, Any]) -> Any:
    """Convert one TOML value to the declared type, checking its range."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in typing.get_args(tp):  # a JSON copy's null
            return None
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _convert(value, args[0], where, meta)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, Mapping):
            raise ConfigError(f"{where} = {value!r}: must be {_type_name(tp)}")
        return _build(tp, value, where)
    if origin is tuple:
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {value!r}: must be {_type_name(tp)}")
        item_tp = typing.get_args(tp)[0]
        return tuple(_convert(v, item_tp, f"{where}[{i}]", meta) for i, v in enumerate(value))
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where} = {value!r}: must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"{where} = {value!r}: must be a finite number")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where} = {value!r}: must be a whole number")
    elif tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r}: must be true or false")
        return value
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {value!r}: must be a string")
        return value
    if not _check_range(value, meta):
        unit = f" {meta['unit']}" if meta.get("unit") else ""
        raise ConfigError(f"{where} = {value!r}: must be {_range_text(meta)}{unit}")
    return value


def _build(cls: type[T], table: Mapping[str, Any], prefix: str) -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    dot = f"{prefix}." if prefix else ""
    unknown = sorted(set(table) - set(fields))
    if unknown:
        raise ConfigError(f"{dot}{unknown[0]}: unknown key; allowed here: {', '.join(fields)}")
    values: dict[str, Any] = {}
    for name, field in fields.items():
        where = f"{dot}{name}"
        if name not in table:
            has_default = (
                field.default is not dataclasses.MISSING
                or field.default_factory is not dataclasses.MISSING
            )
            if has_default:
                continue
            unit = field.metadata.get("unit", "")
            expect = _type_name(hints[name]) + (f" in {unit}" if unit else "")
            raise ConfigError(f"{where}: missing (expected {expect})")
        values[name] = _convert(table[name], hints[name], where, field.metadata)
    try:
        return cls(**values)
    except ConfigError as exc:  # cross-field checks in __post_init__
        raise ConfigError(f"{dot}{exc}" if prefix else str(exc)) from None


def build(cls: type[T], table: Mapping[str, Any], source: str = "<config>") -> T:
    """Build dataclass ``cls`` from ``table``; errors are prefixed with ``source``."""
    try:
        return _build(cls, table, "")
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None


def read_toml(path: Path) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax problems into a ConfigError."""
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}): save it as UTF-8") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read: {exc.strerror}") from None


def shipped(kind: str) -> list[str]:
    """Names of the shipped ``configs/<kind>/*.toml``."""
    return sorted({p.stem for root in CONFIG_ROOTS for p in (root / kind).glob("*.toml")})


def resolve(kind: str, name_or_path: str) -> Path:
    """A config file given as a path, or by name from the shipped ``configs/<kind>/``."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.exists():
            raise ConfigError(f"{candidate}: file not found")
        return candidate
    for root in CONFIG_ROOTS:
        path = root / kind / f"{name_or_path}.toml"
        if path.exists():
            return path
    known = shipped(kind)
    raise ConfigError(
        f"{kind} {name_or_path!r}: no such file or shipped {kind}; known: {', '.join(known)}"
    )


def with_overrides(
    table: dict[str, Any], overrides: Mapping[str, Any], where: str
) -> dict[str, Any]:
    """A copy of a config table with fields set by dotted name (``body.mass_kg``), tables
    made where missing: the file's own checks then apply to the result."""
    out = copy.deepcopy(table)
    for dotted, value in overrides.items():
        *path, leaf = dotted.split(".")
        target = out
        for key in path:
            target = target.setdefault(key, {})
            if not isinstance(target, dict):
                raise ConfigError(f"{where}: {dotted}: {key} is not a table")
        target[leaf] = value
    return out


def load(
    cls: type[T], kind: str, name_or_path: str, overrides: Mapping[str, Any] | None = None
) -> T:
    """Resolve, read and build one config file (with fields overridden by dotted name)."""
    path = resolve(kind, name_or_path)
    return build(cls, with_overrides(read_toml(path), overrides or {}, str(path)), str(path))
