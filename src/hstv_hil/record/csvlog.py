"""A CSV recording written as the run goes: a header line, then rows, flushed on request."""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from hstv_hil.record import ChannelSpec


class CsvWriter:
    """Same interface as ``Mf4Writer``; metadata go into ``#`` comment lines at the top."""

    def __init__(
        self, path: Path, channels: Sequence[ChannelSpec], metadata: Mapping[str, str]
    ) -> None:
        self.path = path
        self.n_columns = len(channels)
        self.rows_written = 0
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("w", encoding="utf-8", newline="")
        for key, value in metadata.items():
            flat = value.replace("\n", " ")
            self._file.write(f"# {key}: {flat}\n")
        self._file.write(",".join(c.name for c in channels) + "\n")
        self._pending: list[str] = []
        self.flush()

    def append(self, rows: npt.NDArray[np.float64]) -> None:
        if rows.ndim != 2 or rows.shape[1] != self.n_columns:
            raise ValueError(f"rows must have shape (n, {self.n_columns}), got {rows.shape}")
        buf = io.StringIO()
        np.savetxt(buf, rows, delimiter=",", fmt="%.9g")
        self._pending.append(buf.getvalue())
        self.rows_written += rows.shape[0]

    def flush(self) -> None:
        self._file.write("".join(self._pending))
        self._pending.clear()
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()
