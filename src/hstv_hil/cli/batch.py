"""Batch commands: simulate, verify (stage 1, stage 2, curvature), fsm, bench."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil.closedloop import controller_on, mismatch_line, run_open_loop, run_scenario
from hstv_hil.config import ConfigError, shipped
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig, load_controller
from hstv_hil.control.fsm import mermaid
from hstv_hil.fmu.controller import FmuController, parse_link
from hstv_hil.model.params import RPM, VehicleParams, load_vehicle
from hstv_hil.model.plant import REAL_TIME, IntegratorSettings, Trajectory
from hstv_hil.model.state import A, S, T, U
from hstv_hil.scenarios.timetable import Scenario, load_scenario
from hstv_hil.signals import Fault, Mode

CSV_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("vx_m_s", "state", S.VX),
    ("vy_m_s", "state", S.VY),
    ("yaw_rate_rad_s", "state", S.WZ),
    ("x_m", "state", S.X),
    ("y_m", "state", S.Y),
    ("heading_rad", "state", S.THETA),
    ("engine_rad_s", "state", S.W_ICE),
    ("carrier_rad_s", "state", S.W_CAR),
    ("motor_rad_s", "state", S.W_M),
    ("pressure_pr_pa", "state", S.P_PR),
    ("pressure_ret_pa", "state", S.P_RET),
    ("swashplate", "state", S.E_P),
    ("drive_wheel_left_rad_s", "aux", A.W_DW_L),
    ("drive_wheel_right_rad_s", "aux", A.W_DW_R),
    ("ax_m_s2", "aux", A.AX),
    ("ay_m_s2", "aux", A.AY),
    ("fy_sum_n", "aux", A.FY_SUM),
    ("engine_torque_nm", "aux", A.T_ENGINE),
    ("clutch_torque_nm", "aux", A.T_CLUTCH),
    ("motor_torque_nm", "aux", A.T_MOTOR),
    ("engine_power_w", "aux", A.P_ENGINE),
    ("accelerator", "input", U.ACCEL),
    ("brake", "input", U.BRAKE),
    ("gearbox_brake", "input", U.GB_BRAKE),
    ("pump_h", "input", U.PUMP_H),
    ("gear_ratio", "input", U.GEAR_RATIO),
)


def _column(traj: Trajectory, kind: str, index: int) -> np.ndarray:
    if kind == "state":
        return traj.states[:, index]
    if kind == "aux":
        return traj.aux[:, index]
    inputs = traj.inputs[:, index]
    return np.append(inputs, inputs[-1])  # inputs are per step: hold the last one


def run_columns(
    traj: Trajectory, per_tick: dict[str, np.ndarray] | None = None
) -> dict[str, np.ndarray]:
    """A run as named columns, one value per time row; per-input channels hold their last."""
    cols = {"t_s": traj.t_s}
    cols.update({name: _column(traj, kind, idx) for name, kind, idx in CSV_COLUMNS})
    cols["curvature_actual_1_m"] = traj.curvature_actual()
    cols["curvature_theoretical_1_m"] = traj.curvature_theoretical()
    cols.update({k: np.append(v, v[-1]) for k, v in (per_tick or {}).items()})
    return cols


def write_csv(columns: dict[str, np.ndarray], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(
        path,
        np.column_stack(list(columns.values())),
        delimiter=",",
        header=",".join(columns),
        comments="",
        fmt="%.9g",
    )


def integrator_from(args: argparse.Namespace) -> IntegratorSettings:
    if args.fixed_substeps is not None:
        return IntegratorSettings(rtol=0.0, fixed_substeps=args.fixed_substeps)
    if not 0.0 < args.rtol <= 0.1:
        raise ConfigError(f"--rtol {args.rtol}: must be > 0 and <= 0.1")
    return dataclasses.replace(REAL_TIME, rtol=args.rtol)


def summary(
    vehicle: VehicleParams,
    scenario: Scenario,
    traj: Trajectory,
    wall_s: float,
    integrator: IntegratorSettings,
) -> str:
    st = traj.states
    speed = np.hypot(st[:, S.VX], st[:, S.VY]) * 3.6
    wz = np.abs(st[:, S.WZ])
    moving = speed > 3.0
    curv = np.abs(traj.curvature_actual())
    r_min = 1.0 / curv[moving].max() if moving.any() and curv[moving].max() > 1e-4 else math.inf
    p_all = st[:, [S.P_PR, S.P_RET]] / 1e6
    rpm = st[:, S.W_ICE] / RPM
    hy = vehicle.hydrostatics
    duration = traj.t_s[-1]
    sub, evals = traj.stats[:, T.SUBSTEPS], traj.stats[:, T.RHS_EVALS]
    capped = int(traj.stats[:, T.CAP_HIT].sum())
    stalls = int(traj.stats[:, T.STALLED].sum())
    lines = [
        f"{scenario.name} on {vehicle.name}: {duration:.1f} s in {traj.inputs.shape[0]} ticks "
        f"of 10 ms ({wall_s:.3f} s wall incl. any first-run compile)",
        f"  integrator     {integrator.describe()}; sub-steps per tick median "
        f"{np.median(sub):.0f}, max {sub.max():.0f}; derivative evaluations median "
        f"{np.median(evals):.0f}, p99 {np.percentile(evals, 99):.0f}"
        + (f"; CAP HIT in {capped} ticks" if capped else ""),
        f"  speed          min {speed.min():6.1f}  max {speed.max():6.1f}  final "
        f"{speed[-1]:6.1f} km/h",
        f"  yaw rate       max {wz.max():6.3f} rad/s; smallest turning radius above 3 km/h "
        f"{r_min:.1f} m",
        f"  lateral acc.   max {np.abs(traj.aux[:, A.AY]).max():6.2f} m/s^2",
        f"  engine         {rpm.min():6.0f} .. {rpm.max():6.0f} rpm"
        + (f"; STALLED {stalls} time(s) (restart: the starter)" if stalls else ""),
        f"  line pressure  {p_all.min():6.2f} .. {p_all.max():6.2f} MPa (charge "
        f"{hy.charge_pressure_pa / 1e6:g}, relief {hy.relief_pressure_pa / 1e6:g})",
        f"  final pose     x {st[-1, S.X]:.1f} m, y {st[-1, S.Y]:.1f} m, heading "
        f"{math.degrees(st[-1, S.THETA]):.1f} deg",
    ]
    return "\n".join(lines)


SET_FILES = ("vehicle", "soil", "controller", "scenario")


def parse_sets(items: list[str]) -> dict[str, dict[str, Any]]:
    """``--set NAME=VALUE`` by the sweeps' dotted names, per file (soil.* is the vehicle's
    soil table); VALUE read as a TOML value, else as a string."""
    out: dict[str, dict[str, Any]] = {"vehicle": {}, "controller": {}, "scenario": {}}
    for item in items:
        name, sep, text = item.partition("=")
        file, _, dotted = name.strip().partition(".")
        if not sep or file not in SET_FILES or not dotted:
            raise ConfigError(
                f"--set {item}: NAME=VALUE, NAME one of vehicle.<table>.<field>, soil.<field>, "
                "controller.<table>.<field>, scenario.<...>"
            )
        if file == "soil":
            file, dotted = "vehicle", f"soil.{dotted}"
        try:
            value: Any = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        out[file][dotted] = value
    return out


def controller_for(
    args: argparse.Namespace,
    vehicle: VehicleParams,
    strict: bool = False,
    overrides: Mapping[str, Any] | None = None,
) -> tuple[ControllerConfig, Calibration]:
    """The controller config and the calibration it runs with on this vehicle (--calibration,
    else the vehicle's own, else the config's). A calibration that does not fit the vehicle is
    refused where ``strict`` (verification), else reported in one warning line."""
    config, cal = controller_on(
        vehicle, args.controller_config, getattr(args, "calibration", None), overrides
    )
    line = mismatch_line(vehicle, cal)
    if line is not None:
        if strict:
            raise ConfigError(line)
        print(f"hstv-hil: warning: {line}", file=sys.stderr)
    return config, cal


def load_controller_checked(
    args: argparse.Namespace, vehicle: VehicleParams, overrides: Mapping[str, Any] | None = None
) -> Controller:
    return Controller(*controller_for(args, vehicle, overrides=overrides))


def controller_summary(channels: Mapping[str, np.ndarray]) -> list[str]:
    modes = channels["mode"].astype(int)
    shares = ", ".join(
        f"{m.label} {100 * np.mean(modes == m):.0f} %" for m in Mode if np.any(modes == m)
    )
    faults = sorted({Fault(int(f)).label for f in channels["fault"] if f})
    h = channels["pump_h_cmd"]
    return [
        f"  controller     modes: {shares}; faults: {', '.join(faults) or 'none'}",
        f"  pump command   {h.min():6.3f} .. {h.max():6.3f}; required curvature "
        f"{channels['curvature_req_1_m'].min():.4f} .. {channels['curvature_req_1_m'].max():.4f}"
        " 1/m",
    ]


def percent_printer(what: str) -> Callable[[int, int], None]:
    """A progress callback that prints every 10 % to stderr."""
    last = [-1]

    def progress(done: int, total: int) -> None:
        tenth = 10 * done // total
        if tenth != last[0]:
            last[0] = tenth
            end = "\n" if done == total else ""
            print(f"\r  {what}: {10 * tenth:3d} %", end=end, file=sys.stderr, flush=True)

    return progress


def cmd_simulate(args: argparse.Namespace) -> int:
    sets = parse_sets(args.set)
    vehicle = load_vehicle(args.vehicle, sets["vehicle"])
    scenario = load_scenario(args.scenario, sets["scenario"])
    if sets["controller"] and args.controller != "in-process":  # an FMU has its own
        raise ConfigError(
            "--set controller.*: the controller runs only with --controller in-process"
        )
    integrator = integrator_from(args)
    per_tick: dict[str, np.ndarray] | None = None
    t0 = time.perf_counter()
    if args.controller != "none":
        if not scenario.needs_controller:
            raise ConfigError(
                f"scenario {scenario.name!r} scripts the pump (pump_h): run it without "
                "--controller, or give it a steering_deg channel"
            )
        fmu = parse_link(args.controller)
        controller = (
            load_controller_checked(args, vehicle, sets["controller"])
            if fmu is None
            else FmuController(*fmu)
        )
        progress = percent_printer("closed loop") if scenario.duration_s >= 60.0 else None
        try:
            run = run_scenario(
                vehicle, controller, scenario, integrator, gyro=not args.no_gyro, progress=progress
            )
        finally:
            if isinstance(controller, FmuController):
                controller.close()
        traj, per_tick = run.trajectory, run.channels
    else:
        if scenario.needs_controller:
            raise ConfigError(
                f"scenario {scenario.name!r} steers with steering_deg: run it with a "
                "controller (--controller in-process)"
            )
        traj = run_open_loop(vehicle, scenario, integrator)
    wall = time.perf_counter() - t0
    if not np.isfinite(traj.states).all():
        print("hstv-hil: error: the simulation produced non-finite values", file=sys.stderr)
        return 1
    print(summary(vehicle, scenario, traj, wall, integrator))
    if per_tick is not None:
        print("\n".join(controller_summary(per_tick)))
    columns = run_columns(traj, per_tick)
    if args.out:
        write_csv(columns, args.out)
        print(f"  wrote {args.out} ({traj.t_s.shape[0]} rows, {len(columns)} columns)")
    if args.plot:
        from hstv_hil.verify.plots import plot_run

        plot_run(f"{scenario.name} on {vehicle.name}", columns, args.plot)
        print(f"  wrote {args.plot}")
    return 0


def cmd_fsm(args: argparse.Namespace) -> int:
    print(mermaid())
    if args.png:
        from hstv_hil.verify.plots import plot_fsm

        plot_fsm(args.png)
        print(f"wrote {args.png}", file=sys.stderr)
    return 0


def cmd_verify_stage1(args: argparse.Namespace) -> int:
    from hstv_hil.verify.stage1 import plot_stage1, run_all, summarise, targets

    if not (0.0 < args.rtol < 1e-3):
        raise ConfigError(f"--rtol {args.rtol}: must be > 0 and < 1e-3")
    if args.random is not None:
        return _verify_stage1_random(args)
    if args.random_vehicles:
        raise ConfigError("--random-vehicles goes with --random N")
    vehicle = load_vehicle(args.vehicle)
    config, cal = controller_for(args, vehicle, strict=True)
    names = shipped("scenarios") if args.all else [args.scenario]

    def say(done: int, total: int) -> None:
        print(f"  [{done}/{total}] scenarios done", file=sys.stderr, flush=True)

    results = run_all(vehicle, names, config, cal, args.rtol, args.workers, say)
    for result in results:
        png = args.plot_dir / f"stage1-{result.scenario}.png" if args.all else args.plot
        plot_stage1(result, png)
    out = {"vehicle": vehicle.name, **summarise([r.row() for r in results])}
    out["relief_pressure_pa"] = vehicle.hydrostatics.relief_pressure_pa
    out["plots"] = str(args.plot_dir if args.all else args.plot)
    return _stage1_verdict(out, targets(out), args.json, f"Stage 1 on {vehicle.name}", args.rtol)


def _stage1_verdict(
    out: dict[str, object],
    checks: dict[str, tuple[object, bool, str]],
    as_json: bool,
    title: str,
    rtol: float,
) -> int:
    """Print the stage-1 figures (JSON or a table) and return the exit code: 1 when any
    target is missed, naming which."""
    out["targets_met"] = {name: ok for name, (_, ok, _) in checks.items()}
    missed = [name for name, (_, ok, _) in checks.items() if not ok]
    out["targets_missed"] = missed
    if as_json:
        print(json.dumps(out))
    else:
        print(f"{title}: {out['integrator']} vs Radau rtol {rtol:g}")
        ladder = ", ".join(f"{r:g}" for r in out["scenarios"][0]["ladder_rtol"])  # type: ignore[index]
        print(f"  error = max |a - ref| / max(range(ref), floor); ladder: rtol {ladder}")
        print(
            f"  {'scenario':24s} {'vx':>8s} {'vy':>8s} {'wz':>8s} {'p':>8s} {'mirror':>8s} "
            f"{'p min':>6s} {'p max':>6s} {'sub max':>7s}  ladder (worst of vx, vy, wz)"
        )
        for row in out["scenarios"]:  # type: ignore[attr-defined]
            p = max(row["p_pr_rel_err"], row["p_ret_rel_err"])
            print(
                f"  {row['scenario']:24s} {row['vx_rel_err']:8.2e} {row['vy_rel_err']:8.2e} "
                f"{row['wz_rel_err']:8.2e} {p:8.2e} {row['mirror_rel_diff']:8.1e} "
                f"{row['pressure_min_pa'] / 1e6:6.2f} {row['pressure_max_pa'] / 1e6:6.2f} "
                f"{row['substeps_max_per_tick']:7d}  "
                + " ".join(f"{e:.1e}" for e in row["ladder_rel_err"])
                + ("" if all(row["targets_met"].values()) else "  FAILED")
            )
        for name, (value, ok, target) in checks.items():
            print(f"  {name:30s} {value!s:>12s}  {'met' if ok else 'MISSED'} ({target})")
        print(
            f"  derivative evaluations per tick: median {out['rhs_evals_median_per_tick']:g}, "
            f"p99 {out['rhs_evals_p99_per_tick']:g}, max {out['rhs_evals_max_per_tick']}"
        )
        if "plots" in out:
            print(f"  plots: {out['plots']}")
    if missed:
        print(f"hstv-hil: stage 1: targets missed: {', '.join(missed)}", file=sys.stderr)
        return 1
    return 0


def _verify_stage1_random(args: argparse.Namespace) -> int:
    from hstv_hil.verify.stage1 import (
        plot_stage1,
        random_cases,
        run_case,
        run_random,
        summarise,
        targets,
        worst_row,
        write_failures,
    )

    if args.random < 1 or args.random_vehicles < 0 or args.all:
        raise ConfigError("--random N needs N >= 1, --random-vehicles M >= 0, and no --all")
    if not 1.0 <= args.drive_seconds <= 120.0:
        raise ConfigError(f"--drive-seconds {args.drive_seconds}: must be in [1, 120]")
    vehicle = None if args.random_vehicles else load_vehicle(args.vehicle)
    cases = random_cases(
        args.random,
        args.seed,
        vehicle,
        args.random_vehicles,
        args.controller_config,
        args.drive_seconds,
    )
    rows = run_random(cases, args.workers, percent_printer(f"{len(cases)} random drives"))
    worst = worst_row(rows)
    out = summarise(rows)
    out["seed"] = args.seed
    out["random_vehicles"] = args.random_vehicles
    out["failures"] = write_failures(rows, cases, args.out)
    png = args.out / "stage1-worst.png"
    plot_stage1(run_case(cases[worst]), png)
    out["worst_case"] = {"drive_seed": cases[worst].drive_seed, "plot": str(png)}
    out["plots"] = str(png)
    title = f"Stage 1 on {len(rows)} random drives" + (
        f" ({args.random_vehicles} random vehicles)" if args.random_vehicles else ""
    )
    code = _stage1_verdict(out, targets(out), args.json, title, args.rtol)
    for command in out["failures"]:  # type: ignore[attr-defined]
        print(f"  reproduce: {command}", file=sys.stderr)
    return code


def cmd_verify_curvature(args: argparse.Namespace) -> int:
    from hstv_hil.verify.curvature import plot_curvature, run_curvature

    vehicle = load_vehicle(args.vehicle)
    config, cal = controller_for(args, vehicle, strict=True)
    _check_gears(vehicle, args.gears)
    result = run_curvature(
        vehicle,
        config,
        cal,
        progress=percent_printer("steady turns"),
        workers=args.workers,
        gyro=not args.no_gyro,
        envelope_gears=args.gears,
    )
    plot_curvature(result, args.plot)
    failures = result.failures()
    for line in failures:
        print(f"hstv-hil: verify curvature: FAIL {line}", file=sys.stderr)
    code = 1 if failures else 0
    if args.json:
        print(json.dumps({**result.to_json(), "plot": str(args.plot)}))
        return code
    print(f"Steady turns on {vehicle.name} (k in 1/m; k_theoretical from Eq. 1)")
    print(
        f"  {'gear':>4s} {'alpha':>6s} {'law':>15s} {'v m/s':>6s} {'k_req':>8s} "
        f"{'k_theor':>8s} {'k_act':>8s} {'act/req':>7s}"
    )
    for r in result.rows:
        if r.region != "gears":
            continue
        print(
            f"  {r.gear:>4s} {r.alpha_deg:6.2f} {r.law:>15s} {r.speed_mps:6.2f} {r.k_req:8.5f} "
            f"{r.k_theoretical:8.5f} {r.k_actual:8.5f} {r.k_actual / r.k_req:7.3f}"
            + ("" if r.steady else "  (not steady)")
        )
    envelope = sum(r.region != "gears" for r in result.rows)
    print(f"  and {envelope} turns over the envelope (--json lists them); max |k_act/k_req - 1|:")
    for k, v in result.summary().items():
        print(f"  {k:34s} {v:.4f}")
    print(f"  {'PASS' if code == 0 else 'FAIL'} (target {result.to_json()['target']})")
    print(f"  plot: {args.plot}")
    return code


def _check_gears(vehicle: VehicleParams, gears: tuple[str, ...] | None) -> None:
    known = (*vehicle.forward_gears, "R")
    for g in gears or ():
        if g not in known:
            raise ConfigError(f"--gears: {g!r} is not a gear that drives ({', '.join(known)})")


def cmd_verify_stage2(args: argparse.Namespace) -> int:
    from hstv_hil.verify.stage2 import plot_stage2, run_stage2

    vehicle = load_vehicle(args.vehicle)
    scenario = load_scenario(args.scenario)
    config, cal = controller_for(args, vehicle, strict=True)

    def say(text: str) -> None:
        print(f"  {text} ...", file=sys.stderr, flush=True)

    result = run_stage2(vehicle, config, cal, scenario, progress=say)
    plot_stage2(result, args.plot)
    errors = result.errors()
    if args.json:
        out = {
            **{k: round(v, 8) for k, v in errors.items()},
            "scenario": scenario.name,
            "reference": "the same controller in-process, lock-step",
            "link_stats": result.link_stats,
            "free_running_loop": result.free_loop,
            "plot": str(args.plot),
        }
        print(json.dumps(out))
        return 0
    print(f"Stage 2, {scenario.name}: controller behind the virtual CAN bus vs in-process")
    print(f"  {'signal':8s} {'lock-step':>10s} {'free-running':>13s}   (paper: vx 5 %, vy 3 %)")
    for name in ("vx", "vy"):
        print(
            f"  {name:8s} {100 * errors[f'{name}_rel_err']:9.4f}% "
            f"{100 * errors[f'{name}_rel_err_free']:12.4f}%"
        )
    fl = result.free_loop
    print(
        f"  free-running loop: lateness max {fl['lateness_us_max']} us, overruns "
        f"{fl['overruns']}, ECU safe-mode ticks {fl['ecu_safe_mode_ticks']}"
    )
    print(f"  plot: {args.plot}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from hstv_hil.verify.bench import bench_plant

    vehicle = load_vehicle(args.vehicle)
    if args.realtime:
        from hstv_hil.verify.realtime_bench import bench_realtime

        if not 1.0 <= args.seconds <= 3600.0:
            raise ConfigError(f"--seconds {args.seconds}: must be in [1, 3600]")
        result: Mapping[str, object] = bench_realtime(vehicle, args.seconds)
    else:
        if args.steps < 100:
            raise ConfigError(f"--steps {args.steps}: must be >= 100")
        from hstv_hil.race.bench import bench_race
        from hstv_hil.sweep.bench import bench_sweep

        plant = bench_plant(vehicle, load_scenario("s-manoeuvre"), steps=args.steps)
        tick_us = plant["plant_tick_us_median"]
        assert isinstance(tick_us, float)
        result = {**plant, **bench_race(vehicle), **bench_sweep(tick_us), **_bench_xcp()}
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"  {k:36s} {v}")
    return 0


def _bench_xcp() -> Mapping[str, object]:
    """XCP's figures, or why there are none (no C compiler: no SIL ECU to measure)."""
    from hstv_hil.firmware.build import load

    try:
        load()
    except ConfigError as exc:
        return {"xcp_bench": f"skipped: {exc}"}
    from hstv_hil.verify.xcp_bench import bench_xcp

    return bench_xcp()


