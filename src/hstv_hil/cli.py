"""`hstv-hil` command line: simulate, verify (stage1, curvature), bench."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hstv_hil import __version__
from hstv_hil.closedloop import calibration_mismatches, run_scenario
from hstv_hil.config import ConfigError
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.control.fsm import mermaid
from hstv_hil.model.params import RPM, VehicleParams, load_vehicle
from hstv_hil.model.plant import Trajectory, check_dt, initial_state_vector, simulate
from hstv_hil.model.state import A, S, U
from hstv_hil.realtime import LINKS
from hstv_hil.scenarios.timetable import Scenario, load_scenario, step_inputs
from hstv_hil.signals import Fault, Mode

if TYPE_CHECKING:
    from hstv_hil.canbus.bus import BusConfig
    from hstv_hil.realtime.clock import PacingConfig
    from hstv_hil.realtime.session import Session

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
    sim.add_argument("--plot", type=Path, help="write a PNG of path, inputs and curvature")
    sim.add_argument(
        "--controller",
        choices=("none", "in-process"),
        default="none",
        help="none: the scenario scripts the pump (open loop); in-process: the controller "
        "turns the scenario's steering angle into the pump command (lock-step, 10 ms)",
    )
    _controller_options(sim)
    sim.add_argument("--no-gyro", action="store_true", help="the vehicle has no yaw-rate gyro")

    ver = sub.add_parser("verify", help="verification against references (paper stage 1)")
    ver_sub = ver.add_subparsers(dest="stage", required=True, metavar="STAGE")
    s1 = ver_sub.add_parser("stage1", help="dt 0.01 s vs 0.005 s vs Radau, S-manoeuvre")
    s1.add_argument("--vehicle", default="hstv-18t")
    s1.add_argument("--scenario", default="s-manoeuvre")
    s1.add_argument("--rtol", type=float, default=1e-8, help="reference tolerance (1e-8)")
    s1.add_argument("--plot", type=Path, default=Path("stage1.png"), help="PNG (stage1.png)")
    s1.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    s2 = ver_sub.add_parser(
        "stage2", help="the controller in-process vs behind the virtual CAN bus (paper stage 2)"
    )
    s2.add_argument("--vehicle", default="hstv-18t")
    s2.add_argument("--scenario", default="s-manoeuvre-steering")
    _controller_options(s2)
    s2.add_argument("--plot", type=Path, default=Path("stage2.png"), help="PNG (stage2.png)")
    s2.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    cv = ver_sub.add_parser(
        "curvature", help="steady turns per gear: hard link vs paper's law vs feedback"
    )
    cv.add_argument("--vehicle", default="hstv-18t")
    _controller_options(cv)
    cv.add_argument("--plot", type=Path, default=Path("curvature.png"), help="PNG")
    cv.add_argument("--json", action="store_true", help="print one JSON object on stdout")

    run = sub.add_parser(
        "run", help="run a scenario through the real-time Session (paced or lock-step)"
    )
    run.add_argument("scenario", help="a scenario the controller can drive (steering_deg)")
    run.add_argument("--vehicle", default="hstv-18t")
    run.add_argument(
        "--realtime",
        action="store_true",
        help="pace the 10 ms ticks on the wall clock (default: lock-step, as fast as possible)",
    )
    run.add_argument(
        "--controller",
        choices=LINKS,
        default="in-process",
        help="in-process (a direct call), virtual-ecu (the software ECU behind python-can's "
        "virtual bus, frames only), can (whatever ECU answers on --interface/--channel)",
    )
    _session_options(run)

    hil = sub.add_parser(
        "hil", help="run a scenario against the ECU on a CAN bus (real-time, free-running)"
    )
    hil.add_argument("scenario")
    hil.add_argument("--vehicle", default="hstv-18t")
    hil.add_argument(
        "--lockstep",
        action="store_true",
        help="wait each tick for the ECU's answer to that tick (needs ECU_Command.SensorCounter)",
    )
    _session_options(hil)

    ecu = sub.add_parser("ecu", help="run the software ECU on a CAN bus until stopped")
    _bus_options(ecu)
    _controller_options(ecu)
    ecu.add_argument(
        "--no-timeout",
        action="store_true",
        help="never enter the safe mode on missing sensor frames (for lock-step simulators)",
    )
    ecu.add_argument("--seconds", type=float, help="stop after this long (default: Ctrl-C)")

    can_p = sub.add_parser("can", help="the CAN interface (DBC)")
    can_sub = can_p.add_subparsers(dest="can_command", required=True, metavar="WHAT")
    doc = can_sub.add_parser("doc", help="write docs/can-interface.md from the DBC")
    doc.add_argument("--out", type=Path, help="write here (default: print)")
    can_sub.add_parser("dbc", help="print the DBC (to load into other tools)")

    rep = sub.add_parser("replay", help="summarise a recording (.mf4 / .csv) and plot it")
    rep.add_argument("recording", type=Path)
    rep.add_argument("--plot", type=Path, help="PNG (default: the recording's name + .png)")

    gui = sub.add_parser("gui", help="the driver's window (needs the gui extra)")
    gui.add_argument("--vehicle", default="hstv-18t")
    gui.add_argument("--controller", choices=LINKS, default="in-process")
    _controller_options(gui)
    _bus_options(gui)
    gui.add_argument("--drive", help="drive this scenario's script instead of the keyboard")
    gui.add_argument(
        "--joystick",
        nargs="?",
        const="default",
        help="use an SDL2 wheel / joystick; mapping from configs/joystick/<name>.toml or a path "
        "(default) (needs the joystick extra)",
    )
    gui.add_argument("--seconds", type=float, help="--drive / --bench: how long")
    gui.add_argument(
        "--screenshot", type=Path, help="with --drive: run headless, save the window as PNG"
    )
    gui.add_argument(
        "--bench",
        action="store_true",
        help="redraw at 60 Hz for --seconds (60) and print the loop's lateness as JSON",
    )

    fsm = sub.add_parser("fsm", help="print the controller's state machine (Mermaid text)")
    fsm.add_argument("--png", type=Path, help="also draw it to this PNG")

    bench = sub.add_parser("bench", help="time the plant step and the batch real-time factor")
    bench.add_argument("--vehicle", default="hstv-18t")
    bench.add_argument("--steps", type=int, default=20000, help="steps timed (20000)")
    bench.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    bench.add_argument(
        "--realtime",
        action="store_true",
        help="instead: the full tick at 100 Hz on the wall clock, quiet and with a CPU hog",
    )
    bench.add_argument(
        "--seconds", type=float, default=20.0, help="--realtime: seconds per run (20)"
    )
    return p


def _controller_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--controller-config",
        default="paper",
        help="controller name (configs/controller) or a .toml path (paper)",
    )


def _bus_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--interface",
        help="python-can interface (virtual, socketcan, pcan, kvaser, slcan, gs_usb, ixxat, "
        "vector, remote, ...), or 'config' for python-can's own can.ini / environment",
    )
    p.add_argument("--channel", help="interface channel (hstv for virtual)")
    p.add_argument("--bitrate", type=int, help="125000, 250000, 500000 (default), 1000000")
    p.add_argument(
        "--bus-config", help="a TOML file (or configs/can name) with a [can] section; flags win"
    )


def _bus_config(args: argparse.Namespace) -> BusConfig:
    from hstv_hil.canbus.bus import BusConfig, load_bus_config

    base = load_bus_config(args.bus_config) if args.bus_config else BusConfig()
    return BusConfig(
        interface=args.interface or base.interface,
        channel=args.channel or base.channel,
        bitrate=args.bitrate or base.bitrate,
    )


def _session_options(p: argparse.ArgumentParser) -> None:
    _controller_options(p)
    _bus_options(p)
    p.add_argument("--no-gyro", action="store_true", help="the vehicle has no yaw-rate gyro")
    p.add_argument(
        "--record",
        type=Path,
        action="append",
        default=[],
        help="record to this .mf4 or .csv, flushed every 0.5 s (repeatable)",
    )
    p.add_argument("--log", type=Path, help="CAN links: log the bus (.blf, .asc)")
    p.add_argument(
        "--inject",
        action="append",
        default=[],
        metavar="RULE",
        help="CAN links: a fault, kind:key=value,... e.g. drop:message=ECU_Command,start_s=2,"
        "end_s=2.1 (repeatable; docs/bench.md)",
    )
    p.add_argument(
        "--overrun-policy",
        choices=("skip", "catch-up"),
        default="skip",
        help="after a missed tick: skip to the next slot, or catch up (skip)",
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


def _load_controller(args: argparse.Namespace, vehicle: VehicleParams) -> Controller:
    config, cal = load_controller(args.controller_config)
    for line in calibration_mismatches(vehicle, cal):
        print(f"hstv-hil: warning: controller calibration differs: {line}", file=sys.stderr)
    return Controller(config, cal)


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


def _percent_printer(what: str) -> Callable[[int, int], None]:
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
    check_dt(args.dt)
    vehicle = load_vehicle(args.vehicle)
    scenario = load_scenario(args.scenario)
    per_tick: dict[str, np.ndarray] | None = None
    t0 = time.perf_counter()
    if args.controller == "in-process":
        if not scenario.needs_controller:
            raise ConfigError(
                f"scenario {scenario.name!r} scripts the pump (pump_h): run it without "
                "--controller, or give it a steering_deg channel"
            )
        controller = _load_controller(args, vehicle)
        progress = _percent_printer("closed loop") if scenario.duration_s >= 60.0 else None
        run = run_scenario(
            vehicle, controller, scenario, args.dt, gyro=not args.no_gyro, progress=progress
        )
        traj, per_tick = run.trajectory, run.channels
    else:
        inputs = step_inputs(scenario.tick_inputs(vehicle), args.dt)
        x0 = initial_state_vector(vehicle, scenario.initial_state())
        traj = simulate(vehicle, x0, inputs, args.dt)
    wall = time.perf_counter() - t0
    if not np.isfinite(traj.states).all():
        print("hstv-hil: error: the simulation produced non-finite values", file=sys.stderr)
        return 1
    print(summary(vehicle, scenario, traj, wall, args.dt))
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


def _no_display() -> bool:
    """No screen to open a window on (and no Qt platform chosen by the user)."""
    if os.environ.get("QT_QPA_PLATFORM") or sys.platform in ("win32", "darwin"):
        return False
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_gui(args: argparse.Namespace) -> int:
    if not (args.screenshot or args.bench) and _no_display():
        print(
            "hstv-hil: no display here: running headless instead (the steered S-manoeuvre, "
            "summary, run.csv, run.png); `hstv-hil gui --screenshot F --drive S` draws offscreen",
            file=sys.stderr,
        )
        return main(
            [
                "simulate",
                "s-manoeuvre-steering",
                "--controller",
                "in-process",
                "--out",
                "run.csv",
                "--plot",
                "run.png",
            ]
        )
    if args.screenshot and not args.drive:
        raise ConfigError("--screenshot needs --drive SCENARIO (what to drive before the shot)")
    try:
        from hstv_hil.gui.app import run_gui
    except ImportError as exc:
        raise ConfigError(
            f"the GUI needs the gui extra ({exc.name} is missing): pip install 'hstv-hil[gui]'"
        ) from None
    bus = _bus_config(args) if args.controller == "can" else None
    return run_gui(args, bus)


def cmd_fsm(args: argparse.Namespace) -> int:
    print(mermaid())
    if args.png:
        from hstv_hil.verify.plots import plot_fsm

        plot_fsm(args.png)
        print(f"wrote {args.png}", file=sys.stderr)
    return 0


def cmd_verify_stage1(args: argparse.Namespace) -> int:
    from hstv_hil.verify.stage1 import plot_stage1, run_stage1

    vehicle = load_vehicle(args.vehicle)
    scenario = load_scenario(args.scenario)
    if not (0.0 < args.rtol < 1e-3):
        raise ConfigError(f"--rtol {args.rtol}: must be > 0 and < 1e-3")
    progress = _percent_printer(f"reference (Radau, rtol {args.rtol:g})")
    result = run_stage1(vehicle, scenario, rtol=args.rtol, progress=progress)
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


def cmd_verify_curvature(args: argparse.Namespace) -> int:
    from hstv_hil.verify.curvature import plot_curvature, run_curvature

    vehicle = load_vehicle(args.vehicle)
    config, cal = load_controller(args.controller_config)
    result = run_curvature(vehicle, config, cal, progress=_percent_printer("steady turns"))
    plot_curvature(result, args.plot)
    if args.json:
        print(json.dumps({**result.to_json(), "plot": str(args.plot)}))
        return 0
    print(f"Steady turns on {vehicle.name} (k in 1/m; k_theoretical from Eq. 1)")
    print(
        f"  {'gear':>4s} {'alpha':>6s} {'law':>15s} {'v m/s':>6s} {'k_req':>8s} "
        f"{'k_theor':>8s} {'k_act':>8s} {'act/req':>7s}"
    )
    for r in result.rows:
        print(
            f"  {r.gear:>4s} {r.alpha_deg:6.2f} {r.law:>15s} {r.speed_mps:6.2f} {r.k_req:8.5f} "
            f"{r.k_theoretical:8.5f} {r.k_actual:8.5f} {r.k_actual / r.k_req:7.3f}"
            + ("" if r.steady else "  (not steady)")
        )
    for k, v in result.summary().items():
        print(f"  {k:28s} {v:.4f}")
    print(f"  plot: {args.plot}")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    if args.command == "hil":
        return _run_session(args, "can", realtime=True, lockstep=args.lockstep)
    return _run_session(args, args.controller, realtime=args.realtime, lockstep=not args.realtime)


def _run_session(args: argparse.Namespace, link_kind: str, realtime: bool, lockstep: bool) -> int:
    from hstv_hil.canbus.inject import parse_rule
    from hstv_hil.realtime.clock import PacingConfig
    from hstv_hil.realtime.links import open_link
    from hstv_hil.realtime.metadata import run_metadata
    from hstv_hil.realtime.session import Session

    vehicle = load_vehicle(args.vehicle)
    scenario = load_scenario(args.scenario)
    if scenario.channels.pump_h is not None or scenario.channels.gearbox_brake is not None:
        raise ConfigError(
            f"scenario {scenario.name!r} scripts the pump (pump_h): run it with "
            "`hstv-hil simulate`, or give it a steering_deg channel"
        )
    controller = _load_controller(args, vehicle)
    bus = _bus_config(args)
    rules = [parse_rule(text) for text in args.inject]
    pacing = PacingConfig(overrun_policy=args.overrun_policy)
    meta = run_metadata(
        f"{scenario.name} on {vehicle.name}, controller {controller.config.name or 'custom'}",
        {
            "vehicle": vehicle,
            "controller": controller.config,
            "calibration": controller.cal,
            "scenario": scenario,
            "pacing": pacing,
            "bus": bus,
        },
        pacing_mode="real-time" if realtime else "lock-step",
        link=link_kind + (" lock-step" if lockstep and link_kind != "in-process" else ""),
        gyro=str(not args.no_gyro),
        inject="; ".join(args.inject),
    )
    link = open_link(link_kind, controller, bus=bus, lockstep=lockstep, inject=rules, log=args.log)
    try:
        session = Session(
            vehicle,
            link.source,
            realtime=realtime,
            pacing=pacing,
            initial=scenario.initial_state(),
            script=scenario.driver_timeline(vehicle),
            gyro=not args.no_gyro,
            record=args.record,
            metadata=meta,
        )
        if link.can_link is not None:
            link.can_link.on_event = session.emit
        interrupted = _drive(session)
    finally:
        link.close()
    return _report(args, scenario, session, link.stats(), realtime, pacing, interrupted)


def _drive(session: Session) -> bool:
    """Run the session to its end with a progress line; True if Ctrl-C stopped it."""
    interrupted = False
    session.start()
    try:
        while not session.wait_finished(0.5):
            _progress_line(session)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        session.stop()
    print(file=sys.stderr)
    return interrupted


def _report(
    args: argparse.Namespace,
    scenario: Scenario,
    session: Session,
    link_stats: Mapping[str, Mapping[str, float | int]],
    realtime: bool,
    pacing: PacingConfig,
    interrupted: bool,
) -> int:
    events = session.drain_events()
    errors = [e for e in events if e.kind == "error"]
    st = session.stats()
    lat = st.lateness
    print(
        f"{scenario.name}: {st.ticks} ticks ({st.ticks * 0.01:.2f} s simulated), "
        f"{'real-time' if realtime else 'lock-step'}" + (" - interrupted" if interrupted else "")
    )
    print(f"  tick compute   median {st.tick_us_median} us, p99 {st.tick_us_p99} us")
    if realtime:
        print(
            f"  lateness       p50 {lat.lateness_us_p50} us, p99 {lat.lateness_us_p99} us, max "
            f"{lat.lateness_us_max} us; overruns {lat.overruns}, skipped {lat.skipped}, later "
            f"than {pacing.late_bound_s * 1e6:g} us {lat.late}"
        )
        print(f"  SCHED_FIFO {st.sched_fifo}; timer slack {st.timer_slack}")
    for side, numbers in link_stats.items():
        print(f"  CAN {side:12s} " + ", ".join(f"{k} {v}" for k, v in numbers.items()))
    for e in events:
        if e.kind in ("link", "fault"):
            print(f"  event at {e.t_s:7.2f} s: {e.kind}: {e.message}")
    for path in args.record:
        lost = st.recording_lost_ticks
        print(f"  recorded {path}" + (f" (lost {lost} ticks)" if lost else ""))
    if args.log:
        print(f"  bus log {args.log}")
    for e in errors:
        print(f"hstv-hil: error at t = {e.t_s:.2f} s: {e.message}", file=sys.stderr)
    if errors:
        return 1
    return 130 if interrupted else 0


def cmd_ecu(args: argparse.Namespace) -> int:
    from hstv_hil.canbus.bus import open_bus
    from hstv_hil.canbus.nodes import EcuNode

    config, cal = load_controller(args.controller_config)
    bus_config = _bus_config(args)
    bus = open_bus(bus_config)
    node = EcuNode(
        bus,
        Controller(config, cal),
        config.law.is_turned,
        timeout_cycles=None if args.no_timeout else 3,
    )
    print(
        f"software ECU ({config.name or args.controller_config}) on {bus_config.interface} "
        f"{bus_config.channel}; Ctrl-C stops",
        file=sys.stderr,
        flush=True,
    )
    t_end = time.monotonic() + args.seconds if args.seconds else math.inf
    next_report = time.monotonic() + 5.0
    interrupted = False
    try:
        while time.monotonic() < t_end:
            node.poll(0.005)
            if time.monotonic() >= next_report:
                next_report += 5.0
                s = node.stats
                print(
                    f"  sets {s.ticks}, received {s.received}, sent {s.sent}, errors "
                    f"{s.rx.errors()}, safe mode {'on' if node.safe_mode else 'off'}",
                    file=sys.stderr,
                    flush=True,
                )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bus.shutdown()
    numbers = node.stats.summary(bus_config.bitrate)
    print("software ECU: " + ", ".join(f"{k} {v}" for k, v in numbers.items()))
    return 130 if interrupted else 0


def cmd_can(args: argparse.Namespace) -> int:
    from hstv_hil.canbus.codec import dbc_text
    from hstv_hil.canbus.doc import interface_markdown

    if args.can_command == "dbc":
        print(dbc_text(), end="")
        return 0
    text = interface_markdown()
    if args.out is None:
        print(text, end="")
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


def cmd_verify_stage2(args: argparse.Namespace) -> int:
    from hstv_hil.verify.stage2 import plot_stage2, run_stage2

    vehicle = load_vehicle(args.vehicle)
    scenario = load_scenario(args.scenario)
    config, cal = load_controller(args.controller_config)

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


def _progress_line(session: Session) -> None:
    batch = session.read_since(max(session.seq - 1, 0))
    if not len(batch):
        return
    from hstv_hil.realtime.telemetry import COLUMN

    row, c = batch.rows[-1], COLUMN
    lat = session.stats(last=100).lateness if session.realtime else None
    timing = (
        f"  lateness p99 (1 s) {lat.lateness_us_p99:5.0f} us  overruns {lat.overruns}"
        if lat
        else ""
    )
    print(
        f"\r  t {row[c['t_s']]:7.2f} s  speed {row[c['speed_m_s']] * 3.6:5.1f} km/h  mode "
        f"{Mode(int(row[c['mode']])).label:13s}{timing}",
        end="",
        file=sys.stderr,
        flush=True,
    )


def cmd_replay(args: argparse.Namespace) -> int:
    from hstv_hil.record.reader import read_recording
    from hstv_hil.verify.plots import plot_run

    rec = read_recording(args.recording)
    col = rec.columns
    if rec.rows == 0:
        print(f"{rec.path}: no ticks recorded")
        return 0
    t = col["t_s"]
    gaps = int(np.count_nonzero(np.abs(np.diff(t) - 0.01) > 1e-6)) if t.size > 1 else 0
    print(f"{rec.path}: {rec.rows} ticks, t {t[0]:.2f} .. {t[-1]:.2f} s, {gaps} gaps or resets")
    for key in ("description", "version", "started_utc", "pacing_mode", "link"):
        if key in rec.metadata:
            print(f"  {key:14s} {rec.metadata[key]}")
    speed = col["speed_m_s"] * 3.6
    print(f"  speed          {speed.min():.1f} .. {speed.max():.1f} km/h")
    if "mode" in col:
        print("\n".join(line for line in controller_summary(col) if "modes" in line))
    if "lateness_us" in col and np.any(col["lateness_us"] > 0):
        lat = col["lateness_us"]
        print(f"  lateness       p99 {np.percentile(lat, 99):.0f} us, max {lat.max():.0f} us")
    png = args.plot or args.recording.with_suffix(".png")
    plot_run(f"replay of {rec.path.name}", col, png)
    print(f"  plot: {png}")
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
            if args.stage == "curvature":
                return cmd_verify_curvature(args)
            if args.stage == "stage2":
                return cmd_verify_stage2(args)
            return cmd_verify_stage1(args)
        if args.command == "fsm":
            return cmd_fsm(args)
        if args.command == "gui":
            return cmd_gui(args)
        if args.command in ("run", "hil"):
            return cmd_run(args)
        if args.command == "ecu":
            return cmd_ecu(args)
        if args.command == "can":
            return cmd_can(args)
        if args.command == "replay":
            return cmd_replay(args)
        return cmd_bench(args)
    except ConfigError as exc:
        print(f"hstv-hil: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        try:
            sys.stdout.flush()
        except BrokenPipeError:  # our reader went away (`| head`): not an error
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (for the interpreter's exit)
            return 0
        raise
    except OSError as exc:
        print(f"hstv-hil: error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hstv-hil: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
