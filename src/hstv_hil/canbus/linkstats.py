"""How the simulator judges its ECU: the link policy (ages, fallback, lock-step wait), the
run's account of the link, and the limits its verdict holds the ECU to (docs/
can-interface.md, "Deadlines" and "Verdict")."""

from __future__ import annotations

import collections
from dataclasses import dataclass, field

import numpy as np

from hstv_hil.canbus.codec import TICK_S, RxCounters, bus_load_pct
from hstv_hil.canbus.limits import LinkLimits
from hstv_hil.config import ConfigError, spec

LATENCY_SAMPLES = 1 << 18
ECU_TIMEOUT_CYCLES = 3  # the DBC: 3 cycles (30 ms) without a valid sensor set is a timeout
FALLBACKS = ("hold", "zero")
#: Lock-step with an ECU on its own clock: a tick waits for its answer until its period is
#: over but for the plant's step (PLANT_MARGIN_S), counted from the tick's start: the time
#: the contract gives the ECU (polling in its 10 ms task, it answers 0-10 ms after the set),
#: and the sets stay on their 10 ms grid whatever the ECU does, as free-running. Waiting
#: longer starved it: 20 ms for an unanswered set, then 5 ms, put 35 ms between good sets
#: (its 30 ms timeout, reported as its fault); 10 ms from the set's sending still shifted the
#: grid by the plant's step at each unanswered tick (the C ECU timed out once in a case with
#: two lost sets, beside a CPU hog). With an ECU whose clock the simulator drives
#: (in-process ``virtual-ecu`` / ``sil``) waiting cannot time it out: a busy host may then
#: take up to SIMULATED_CLOCK_WAIT_S without changing the run.
PLANT_MARGIN_S = 0.001
OWN_CLOCK_WAIT_S = TICK_S - PLANT_MARGIN_S
SIMULATED_CLOCK_WAIT_S = 0.5


@dataclass(frozen=True)
class LinkPolicy:
    """How the simulator judges the ECU's commands and what it applies instead. The age of a
    command is the number of ticks since the sensor set it answers (its ``SensorCounter``)
    was sent: 0 at best in lock-step, 1 at best free-running (the simulator takes the
    commands that arrived before it sends the next set)."""

    stale_ticks: int = spec(
        "ticks", ge=1, le=15, default=2, doc="a command this old is stale: the fallback applies"
    )
    fallback: str = spec(
        default="hold",
        doc="hold: the stale command is held until zero_after_ticks old, then h = 0; zero: h = 0",
    )
    zero_after_ticks: int = spec(
        "ticks", ge=1, le=1000, default=3, doc="hold: swashplate to 0 once a command is this old"
    )
    answer_timeout_s: float | None = spec(
        "s",
        gt=0,
        le=10,
        default=None,
        doc="lock-step: how long a tick waits for its answer, from its start; none: 9 ms (the "
        "period but the plant's step) for an ECU on its own clock, 0.5 s for an in-process "
        "one whose clock the simulator drives",
    )

    def __post_init__(self) -> None:
        if self.fallback not in FALLBACKS:
            raise ConfigError(f"fallback = {self.fallback!r}: must be hold or zero")
        if self.zero_after_ticks < self.stale_ticks:
            raise ConfigError(
                f"zero_after_ticks = {self.zero_after_ticks}: must be >= stale_ticks "
                f"({self.stale_ticks})"
            )

    def answer_wait_s(self, simulated_ecu_clock: bool) -> float:
        if self.answer_timeout_s is not None:
            return self.answer_timeout_s
        return SIMULATED_CLOCK_WAIT_S if simulated_ecu_clock else OWN_CLOCK_WAIT_S


