"""What a sweep case costs (``hstv-hil bench``): the first cases of the steady-turns sweep
run on the C core (the compiled loop) and on the Python controller, alternately, so that
the machine's drift falls on both alike."""

from __future__ import annotations

import time

import numpy as np

from hstv_hil.config import ConfigError
from hstv_hil.scenarios.timetable import CONTROL_TICK_S
from hstv_hil.sweep.cases import run_case
from hstv_hil.sweep.spec import load_spec

SPEC = "steady-turns"
CASES = 12


def bench_sweep(plant_tick_us: float, cases: int = CASES) -> dict[str, float | int | str | None]:
    """Runs per second of each core, the C core's speed-up, and its cost per tick (the
    whole case, set-up and figures included, over its ticks) against the plant's own."""
    chosen = load_spec(SPEC).cases()[:cases]
    try:
        run_case({**chosen[0], "core": "c"})  # compiled and cached before timing
        cores: tuple[str, ...] = ("python", "c")
    except ConfigError:  # no C compiler here
        cores = ("python",)
    compiled = "c" in cores
    wall = dict.fromkeys(cores, 0.0)
    per_tick: list[float] = []
    for case in chosen:
        for core in cores:
            t0 = time.perf_counter()
            run_case({**case, "core": core})
            dt = time.perf_counter() - t0
            wall[core] += dt
            if core == "c":
                per_tick.append(dt / round(float(case["duration_s"]) / CONTROL_TICK_S))
    out: dict[str, float | int | str | None] = {
        "batch_spec": SPEC,
        "batch_cases": len(chosen),
        "batch_runs_per_s_python": round(len(chosen) / wall["python"], 2),
        "batch_runs_per_s_c": None,
        "batch_speedup_c_over_python": None,
        "batch_tick_us_median": None,
        "batch_over_plant_tick_ratio": None,
    }
    if compiled:
        out["batch_runs_per_s_c"] = round(len(chosen) / wall["c"], 2)
        out["batch_speedup_c_over_python"] = round(wall["python"] / wall["c"], 2)
        tick_us = float(np.median(per_tick)) * 1e6
        out["batch_tick_us_median"] = round(tick_us, 2)
        out["batch_over_plant_tick_ratio"] = round(tick_us / plant_tick_us, 2)
    return out
