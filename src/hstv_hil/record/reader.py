"""Read a recording back (MF4 through asammdf, or CSV) as named columns plus metadata."""

from __future__ import annotations

import gc
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Recording:
    path: Path
    columns: dict[str, FloatArray]
    units: dict[str, str]
    metadata: dict[str, str]

    @property
    def rows(self) -> int:
        return int(next(iter(self.columns.values())).shape[0]) if self.columns else 0


def read_recording(path: Path) -> Recording:
    if not path.exists():
        raise ConfigError(f"{path}: file not found")
    suffix = path.suffix.lower()
    if suffix in (".mf4", ".mdf"):
        return _read_mf4(path)
    if suffix == ".csv":
        return _read_csv(path)
    raise ConfigError(f"{path}: unknown recording format {suffix!r}; use .mf4 or .csv")


def _read_mf4(path: Path) -> Recording:
    from asammdf import MDF

    with path.open("rb") as fh:
        if fh.read(8) != b"MDF     ":
            raise ConfigError(f"{path}: not an MF4 file (no MDF identification block)")
    problem = None
    hook = sys.unraisablehook
    sys.unraisablehook = lambda _: None  # a half-built asammdf object complains in __del__
    try:
        try:
            mdf = MDF(path)
        except Exception as exc:  # asammdf raises many kinds for a damaged file
            problem = str(exc)
        gc.collect()  # ... here, silenced
    finally:
        sys.unraisablehook = hook
    if problem is not None:
        raise ConfigError(f"{path}: not a readable MF4 file ({problem})")
    try:
        group = mdf.groups[0]
        columns: dict[str, FloatArray] = {}
        units: dict[str, str] = {}
        names = [ch.name for ch in group.channels]
        for name in names[1:]:
            sig = mdf.get(name, group=0)
            columns.setdefault(names[0], np.asarray(sig.timestamps, dtype=np.float64))
            columns[name] = np.asarray(sig.samples, dtype=np.float64)
            units[name] = sig.unit
        metadata = _header_properties(mdf.header.comment)
    finally:
        mdf.close()
    return Recording(path, columns, units, metadata)


def _header_properties(comment: str) -> dict[str, str]:
    try:
        root = ET.fromstring(comment)
    except ET.ParseError:
        return {"description": comment}
    out = {"description": (root.findtext("TX") or "").strip()}
    for e in root.iter("e"):
        out[e.get("name", "")] = e.text or ""
    return out


def _read_csv(path: Path) -> Recording:
    """Comment lines of metadata, a header, rows; a torn last row (a killed run) is left out
    and said so in the metadata (``torn_rows``)."""
    metadata: dict[str, str] = {}
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a CSV recording (not UTF-8 text: {exc.reason})") from None
    lines = text.splitlines()
    while lines and lines[0].startswith("# "):
        key, _, value = lines.pop(0)[2:].partition(": ")
        metadata[key] = value
    if not lines or not lines[0].strip():
        raise ConfigError(f"{path}: not a CSV recording (no header line with column names)")
    names = [n.strip() for n in lines[0].split(",")]
    rows = [line.split(",") for line in lines[1:] if line.strip()]
    torn = 0
    if rows and len(rows[-1]) != len(names):
        rows.pop()  # the row being written when the run was stopped
        torn = 1
    try:
        data = np.array(rows, dtype=np.float64).reshape(len(rows), len(names))
    except ValueError as exc:  # rows of unequal length in the middle, or not numbers
        problem = str(exc).splitlines()[0]
        raise ConfigError(f"{path}: not a readable CSV recording ({problem})") from None
    if torn:
        metadata["torn_rows"] = str(torn)
    columns = {n: data[:, i].copy() for i, n in enumerate(names)}
    return Recording(path, columns, {}, metadata)
