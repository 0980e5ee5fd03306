"""Pacing logic on a simulated clock: absolute deadlines, overrun policies, statistics."""

from __future__ import annotations

import dataclasses

import pytest

from hstv_hil.config import ConfigError
from hstv_hil.realtime.clock import Pacer, PacingConfig

MS = 1_000_000


class FakeClock:
    """Monotonic ns; sleeping overshoots by ``oversleep`` (as an OS timer does)."""

    def __init__(self, oversleep_ns: int = 0) -> None:
        self.t = 5 * MS
        self.oversleep = oversleep_ns
        self.yields = 0

    def now(self) -> int:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += round(s * 1e9) + self.oversleep

    def yield_cpu(self) -> None:
        self.yields += 1
        self.t += 10_000  # a yield takes 10 us here

    def work(self, ns: int) -> None:
        self.t += ns


def pacer(clock: FakeClock, **kw: object) -> Pacer:
    config = dataclasses.replace(PacingConfig(), **kw)  # type: ignore[arg-type]
    return Pacer(config, now=clock.now, sleep=clock.sleep, yield_cpu=clock.yield_cpu)


def test_deadlines_are_absolute_so_the_loop_does_not_drift() -> None:
    """Work of varying length and a sloppy sleep: tick k still wakes at start + k period."""
    clock = FakeClock(oversleep_ns=300_000)  # 0.3 ms oversleep, inside the 1.5 ms margin
    p = pacer(clock)
    p.start()
    start = clock.t
    for k in range(1, 2001):
        late = p.wait()
        assert 0 <= late < 20_000
        assert clock.t - late == start + k * 10 * MS
        clock.work((k % 7) * MS)  # up to 6 ms of work
    st = p.stats()
    assert st.ticks == 2000 and st.overruns == 0 and st.late == 0
    assert st.lateness_us_max < 20.0


def test_hybrid_wait_sleeps_then_yields_only_inside_the_margin() -> None:
    clock = FakeClock()
    p = pacer(clock, spin_margin_s=0.001)
    p.start()
    p.wait()
    assert 90 <= clock.yields <= 101  # ~1 ms of 10 us yields, not 10 ms


def test_skip_policy_runs_the_late_tick_at_once_and_moves_the_grid() -> None:
    """After an overrun the next tick follows at once, the one after a period later: no gap
    of two periods between ticks (sensor sets) for an ECU to time out on."""
    clock = FakeClock()
    p = pacer(clock, overrun_policy="skip")
    p.start()
    start = clock.t
    p.wait()  # tick 1 at start + 10 ms
    clock.work(25 * MS)  # a 25 ms tick: the deadlines at 20 and 30 ms pass
    late = p.wait()
    assert clock.t == start + 35 * MS and late == 15 * MS  # at once, 15 ms after its slot
    st = p.stats()
    assert (st.overruns, st.skipped) == (1, 1)  # the 30 ms slot is dropped
    p.wait()
    assert clock.t == pytest.approx(start + 45 * MS, abs=20_000)  # one period after


def test_catch_up_policy_runs_missed_ticks_back_to_back() -> None:
    clock = FakeClock()
    p = pacer(clock, overrun_policy="catch-up")
    p.start()
    start = clock.t
    p.wait()
    clock.work(25 * MS)  # now at 35 ms: deadlines 20 and 30 ms are due
    lates = [p.wait() for _ in range(2)]
    assert lates[0] == 15 * MS and lates[1] == 5 * MS  # run at once, no waiting
    p.wait()  # deadline 40 ms: waits again
    assert clock.t == pytest.approx(start + 40 * MS, abs=20_000)
    st = p.stats()
    assert st.overruns == 2 and st.skipped == 0 and st.late == 2


def test_late_bound_counts_late_ticks() -> None:
    clock = FakeClock(oversleep_ns=2 * MS)  # oversleep beyond the margin
    p = pacer(clock, spin_margin_s=0.001, late_bound_s=0.0005)
    p.start()
    for _ in range(10):
        p.wait()
    st = p.stats()
    assert st.late == 10 and st.lateness_us_p50 == pytest.approx(1000.0, abs=5)


def test_bad_policy_is_rejected() -> None:
    with pytest.raises(ConfigError, match="overrun_policy = 'later': must be one of"):
        PacingConfig(overrun_policy="later")
