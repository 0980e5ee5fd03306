"""DAQ samples and calibration writes into an MF4 file (asammdf): a channel group ``XCP DAQ``
(time, one channel per measurement) and a group ``XCP writes`` (time, ``xcp_write``: the
text "name = value", and the value). Appended to the run's own MF4 after the run, on the
run's time base, or written alone by ``hstv-hil xcp measure --record``."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from hstv_hil.xcp.a2l import Description
from hstv_hil.xcp.master import COUNTER_SIGNAL, DaqSamples

TICK_S = 0.01  # the step event's period
DAQ_GROUP, WRITES_GROUP = "XCP DAQ", "XCP writes"


@dataclass(frozen=True)
class Write:
    t_s: float
    name: str
    values: tuple[float, ...]

    def text(self) -> str:
        return f"{self.name} = {', '.join(f'{v:g}' for v in self.values)}"


def ticks_from_counter(counters: Sequence[int]) -> npt.NDArray[np.int64]:
    """The simulator's tick of each sample from the ECU's echo of the set's 4-bit counter
    (the simulator sends tick & 0xF): each sample is the next tick with that counter. The
    first tick is taken below 16 (the DAQ started before the run's first set)."""
    ticks = np.zeros(len(counters), dtype=np.int64)
    for i, c in enumerate(counters):
        if i == 0:
            ticks[0] = int(c)
        else:
            step = (int(c) - int(counters[i - 1])) % 16
            ticks[i] = ticks[i - 1] + (step or 16)
    return ticks


def samples_times(samples: DaqSamples, *, by_counter: bool) -> npt.NDArray[np.float64]:
    """Sample times in seconds: from the simulator's tick whose set the ECU stepped on
    (``by_counter``: a record row is stamped at its tick's end, so tick k is at (k + 1)
    ticks; ``write_mf4`` puts them on the record's own stamps), or the step event's count
    since DAQ started (a free-running ECU alone: its own time)."""
    if by_counter:
        ticks = ticks_from_counter([int(v) for v in samples.column(COUNTER_SIGNAL)])
        return np.asarray((ticks + 1) * TICK_S, dtype=np.float64)
    events = np.asarray(samples.events, dtype=np.int64)
    return np.asarray((events - (events[0] if len(events) else 0)) * TICK_S, dtype=np.float64)


def on_ticks(
    samples: DaqSamples, name: str, ticks: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """A measurement on the record's rows (their ``tick``), NaN where no sample came."""
    sample_ticks = ticks_from_counter([int(v) for v in samples.column(COUNTER_SIGNAL)])
    by_tick = dict(zip(sample_ticks.tolist(), samples.column(name), strict=True))
    return np.array([by_tick.get(int(k), np.nan) for k in ticks], dtype=np.float64)


def _on_record_rows(mdf: Any, t_s: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Each time replaced by the stamp of the record's row of that tick (group 0's ``tick``
    channel), bit for bit the plant's; times past the record keep their own."""
    try:
        tick = mdf.get("tick", group=0)
    except Exception:  # a record without ticks: keep the computed times
        return t_s
    ticks = np.asarray(tick.samples).astype(np.int64)
    if not len(ticks):
        return t_s
    wanted = np.rint(t_s / TICK_S).astype(np.int64) - 1
    rows = np.clip(np.searchsorted(ticks, wanted), 0, len(ticks) - 1)
    inside = ticks[rows] == wanted
    out = t_s.copy()
    out[inside] = tick.timestamps[rows[inside]]
    return out


def write_mf4(
    path: Path,
    description: Description,
    samples: DaqSamples,
    t_s: npt.NDArray[np.float64],
    writes: Sequence[Write] = (),
    append: bool = False,
) -> None:
    """The two groups into ``path``: appended to the MF4 there (``append``), or a new file."""
    from asammdf import MDF, Signal

    mdf = MDF(str(path)) if append else MDF(version="4.10")
    if append:
        t_s = _on_record_rows(mdf, t_s)
    if samples.rows:
        signals = []
        for name in samples.names:
            v = description.find(name)
            column = np.asarray(samples.column(name))
            signals.append(
                Signal(column, t_s, name=name, unit=v.unit, comment=f"XCP DAQ, {v.kind}")
            )
        mdf.append(signals, comment=DAQ_GROUP)
    if writes:
        times = np.array([w.t_s for w in writes])
        text = np.array([w.text().encode() for w in writes])
        first = np.array([w.values[0] for w in writes], dtype=np.float64)
        mdf.append(
            [
                Signal(
                    text,
                    times,
                    name="xcp_write",
                    comment="calibration write: name = value",
                    encoding="utf-8",
                ),
                Signal(first, times, name="xcp_write_value", comment="its (first) value"),
            ],
            comment=WRITES_GROUP,
        )
    tmp = path.with_name(path.name + ".xcp-tmp")
    saved = Path(mdf.save(str(tmp), overwrite=True))
    mdf.close()
    os.replace(saved, path)
