"""A thread that drains the telemetry ring into recording writers and flushes them.

The loop thread never touches a file: it only writes the ring. Every ``period_s`` this thread
copies the new rows, appends them to each writer and flushes (fsync), so a killed process
loses at most the last period of data. File I/O releases the GIL.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

from hstv_hil.realtime.telemetry import TelemetryRing
from hstv_hil.record import Writer


class RecordingThread(threading.Thread):
    def __init__(
        self,
        ring: TelemetryRing,
        writers: Sequence[Writer],
        period_s: float = 0.5,
        on_loss: Callable[[int], None] | None = None,
    ) -> None:
        super().__init__(name="hstv-recorder", daemon=True)
        self.ring = ring
        self.writers = list(writers)
        self.period_s = period_s
        self.on_loss = on_loss
        self._seq = ring.seq
        self._stopping = threading.Event()
        self.lost = 0

    def run(self) -> None:
        while not self._stopping.wait(self.period_s):
            self.drain()

    def drain(self) -> None:
        batch = self.ring.read_since(self._seq)
        self._seq = batch.last_seq
        if batch.lost:
            self.lost += batch.lost
            if self.on_loss is not None:
                self.on_loss(batch.lost)
        for w in self.writers:
            if len(batch):
                w.append(batch.rows)
            w.flush()

    def finish(self) -> None:
        """Stop, write what is left and close the files."""
        self._stopping.set()
        if self.is_alive():
            self.join()
        self.drain()
        for w in self.writers:
            w.close()