@dataclass
class LinkStats:
    """The simulator side's account of a run (``hil --json`` prints these keys)."""

    ticks: int = 0
    sent: int = 0
    received: int = 0
    commands: int = 0  # valid ECU_Command frames that answered a set
    link_down_ticks: int = 0  # no ECU command applied: none yet, or the fallback zeroed h
    stale_ticks: int = 0  # the newest command was >= stale_ticks old: the fallback applied
    late_ticks: int = 0  # the applied command was older than the best possible (0 / 1)
    unanswered_ticks: int = 0  # ticks whose own set got no answer in time (lock-step)
    answer_timeouts: int = 0  # lock-step waits that ran to their deadline: the ECU silent
    max_age: int = 0  # the oldest command applied (while one was applied)
    excess_commands: int = 0  # further answers to a set already answered
    late_commands: int = 0  # answers to sets older than the one applied: discarded
    fallbacks: int = 0  # times the swashplate went to zero for want of a fresh command
    safe_mode_ticks: int = 0  # ticks whose received command said sensor_frames_timeout
    # each set's first answer, the last LATENCY_SAMPLES of them (~44 min at 100 Hz): bounded
    latencies_ms: collections.deque[float] = field(
        default_factory=lambda: collections.deque(maxlen=LATENCY_SAMPLES)
    )
    rx: RxCounters = field(default_factory=RxCounters)

    def latency_ms(self) -> dict[str, float | None]:
        if not self.latencies_ms:
            return {"answer_latency_ms_p50": None, "answer_latency_ms_p99": None,
                    "answer_latency_ms_max": None}  # fmt: skip
        p50, p99 = np.percentile(self.latencies_ms, [50, 99])
        return {
            "answer_latency_ms_p50": round(float(p50), 3),
            "answer_latency_ms_p99": round(float(p99), 3),
            "answer_latency_ms_max": round(max(self.latencies_ms), 3),
        }

    def summary(self, bitrate: int) -> dict[str, float | int | None]:
        return {
            "ticks": self.ticks,
            "frames_sent": self.sent,
            "frames_received": self.received,
            "ecu_commands": self.commands,
            "link_down_ticks": self.link_down_ticks,
            "stale_ticks": self.stale_ticks,
            "late_ticks": self.late_ticks,
            "unanswered_ticks": self.unanswered_ticks,
            "answer_timeouts": self.answer_timeouts,
            "max_command_age_ticks": self.max_age,
            "excess_commands": self.excess_commands,
            "late_commands": self.late_commands,
            "fallbacks": self.fallbacks,
            "ecu_safe_mode_ticks": self.safe_mode_ticks,
            **self.latency_ms(),
            **self.rx.summary(),
            "bus_load_pct": round(bus_load_pct(self.sent + self.received, self.ticks, bitrate), 2),
        }

    def verdict(self, limits: LinkLimits, own_clock: bool) -> tuple[bool, str]:
        """PASS when an ECU answered and every figure is within its limit; the line gives the
        figures either way, and each one over its limit first. The answer latency is judged
        only for an ECU on its own clock: an in-process ECU's wall-clock latency says nothing
        about the run (its clock is simulated)."""
        if self.commands == 0:
            return False, (
                f"FAIL: no ECU answered ({self.ticks} ticks, {self.received} frames received, "
                "no valid ECU_Command answering a sensor set)"
            )
        n = max(self.ticks, 1)
        p99 = self.latency_ms()["answer_latency_ms_p99"]
        checks = [
            ("link down", 100.0 * self.link_down_ticks / n, limits.link_loss_pct, " %"),
            ("ECU safe mode", 100.0 * self.safe_mode_ticks / n, limits.safe_mode_pct, " %"),
            ("late", 100.0 * self.late_ticks / n, limits.late_pct, " %"),
            ("excess commands", 100.0 * self.excess_commands / n, limits.excess_pct, " %"),
        ]
        if own_clock and p99 is not None:
            checks.append(("answer latency p99", p99, limits.latency_ms, " ms"))
        over = [c for c in checks if c[1] > c[2]]
        figures = ", ".join(
            f"{name} {value:.2f}{unit} (limit {limit:g}{unit})"
            for name, value, limit, unit in over + [c for c in checks if c not in over]
        )
        figures += f"; stale {self.stale_ticks}, max age {self.max_age} ticks"
        return (False, f"FAIL: {figures}") if over else (True, f"PASS: {figures}")
