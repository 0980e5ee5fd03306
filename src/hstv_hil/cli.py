"""`hstv-hil` command line: simulate, verify, bench."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hstv_hil import __version__
from hstv_hil.config import ConfigError
from hstv_hil.model.params import RPM, VehicleParams, load_vehicle
from hstv_hil.model.plant import Trajectory, check_dt, initial_state_vector, simulate
from hstv_hil.model.state import A, S, U
from hstv_hil.scenarios.timetable import Scenario, load_scenario, step_inputs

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


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hstv-hil",
        description="Real-time HIL simulator of a high-speed tracked vehicle's curvilinear motion.",
    )
    p.add_argument("--version", action="version", version=f"hstv-hil {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser("simulate", help="run a scenario in batch and summarise it")
    sim.add_argument("scenario", help="scenario name (configs/scenarios) or a .toml path")
    sim.add_argument("--vehicle", default="hstv-18t", help="vehicle name or .toml path")
    sim.add_argument("--dt", type=float, default=0.01, help="integration step, s (0.01)")
    sim.add_argument("--out", type=Path, help="write the time series as CSV")

    ver = sub.add_parser("verify", help="verification against references (paper stage 1)")
    ver_sub = ver.add_subparsers(dest="stage", required=True, metavar="STAGE")
    s1 = ver_sub.add_parser("stage1", help="dt 0.01 s vs 0.005 s vs Radau, S-manoeuvre")
    s1.add_argument("--vehicle", default="hstv-18t")
    s1.add_argument("--scenario", default="s-manoeuvre")
    s1.add_argument("--rtol", type=float, default=1e-8, help="reference tolerance (1e-8)")
    s1.add_argument("--plot", type=Path, default=Path("stage1.png"), help="PNG (stage1.png)")
    s1.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    bench = sub.add_parser("bench", help="time the plant step and the batch real-time factor")
    bench.add_argument("--vehicle", default="hstv-18t")
    bench.add_argument("--steps", type=int, default=20000, help="steps timed (20000)")
    bench.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    return p


def _column(traj: Trajectory, kind: str, index: int) -> np.ndarray:
    if kind == "state":
        return traj.states[:, index]
    if kind == "aux":
        return traj.aux[:, index]
    inputs = traj.inputs[:, index]
    return np.append(inputs, inputs[-1])  # inputs are per step: hold the last one


def write_csv(traj: Trajectory, path: Path) -> int:
    names = [
        "t_s",
        *(c[0] for c in CSV_COLUMNS),
        "curvature_actual_1_m",
        "curvature_theoretical_1_m",
    ]
    cols = [
        traj.t_s,
        *(_column(traj, kind, idx) for _n, kind, idx in CSV_COLUMNS),
        traj.curvature_actual(),
        traj.curvature_theoretical(),
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(
        path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.9g"
    )
    return len(names)


def summary(
    vehicle: VehicleParams, scenario: Scenario, traj: Trajectory, wall_s: float, dt: float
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
    lines = [
        f"{scenario.name} on {vehicle.name}: {duration:.1f} s at dt {dt:g} s "
        f"({traj.inputs.shape[0]} steps, {wall_s:.3f} s wall incl. any first-run compile)",
        f"  speed          min {speed.min():6.1f}  max {speed.max():6.1f}  final "
        f"{speed[-1]:6.1f} km/h",
        f"  yaw rate       max {wz.max():6.3f} rad/s; smallest turning radius above 3 km/h "
        f"{r_min:.1f} m",
        f"  lateral acc.   max {np.abs(traj.aux[:, A.AY]).max():6.2f} m/s^2",
        f"  engine         {rpm.min():6.0f} .. {rpm.max():6.0f} rpm",
        f"  line pressure  {p_all.min():6.2f} .. {p_all.max():6.2f} MPa (charge "
        f"{hy.charge_pressure_pa / 1e6:g}, relief {hy.relief_pressure_pa / 1e6:g})",
        f"  final pose     x {st[-1, S.X]:.1f} m, y {st[-1, S.Y]:.1f} m, heading "
        f"{math.degrees(st[-1, S.THETA]):.1f} deg",
    ]
    return "\n".join(lines)


def cmd_simulate(args: argparse.Namespace) -> int:
    check_dt(args.dt)
    vehicle = load_vehicle(args.vehicle)
    scenario = load_scenario(args.scenario)
    inputs = step_inputs(scenario.tick_inputs(vehicle), args.dt)
    x0 = initial_state_vector(vehicle, scenario.initial_state())
    t0 = time.perf_counter()
    traj = simulate(vehicle, x0, inputs, args.dt)
    wall = time.perf_counter() - t0
    if not np.isfinite(traj.states).all():
        print("hstv-hil: error: the simulation produced non-finite values", file=sys.stderr)
        return 1
    print(summary(vehicle, scenario, traj, wall, args.dt))
    if args.out:
        n_cols = write_csv(traj, args.out)
        print(f"  wrote {args.out} ({traj.t_s.shape[0]} rows, {n_cols} columns)")
    return 0


def cmd_verify_stage1(args: argparse.Namespace) -> int:
    from hstv_hil.verify.stage1 import plot_stage1, run_stage1

    vehicle = load_vehicle(args.vehicle)
    scenario = load_scenario(args.scenario)
    if not (0.0 < args.rtol < 1e-3):
        raise ConfigError(f"--rtol {args.rtol}: must be > 0 and < 1e-3")
    last = [-1]

    def progress(done: int, total: int) -> None:
        pct = 100 * done // total
        if pct // 10 != last[0]:
            last[0] = pct // 10
            print(
                f"\r  reference (Radau, rtol {args.rtol:g}): {pct:3d} %",
                end="",
                file=sys.stderr,
                flush=True,
            )

    result = run_stage1(vehicle, scenario, rtol=args.rtol, progress=progress)
    print(file=sys.stderr)
    plot_stage1(result, args.plot)
    errors = result.errors()
    if args.json:
        out = {
            **{k: round(v, 8) for k, v in errors.items()},
            "scenario": scenario.name,
            "vehicle": vehicle.name,
            "reference": f"scipy Radau rtol {args.rtol:g}, atol rtol*state scale",
            "wall_s": {k: round(v, 3) for k, v in result.wall_s.items()},
            "plot": str(args.plot),
        }
        print(json.dumps(out))
        return 0
    print(f"Stage 1, {scenario.name} on {vehicle.name} (max |error| / max |reference|)")
    print(
        f"  {'signal':8s} {'0.01 s vs Radau':>16s} {'0.01 s vs 0.005 s':>18s} "
        f"{'0.005 s vs Radau':>17s}"
    )
    for name in ("vx", "vy", "wz"):
        print(
            f"  {name:8s} {100 * errors[f'{name}_rel_err']:15.4f}% "
            f"{100 * errors[f'{name}_rel_err_vs_half_step']:17.4f}% "
            f"{100 * errors[f'{name}_rel_err_half_step_vs_reference']:16.4f}%"
        )
    print(f"  plot: {args.plot}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from hstv_hil.verify.bench import bench_plant

    if args.steps < 100:
        raise ConfigError(f"--steps {args.steps}: must be >= 100")
    vehicle = load_vehicle(args.vehicle)
    result = bench_plant(vehicle, load_scenario("s-manoeuvre"), steps=args.steps)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"  {k:36s} {v}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "simulate":
            return cmd_simulate(args)
        if args.command == "verify":
            return cmd_verify_stage1(args)
        return cmd_bench(args)
    except ConfigError as exc:
        print(f"hstv-hil: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"hstv-hil: error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hstv-hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
