"""Fixed-period pacing on absolute deadlines, with lateness and overrun statistics.

Deadlines are ``start + k * period`` on the monotonic clock, never "now + period", so the loop
does not drift however long it runs. Waiting is hybrid: ``time.sleep`` until ``spin_margin``
before the deadline (the OS timer wakes a little late, by the timer slack and scheduling),
then ``os.sched_yield`` until the deadline: each yield releases the GIL, so other Python
threads keep running, unlike a bare busy loop.

Overrun = the previous tick (or a disturbance) ran past this tick's deadline. Policy:

- ``skip``: the missed deadlines are dropped; the next tick waits for the next slot on the grid
  (simulated time then lags wall time by the skipped ticks, which are counted);
- ``catch-up``: ticks run back to back, without waiting, until the loop is on time again
  (simulated time stays locked to wall time; the ticks come in a burst).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hstv_hil.config import ConfigError, spec

POLICIES = ("skip", "catch-up")


@dataclass(frozen=True)
class PacingConfig:
    period_s: float = spec("s", gt=0, le=1, default=0.01)
    spin_margin_s: float = spec("s", ge=0, default=0.0015, doc="yield-wait this long before")
    late_bound_s: float = spec("s", gt=0, default=0.0005, doc="a tick later than this is late")
    overrun_policy: str = spec(default="skip", doc="skip | catch-up")
    realtime_priority: int = spec("", ge=0, le=99, default=10, doc="SCHED_FIFO; 0 = do not try")
    gil_switch_interval_s: float = spec("s", gt=0, default=0.0001, doc="while the loop runs")

    def __post_init__(self) -> None:
        if self.overrun_policy not in POLICIES:
            raise ConfigError(
                f"overrun_policy = {self.overrun_policy!r}: must be one of {', '.join(POLICIES)}"
            )


@dataclass(frozen=True)
class LatenessStats:
    ticks: int
    lateness_us_p50: float
    lateness_us_p99: float
    lateness_us_max: float
    late: int  # ticks later than the configured bound
    overruns: int  # deadlines already past when the loop came to wait for them
    skipped: int  # deadlines dropped by the skip policy


class Pacer:
    """Waits for successive deadlines ``start + k period``; records how late each wake was."""

    SAMPLES = 1 << 20  # lateness samples kept for the percentiles (~2.9 h at 100 Hz)

    def __init__(
        self,
        config: PacingConfig,
        now: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], None] = time.sleep,
        yield_cpu: Callable[[], None] = os.sched_yield,
    ) -> None:
        self.config = config
        self._now, self._sleep, self._yield = now, sleep, yield_cpu
        self._period = round(config.period_s * 1e9)
        self._spin = round(config.spin_margin_s * 1e9)
        self._late_bound = round(config.late_bound_s * 1e9)
        self._skip = config.overrun_policy == "skip"
        self._lateness = np.zeros(self.SAMPLES, dtype=np.int64)
        self.reset_stats()
        self._next = 0

    def reset_stats(self) -> None:
        self._n = 0
        self._late = 0
        self._overruns = 0
        self._skipped = 0

    def start(self) -> None:
        self._next = self._now() + self._period

    def wait(self) -> int:
        """Sleep until the next deadline; returns the lateness of this wake in ns."""
        now = self._now()
        if now > self._next:
            self._overruns += 1
            if self._skip:
                # Run the late tick at once and put the grid on it: waiting for the next grid
                # slot left up to two periods between ticks, i.e. between the sensor sets an
                # ECU times out on (3 periods), and two overruns in a row starved it.
                late = now - self._next
                self._skipped += late // self._period
                self._next = now + self._period
                return self._record(late)
        deadline = self._next
        remaining = deadline - now
        if remaining > self._spin:
            self._sleep((remaining - self._spin) / 1e9)
        while self._now() < deadline:
            self._yield()  # os.sched_yield releases the GIL
        late = self._now() - deadline
        self._next = deadline + self._period
        return self._record(late)

    def _record(self, late: int) -> int:
        self._lateness[self._n % self.SAMPLES] = late
        self._n += 1
        self._late += late > self._late_bound
        return late

    def stats(self, last: int | None = None) -> LatenessStats:
        """Statistics over every tick so far, or over the ``last`` ticks (the percentiles;
        the counters are always totals)."""
        n = min(self._n, self.SAMPLES)
        if last is not None and last < n:
            idx = np.arange(self._n - last, self._n) % self.SAMPLES
            kept = self._lateness[idx] / 1000.0
        else:
            kept = self._lateness[:n] / 1000.0
        if kept.size == 0:
            kept = np.zeros(1)
        p50, p99 = np.percentile(kept, [50, 99])
        return LatenessStats(
            ticks=self._n,
            lateness_us_p50=round(float(p50), 1),
            lateness_us_p99=round(float(p99), 1),
            lateness_us_max=round(float(kept.max()), 1),
            late=self._late,
            overruns=self._overruns,
            skipped=self._skipped,
        )


def try_realtime_priority(priority: int) -> str:
    """Best effort SCHED_FIFO for the calling thread: 'on' or 'off (why)'."""
    if priority == 0:
        return "off (not requested)"
    if not hasattr(os, "sched_setscheduler"):
        return "off (not supported on this OS)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return "off (not permitted: needs CAP_SYS_NICE or an rtprio limit)"
    except OSError as exc:
        return f"off ({exc.strerror})"
    return "on"


_PR_SET_TIMERSLACK = 29


def try_timer_slack(ns: int = 1) -> str:
    """Best effort minimal timer slack for the calling thread (Linux prctl): 'on' / 'off'."""
    name = ctypes.util.find_library("c")
    if name is None or not hasattr(os, "sched_setscheduler"):
        return "off (not supported on this OS)"
    libc = ctypes.CDLL(name, use_errno=True)
    if libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) != 0:
        return f"off ({os.strerror(ctypes.get_errno())})"
    return "on"
