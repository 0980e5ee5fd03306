"""Benchmarks: plant step, controller step, one tick's CAN traffic, batch real-time factor
(``hstv-hil bench``)."""

from __future__ import annotations

import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Any

import can
import numpy as np

from hstv_hil.canbus.codec import DRIVER, GYRO, WHEELS, Codec, RxCounters
from hstv_hil.closedloop import ClosedLoop, controller_on, driver_at, run_any, run_open_loop
from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.model import _kernels
from hstv_hil.model.params import VehicleParams, pack, to_kernel
from hstv_hil.model.plant import (
    ActuatorCommand,
    DriverInput,
    InitialState,
    Plant,
    initial_state_vector,
    simulate,
)
from hstv_hil.model.state import N_INPUT, T, U
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, Scenario, load_scenario
from hstv_hil.signals import Command, CommandSource, Measurements, Mode
from hstv_hil.verify.stage1 import random_cases


def _percentiles_us(samples_ns: np.ndarray) -> tuple[float, float]:
    us = samples_ns / 1000.0
    return float(np.median(us)), float(np.percentile(us, 99))


def bench_controller(
    params: VehicleParams, steps: int
) -> tuple[float, float, float | None, float | None]:
    """Median and p99 of ``Controller.step`` (us), replaying the measurements of a closed-loop
    S-manoeuvre (turning, straight and transitions, the paper's law with curvature feedback);
    and the medians of the C core's step on the same measurements through its Python call
    (``SilController.step``: struct in, Command out) and of the same core exported as an FMU
    (``FmuController.step``, fmpy), in alternate steps of the same run (None where no C
    compiler builds them)."""
    config, cal = controller_on(params, "curvature-feedback")
    scenario = load_scenario("s-manoeuvre-steering")
    loop = ClosedLoop(params, Controller(config, cal))
    loop.reset(scenario.initial_state(params))
    timeline = scenario.driver_timeline(params)
    recorded = [loop.tick(driver_at(timeline, i))[0] for i in range(timeline.t_s.shape[0])]
    controller = Controller(config, cal)
    sil = _sil_controller(config, cal)
    with tempfile.TemporaryDirectory() as tmp:
        fmu = _fmu_controller(config, cal, Path(tmp)) if sil is not None else None
        timed = [s for s in (controller, sil, fmu) if s is not None]
        samples = np.empty((len(timed), steps), dtype=np.int64)
        clock = time.perf_counter_ns
        n = len(recorded)
        try:
            for k in range(steps):
                m, t = recorded[k % n], (k % n) * CONTROL_TICK_S
                for j, source in enumerate(timed):
                    if k % n == 0:
                        source.reset()
                    t0 = clock()
                    source.step(m, t)
                    samples[j, k] = clock() - t0
        finally:
            if fmu is not None:
                fmu.close()
    med, p99 = _percentiles_us(samples[0])
    others = [_percentiles_us(samples[j])[0] for j in range(1, len(timed))] + [None, None]
    return med, p99, others[0], others[1]


def _fmu_controller(config: ControllerConfig, cal: Calibration, tmp: Path) -> Any:
    from hstv_hil.firmware.fmu import write_fmu
    from hstv_hil.fmu.controller import FmuController

    try:
        return FmuController(write_fmu(tmp / "bench.fmu", config, cal, "bench"))
    except ConfigError:
        return None


def _sil_controller(config: ControllerConfig, cal: Calibration) -> CommandSource | None:
    try:
        from hstv_hil.firmware.sil import SilController

        return SilController(config, cal)
    except ConfigError:  # no C compiler here
        return None