def cmd_calibrate(args: argparse.Namespace) -> int:
    from hstv_hil.verify.calibrate import fit_calibration, fit_slip_map, forced, write_calibration
    from hstv_hil.verify.envelope import LATERAL_FRACTION

    vehicle = load_vehicle(args.vehicle)
    config, _ = load_controller(args.controller_config)
    progress = percent_printer("steady turns")
    if not args.fit_slip and (args.gears or args.lateral_fraction is not None):
        raise ConfigError("--gears and --lateral-fraction shape the slip map: add --fit-slip")
    if args.fit_slip:
        _check_gears(vehicle, args.gears)
        fraction = LATERAL_FRACTION if args.lateral_fraction is None else args.lateral_fraction
        if not 0 < fraction <= 1:
            raise ConfigError(f"--lateral-fraction {fraction}: need 0 < f <= 1")
        fit = fit_slip_map(vehicle, config, progress, args.workers, _say, fraction, args.gears)
    else:
        fit = fit_calibration(vehicle, config, progress, args.workers)
    failures = fit.failures()
    written = not failures or args.force
    if failures and args.force:
        fit = forced(fit)
    if written:
        write_calibration(fit, args.out)
    info = fit.to_json()
    for line in failures:
        print(f"hstv-hil: the slip map misses its target {line}", file=sys.stderr)
    if failures:
        what = "written, marked forced (--force)" if written else "not written (--force writes it)"
        print(f"hstv-hil: {args.out} {what}", file=sys.stderr)
    code = 1 if failures else 0
    if args.json:
        print(json.dumps({**info, "out": str(args.out), "written": written}))
        return code
    print(
        f"{'wrote' if written else 'fitted (not written)'} {args.out}: calibration of "
        f"{vehicle.name}, slip correction "
        f"{info['slip_correction']} (median of {info['turns']} steady turns, "
        f"{info['slip_factor_min']} .. {info['slip_factor_max']})"
        + ("" if fit.all_steady else "; some turns were not steady")
    )
    if "slip_map" in info:
        m = info["slip_map"]
        print(
            f"  slip map: gears {', '.join(m['gears'])}, {m['points']} points, correction "
            f"{m['correction_min']} .. {m['correction_max']}; max |k_act/k_req - 1| "
            f"{m['grid_max_rel_dev']} at the points, {m['between_max_rel_dev']} between them, "
            f"{m['steady_fraction']:.0%} of the turns steady"
        )
    return code


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)
