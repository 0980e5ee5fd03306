"""What racing costs a tick (``hstv-hil bench``): the lap timer and the automatic driver on a
recorded lap of the double lane change (30 cones), and a whole headless slalom lap."""

from __future__ import annotations

import time

import numpy as np

from hstv_hil.closedloop import controller_on
from hstv_hil.model.params import VehicleParams
from hstv_hil.race.driver import AutoDriver, AutoDriverConfig
from hstv_hil.race.runner import run_stint
from hstv_hil.race.timing import Footprint, LapTimer
from hstv_hil.scenarios.course import load_course


def bench_race(vehicle: VehicleParams) -> dict[str, float]:
    config, cal = controller_on(vehicle, "paper")
    driver = AutoDriverConfig()
    t0 = time.perf_counter()
    (lap,) = run_stint(vehicle, config, cal, config.law, load_course("slalom"), 1, driver)
    wall = time.perf_counter() - t0
    course = load_course("double-lane-change")
    n = 2000
    x = 25.0 + 0.0972 * np.arange(n)  # 35 km/h along the lane, through the coned sections
    timer, auto = LapTimer(course, Footprint.of(vehicle)), AutoDriver(course, driver)
    timer_ns, driver_ns = np.empty(n), np.empty(n)
    clock = time.perf_counter_ns
    for i in range(n):
        a = clock()
        timer.feed(i * 0.01, float(x[i]), 0.0, 0.0, 0.0, 0.0, 9.72)
        b = clock()
        auto.step(float(x[i]), 0.0, 0.0, 9.72, 0.0)
        driver_ns[i], timer_ns[i] = clock() - b, b - a
    return {
        "race_slalom_lap_s": round(lap.lap_time_s, 2),
        "race_slalom_lap_wall_s": round(wall, 3),
        "lap_timer_us_median": round(float(np.median(timer_ns)) / 1000, 1),
        "auto_driver_us_median": round(float(np.median(driver_ns)) / 1000, 1),
    }