def bench_can(steps: int) -> tuple[float, float, float]:
    """Median and p99 (us) of one tick's CAN traffic on python-can's virtual bus, both ends in
    this thread: encode + send the three sensor frames, receive + check + decode them on the
    ECU's bus, encode + send the command, receive + check + decode it on the simulator's; and
    the median of the same four frames through the bus alone (prebuilt, no codec), timed in
    alternate ticks of the same run so that the machine's drift falls on both alike."""
    codec = Codec()
    sim_bus = can.Bus(interface="virtual", channel="hstv-bench")
    ecu_bus = can.Bus(interface="virtual", channel="hstv-bench")
    sim_rx, ecu_rx = RxCounters(), RxCounters()
    m = Measurements(
        steering_angle_deg=12.5,
        gear="3",
        accelerator=0.5,
        wheel_left_rad_s=26.1,
        wheel_right_rad_s=28.3,
        engine_rad_s=183.0,
        yaw_rate_rad_s=0.12,
    )
    command = Command(pump_h=0.21, mode=Mode.TRN_DEFAULT, curvature_req_1_m=0.02)
    raw_sensors = codec.encode_measurements(m, 0)
    raw_command = codec.encode_command(command, 0, 0)
    samples = np.empty(steps, dtype=np.int64)
    raw = np.empty(steps, dtype=np.int64)
    clock = time.perf_counter_ns
    try:
        for k in range(steps):
            t0 = clock()
            for frame in codec.encode_measurements(m, k):
                sim_bus.send(frame)
            parts = {}
            for _ in range(3):
                received = ecu_bus.recv(1.0)
                checked = codec.check(received, ecu_rx) if received is not None else None
                assert checked is not None
                parts[checked[0]] = checked[1]
            codec.measurements(parts[DRIVER], parts[WHEELS], parts[GYRO])
            ecu_bus.send(codec.encode_command(command, k, k))
            answer = sim_bus.recv(1.0)
            reply = codec.check(answer, sim_rx) if answer is not None else None
            assert reply is not None
            codec.command(reply[1])
            samples[k] = clock() - t0
            t0 = clock()
            for frame in raw_sensors:
                sim_bus.send(frame)
            for _ in range(3):
                assert ecu_bus.recv(1.0) is not None
            ecu_bus.send(raw_command)
            assert sim_bus.recv(1.0) is not None
            raw[k] = clock() - t0
    finally:
        sim_bus.shutdown()
        ecu_bus.shutdown()
    med, p99 = _percentiles_us(samples[steps // 10 :])
    return med, p99, _percentiles_us(raw[steps // 10 :])[0]


STIFF_SCENARIOS = ("bang-bang-steer", "pivot-breakaway", "reverse-at-speed", "brake-full-pump")


def bench_rhs(params: VehicleParams, repeats: int = 20000) -> float:
    """Median cost (us) of one derivative evaluation, in batches of 100 inside numba."""
    gear = params.gear_for_speed(30 / 3.6)
    x = initial_state_vector(params, InitialState(speed_m_s=30 / 3.6, gear=gear))
    u = np.zeros(N_INPUT)
    u[U.ACCEL], u[U.PUMP_H], u[U.ENGINE_ON] = 0.5, 0.25, 1.0
    u[U.GEAR_RATIO] = params.gear_ratio(gear)
    pv = pack(to_kernel(params))
    batch = 100
    _kernels.evaluate_many(x, u, pv, 10)
    samples = np.empty(repeats // batch)
    clock = time.perf_counter_ns
    for k in range(samples.shape[0]):
        t0 = clock()
        _kernels.evaluate_many(x, u, pv, batch)
        samples[k] = (clock() - t0) / batch
    return float(np.median(samples)) / 1000.0


RANDOM_DRIVES = 10


def _random_drive_evals(n: int) -> np.ndarray:
    """Derivative evaluations of every tick of n generated closed-loop drives (15 s) on
    vehicles drawn from the box (``verify stage1 --random n --random-vehicles n``'s set)."""
    out = []
    for case in random_cases(n, 0, None, n):
        vehicle, drive = case.build()
        config, cal = controller_on(vehicle, case.controller)
        out.append(run_any(vehicle, drive, Controller(config, cal)).stats[:, T.RHS_EVALS])
    return np.concatenate(out)


def bench_plant(
    params: VehicleParams, scenario: Scenario, steps: int = 20000, warmup: int = 2000
) -> dict[str, float | int | str | None]:
    """Time ``Plant.advance`` (the kernel tick as the loop calls it) and ``Plant.step``
    (with its outputs object) one call at a time, turning at 30 km/h in the gear for it; count
    the derivative evaluations per tick on the scenario and on the stiff scenarios."""
    plant = Plant(params, CONTROL_TICK_S)
    gear = params.gear_for_speed(30 / 3.6)
    driver = DriverInput(accelerator=0.52, gear=gear)
    command = ActuatorCommand(pump_h=0.25)
    plant.reset(InitialState(speed_m_s=30 / 3.6, gear=gear))
    plant.set_inputs(command, driver)
    for _ in range(warmup):
        plant.advance()
    advance = np.empty(steps, dtype=np.int64)
    clock = time.perf_counter_ns
    for k in range(steps):
        t0 = clock()
        plant.advance()
        advance[k] = clock() - t0
    with_outputs = np.empty(steps // 4, dtype=np.int64)
    for k in range(with_outputs.shape[0]):
        t0 = clock()
        plant.step(command, driver)
        with_outputs[k] = clock() - t0

    driven = run_open_loop(params, scenario)  # the scenario as a user runs it, tick by tick
    x0, inputs = driven.states[0], driven.inputs
    tick_ns = np.empty((3, inputs.shape[0]), dtype=np.int64)
    replay = Plant(params, CONTROL_TICK_S)
    for r in range(tick_ns.shape[0]):
        replay.reset(scenario.initial_state(params))
        for k in range(inputs.shape[0]):
            replay.set_input_vector(inputs[k])
            t0 = clock()
            replay.advance()
            tick_ns[r, k] = clock() - t0
    ticks_us = float(np.median(tick_ns)) / 1000.0
    simulate(params, x0, inputs[:10], replay_engine=True)  # compiled already; warm caches
    start = time.perf_counter()
    repeats = 5
    for _ in range(repeats):
        traj = simulate(params, x0, inputs, replay_engine=True)
    batch_wall = (time.perf_counter() - start) / repeats
    evals = traj.stats[:, T.RHS_EVALS]
    stiff = np.concatenate(
        [run_open_loop(params, load_scenario(n)).stats[:, T.RHS_EVALS] for n in STIFF_SCENARIOS]
    )
    random_evals = _random_drive_evals(RANDOM_DRIVES)
    rhs_us = bench_rhs(params)
    ctrl_med, ctrl_p99, sil_med, fmu_med = bench_controller(params, steps)
    can_med, can_p99, can_raw = bench_can(max(steps // 4, 100))
    med, p99 = _percentiles_us(advance)
    med_out, p99_out = _percentiles_us(with_outputs)
    return {
        "rhs_eval_us_median": round(rhs_us, 3),
        "plant_tick_us_median": round(ticks_us, 2),
        "plant_tick_rhs_evals_median": round(ticks_us / rhs_us, 1),
        "plant_tick_rhs_evals_counted_median": float(np.median(evals)),
        "plant_tick_rhs_evals_p99_stiff": float(np.percentile(stiff, 99)),
        "plant_tick_rhs_evals_max_stiff": float(stiff.max()),
        "stiff_scenarios": ",".join(STIFF_SCENARIOS),
        "plant_tick_rhs_evals_median_random": float(np.median(random_evals)),
        "plant_tick_rhs_evals_p99_random": float(np.percentile(random_evals, 99)),
        "plant_tick_rhs_evals_max_random": float(random_evals.max()),
        "random_drives": RANDOM_DRIVES,
        "plant_step_us_median": round(med, 2),
        "plant_step_us_p99": round(p99, 2),
        "plant_step_us_max": round(float(advance.max()) / 1000.0, 2),
        "plant_step_with_outputs_us_median": round(med_out, 2),
        "plant_step_with_outputs_us_p99": round(p99_out, 2),
        "controller_step_us_median": round(ctrl_med, 2),
        "controller_step_us_p99": round(ctrl_p99, 2),
        "sil_controller_step_us_median": None if sil_med is None else round(sil_med, 2),
        "sil_over_python_step_ratio": None if sil_med is None else round(sil_med / ctrl_med, 3),
        "fmu_controller_step_us_median": None if fmu_med is None else round(fmu_med, 2),
        "fmu_over_c_step_ratio": None
        if fmu_med is None or sil_med is None
        else round(fmu_med / sil_med, 3),
        "can_tick_us_median": round(can_med, 2),
        "can_tick_us_p99": round(can_p99, 2),
        "can_raw_roundtrip_us_median": round(can_raw, 2),
        "can_tick_over_raw_ratio": round(can_med / can_raw, 2),
        "realtime_factor": round(scenario.duration_s / batch_wall, 1),
        "batch_scenario": scenario.name,
        "batch_wall_s": round(batch_wall, 4),
        "steps_timed": steps,
        "tick_s": CONTROL_TICK_S,
        "cpu_count": os.cpu_count() or 0,
        "machine": platform.machine(),
        "python": platform.python_version(),
    }
