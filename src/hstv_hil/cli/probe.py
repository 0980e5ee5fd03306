"""``hstv-hil hil --probe``: is the ECU answering? Neutral sensor sets (vehicle at rest in N,
engine at idle, wheel centred) every 10 ms on the wall clock until the first answer or the
wait runs out, then one second more to time the answers: a check of the wiring, bitrate,
channel and echo before a full run. Exit 0 when that second passes the link's limits (as
``hil`` judges a run), 1 otherwise, with what to look at."""

from __future__ import annotations

import math
import time

from hstv_hil.canbus.bus import BusConfig, open_bus
from hstv_hil.canbus.codec import TICK_S
from hstv_hil.canbus.limits import LinkLimits
from hstv_hil.canbus.linkstats import LinkPolicy, LinkStats
from hstv_hil.canbus.nodes import CanLink
from hstv_hil.signals import Measurements

PROBE_WAIT_S = 2.0  # for the first answer
PROBE_TIMED_TICKS = 100  # answers timed after it (1 s)
NO_ANSWER = (
    "FAIL: no ECU answered in {wait:.0f} s ({sets} sensor sets sent on {where}): check that "
    "the ECU runs and is on this bus, the bitrate ({bitrate} bit/s on both ends), the "
    "termination (120 ohm at each end), the channel name, and that it answers the SIM_* "
    "frames with ECU_Command (docs/can-interface.md); `hstv-hil doctor` checks the driver"
)


def probe(
    config: BusConfig, policy: LinkPolicy, limits: LinkLimits, idle_rad_s: float
) -> tuple[bool, list[str]]:
    """The verdict and the report's lines."""
    link = CanLink(open_bus(config), lockstep=True, policy=policy)
    sensors = Measurements(engine_rad_s=idle_rad_s)
    start = time.monotonic()
    first_s: float | None = None
    tick = timed_from = 0
    try:
        while first_s is None or tick - timed_from < PROBE_TIMED_TICKS:
            time.sleep(max(start + tick * TICK_S - time.monotonic(), 0.0))
            link.step(sensors, tick * TICK_S)
            tick += 1
            if first_s is None and link.stats.commands:
                first_s, timed_from = time.monotonic() - start, tick
                link.stats = LinkStats()  # time the answers after the first only
            elif first_s is None and time.monotonic() - start > PROBE_WAIT_S:
                where = f"{config.interface} {config.channel}"
                return False, [
                    NO_ANSWER.format(
                        wait=PROBE_WAIT_S, sets=tick, where=where, bitrate=config.bitrate
                    )
                ]
    finally:
        link.bus.shutdown()
    st, got = link.stats, link.received
    lat = st.latency_ms()
    ok, verdict = st.verdict(limits, own_clock=True)
    return ok, [
        f"ECU answered after {first_s * 1000:.0f} ms; then {st.commands} answers to {st.ticks} "
        f"sets in {st.ticks * TICK_S:.0f} s",
        f"answer latency p50 {lat['answer_latency_ms_p50']} / p99 {lat['answer_latency_ms_p99']} "
        f"/ max {lat['answer_latency_ms_max']} ms; unanswered {st.unanswered_ticks}, excess "
        f"{st.excess_commands}; the ECU says mode {got.mode.label}, fault {got.fault.label}",
        verdict,
    ]


def idle_rad_s(idle_rpm: float) -> float:
    return idle_rpm * math.pi / 30.0
