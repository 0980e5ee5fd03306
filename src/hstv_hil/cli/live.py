"""Live commands: run (the Session), hil, ecu, can, replay, gui."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from hstv_hil.cli.batch import cmd_simulate, controller_summary, load_controller_checked
from hstv_hil.cli.parser import build_parser
from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import load_calibration
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.model.params import load_vehicle
from hstv_hil.scenarios.timetable import Scenario, load_scenario
from hstv_hil.signals import Mode

if TYPE_CHECKING:
    from hstv_hil.canbus.bus import BusConfig
    from hstv_hil.realtime.clock import PacingConfig
    from hstv_hil.realtime.session import Session


def _bus_config(args: argparse.Namespace) -> BusConfig:
    from hstv_hil.canbus.bus import BusConfig, load_bus_config

    base = load_bus_config(args.bus_config) if args.bus_config else BusConfig()
    return BusConfig(
        interface=args.interface or base.interface,
        channel=args.channel or base.channel,
        bitrate=args.bitrate or base.bitrate,
    )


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
    controller = load_controller_checked(args, vehicle)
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
            initial=scenario.initial_state(vehicle),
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


def cmd_ecu(args: argparse.Namespace) -> int:
    from hstv_hil.canbus.bus import open_bus
    from hstv_hil.canbus.nodes import EcuNode

    config, cal = load_controller(args.controller_config)
    if args.calibration:
        cal = load_calibration(args.calibration)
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


def _no_display() -> bool:
    """No screen to open a window on (and no Qt platform chosen by the user)."""
    if os.environ.get("QT_QPA_PLATFORM") or sys.platform in ("win32", "darwin"):
        return False
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_gui(args: argparse.Namespace) -> int:
    if args.campaign is not None and not args.screenshot and _no_display():
        raise ConfigError(
            "no display here: people drive a campaign in the window; headless, the automatic "
            f"driver drives it: hstv-hil race run --campaign {args.campaign}"
        )
    if not (args.screenshot or args.bench) and _no_display():
        print(
            "hstv-hil: no display here: running headless instead (the steered S-manoeuvre, "
            "summary, run.csv, run.png); `hstv-hil gui --screenshot F --drive S` draws offscreen",
            file=sys.stderr,
        )
        headless = build_parser().parse_args(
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
        return cmd_simulate(headless)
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
