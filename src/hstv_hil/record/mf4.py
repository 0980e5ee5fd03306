"""An ASAM MDF 4.10 file written as the run goes, readable at any moment (asammdf).

Layout: identification, header (+ the run's metadata as XML), one data group with one
channel group of float64 channels (time master first), then a single DT block at the end of
the file. Records are appended to that DT block; every ``flush`` writes them, then updates the
DT block length and the channel group's cycle count in place, then fsyncs. A process killed at
any point leaves a valid file that holds every record up to the last completed flush (bytes
after the declared DT length are ignored by readers). The block objects are asammdf's own, so
their serialisation is asammdf's.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
import numpy.typing as npt
from asammdf.blocks import v4_constants as v4c
from asammdf.blocks.v4_blocks import (
    Channel,
    ChannelGroup,
    DataGroup,
    FileHistory,
    FileIdentificationBlock,
    HeaderBlock,
)

from hstv_hil.record import ChannelSpec

_COMMON_HEADER = 24  # id (4) + reserved (4) + block_len (8) + links_nr (8)
_CG_CYCLES_OFFSET = 24 + 6 * 8 + 8  # header, 6 links, record id -> cycles_nr


class Mf4Writer:
    """Append float64 rows to an MF4 file; ``flush`` makes them durable. ``channels[0]`` is
    the time master (seconds)."""

    def __init__(
        self, path: Path, channels: Sequence[ChannelSpec], metadata: Mapping[str, str]
    ) -> None:
        self.path = path
        self.n_columns = len(channels)
        self.record_size = 8 * self.n_columns
        self.rows_written = 0
        self._pending: list[bytes] = []
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("wb")
        self._write_structure(channels, metadata)

    def _write_structure(
        self, channels: Sequence[ChannelSpec], metadata: Mapping[str, str]
    ) -> None:
        blocks: list[object] = []
        texts: dict[bytes | str, int] = {}
        address = 64
        header = HeaderBlock()
        header.comment = _header_comment(metadata)
        address = header.to_blocks(address, blocks)  # type: ignore[arg-type]
        history = FileHistory()
        version = escape(metadata.get("version", ""))
        history.comment = (
            "<FHcomment><TX>written incrementally</TX><tool_id>hstv-hil</tool_id>"
            f"<tool_vendor>hstv-hil</tool_vendor><tool_version>{version}</tool_version>"
            "</FHcomment>"
        )
        address = history.to_blocks(address, blocks, texts)  # type: ignore[arg-type]
        header.file_history_addr = history.address

        cns: list[Channel] = []
        master = Channel(
            channel_type=v4c.CHANNEL_TYPE_MASTER,
            sync_type=v4c.SYNC_TYPE_TIME,
            data_type=v4c.DATA_TYPE_REAL_INTEL,
            byte_offset=0,
            bit_offset=0,
            bit_count=64,
        )
        time = channels[0]
        master.name, master.unit, master.comment = time.name, time.unit, time.comment
        cns.append(master)
        for i, spec in enumerate(channels[1:], start=1):
            ch = Channel(
                channel_type=v4c.CHANNEL_TYPE_VALUE,
                data_type=v4c.DATA_TYPE_REAL_INTEL,
                byte_offset=8 * i,
                bit_offset=0,
                bit_count=64,
            )
            ch.name, ch.unit, ch.comment = spec.name, spec.unit, spec.comment
            cns.append(ch)
        for ch in cns:
            address = ch.to_blocks(address, blocks, texts, {}, {})  # type: ignore[arg-type]
        for ch, nxt in zip(cns, [*cns[1:], None], strict=True):
            ch.next_ch_addr = nxt.address if nxt is not None else 0

        group = ChannelGroup(cycles_nr=0, samples_byte_nr=self.record_size)
        address = group.to_blocks(address, blocks, texts, {})  # type: ignore[arg-type]
        group.first_ch_addr = cns[0].address
        data_group = DataGroup()
        address = data_group.to_blocks(address, blocks, texts)  # type: ignore[arg-type]
        data_group.first_cg_addr = group.address
        header.first_dg_addr = data_group.address
        address += (-address) % 8
        data_group.data_block_addr = self._dt_address = address
        self._cg_cycles_at = group.address + _CG_CYCLES_OFFSET

        ident = FileIdentificationBlock(version="4.10")
        out = self._file
        out.write(bytes(ident))
        for block in blocks:
            pos = getattr(block, "address", None)
            if pos is not None and out.tell() != pos:
                out.write(b"\0" * (pos - out.tell()))
            out.write(bytes(block))  # type: ignore[call-overload]
        out.write(b"\0" * (address - out.tell()))
        out.write(struct.pack("<4sIQQ", b"##DT", 0, _COMMON_HEADER, 0))
        self.flush()

    def append(self, rows: npt.NDArray[np.float64]) -> None:
        """Queue rows of shape (n, len(channels)), time first."""
        rows = np.ascontiguousarray(rows, dtype="<f8")
        if rows.ndim != 2 or rows.shape[1] != self.n_columns:
            raise ValueError(f"rows must have shape (n, {self.n_columns}), got {rows.shape}")
        self._pending.append(rows.tobytes())
        self.rows_written += rows.shape[0]

    def flush(self) -> None:
        """Write the queued rows and make them part of the file (durable on return)."""
        out = self._file
        out.seek(0, os.SEEK_END)
        for chunk in self._pending:
            out.write(chunk)
        self._pending.clear()
        out.flush()
        os.fsync(out.fileno())  # the data first: the lengths never point past it
        out.seek(self._dt_address + 8)
        out.write(struct.pack("<Q", _COMMON_HEADER + self.rows_written * self.record_size))
        out.seek(self._cg_cycles_at)
        out.write(struct.pack("<Q", self.rows_written))
        out.flush()
        os.fsync(out.fileno())

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()


def _header_comment(metadata: Mapping[str, str]) -> str:
    """The HD comment: a description plus every metadata item as an ASAM common property."""
    props = "".join(
        f'<e name="{escape(k)}">{escape(v)}</e>' for k, v in metadata.items() if k != "description"
    )
    return (
        f"<HDcomment><TX>{escape(metadata.get('description', ''))}</TX>"
        f"<common_properties>{props}</common_properties></HDcomment>"
    )
