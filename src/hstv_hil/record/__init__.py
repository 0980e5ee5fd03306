"""Run recording: ASAM MDF 4 (asammdf) and CSV, both written as the run goes.

This package module stays light (no asammdf import) so that headless paths that do not record
pay nothing for it; the writers are imported when a file is opened.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError


@dataclass(frozen=True)
class ChannelSpec:
    name: str
    unit: str = ""
    comment: str = ""


class Writer(Protocol):
    path: Path
    rows_written: int

    def append(self, rows: npt.NDArray[np.float64]) -> None: ...
    def flush(self) -> None: ...
    def close(self) -> None: ...


def open_writer(path: Path, channels: Sequence[ChannelSpec], metadata: Mapping[str, str]) -> Writer:
    """A writer chosen by the file's suffix: ``.mf4`` (ASAM MDF 4.10) or ``.csv``."""
    suffix = path.suffix.lower()
    if suffix in (".mf4", ".mdf"):
        from hstv_hil.record.mf4 import Mf4Writer

        return Mf4Writer(path, channels, metadata)
    if suffix == ".csv":
        from hstv_hil.record.csvlog import CsvWriter

        return CsvWriter(path, channels, metadata)
    raise ConfigError(f"{path}: unknown recording format {suffix!r}; use .mf4 or .csv")
