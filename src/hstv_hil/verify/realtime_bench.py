"""``hstv-hil bench --realtime``: the full 100 Hz tick on the wall clock, quiet and loaded."""

from __future__ import annotations

import threading
import time
from typing import Any

from hstv_hil.closedloop import DriverControls, controller_on
from hstv_hil.control.controller import Controller
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState
from hstv_hil.realtime.clock import PacingConfig
from hstv_hil.realtime.session import LoopStats, Session


def _hog(stop: threading.Event) -> None:
    """Pure-Python busy work: holds the GIL as much as the interpreter lets it."""
    x = 0
    while not stop.is_set():
        for _ in range(1000):
            x += 1


def _run(vehicle: VehicleParams, seconds: float, loaded: bool, pacing: PacingConfig) -> LoopStats:
    config, cal = controller_on(vehicle, "paper")
    gear = vehicle.gear_for_speed(30 / 3.6)
    session = Session(
        vehicle,
        Controller(config, cal),
        pacing=pacing,
        initial=InitialState(speed_m_s=30 / 3.6, gear=gear),
    )
    session.set_driver(
        DriverControls(steering_angle_deg=15.0, target_speed_m_s=30 / 3.6, gear=gear)
    )
    stop = threading.Event()
    hog = threading.Thread(target=_hog, args=(stop,), daemon=True)
    if loaded:
        hog.start()
    try:
        with session:
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                time.sleep(0.1)
                session.read_since(max(session.seq - 10, 0))  # a reader, as the GUI is
    finally:
        stop.set()
    return session.stats()


def bench_realtime(vehicle: VehicleParams, seconds: float) -> dict[str, Any]:
    """Plant + in-process controller at 100 Hz, turning at 30 km/h in 3rd gear; then the same
    with a CPU-hogging Python thread in the process (``_loaded`` keys)."""
    pacing = PacingConfig()
    out: dict[str, Any] = {"seconds": seconds, "link": "in-process"}
    for loaded, suffix in ((False, ""), (True, "_loaded")):
        st = _run(vehicle, seconds, loaded, pacing)
        out.update(
            {
                f"lateness_us_p50{suffix}": st.lateness.lateness_us_p50,
                f"lateness_us_p99{suffix}": st.lateness.lateness_us_p99,
                f"lateness_us_max{suffix}": st.lateness.lateness_us_max,
                f"overruns{suffix}": st.lateness.overruns,
                f"late_ticks{suffix}": st.lateness.late,
                f"tick_us_median{suffix}": st.tick_us_median,
                f"tick_us_p99{suffix}": st.tick_us_p99,
                f"ticks{suffix}": st.ticks,
            }
        )
        out["sched_fifo"], out["timer_slack"] = st.sched_fifo, st.timer_slack
    out["late_bound_us"] = pacing.late_bound_s * 1e6
    out["gil_switch_interval_us"] = pacing.gil_switch_interval_s * 1e6
    return out
