"""Live commands: run (the Session), hil, ecu, can, replay, gui."""

from __future__ import annotations

import argparse
import contextlib
import io
import itertools
import json
import math
import signal
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hstv_hil.cli.batch import cmd_simulate, controller_summary, load_controller_checked
from hstv_hil.cli.parser import build_parser
from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import load_calibration
from hstv_hil.control.controller import Controller, load_controller
from hstv_hil.model.params import load_vehicle
from hstv_hil.scenarios.timetable import load_scenario
from hstv_hil.signals import Mode

if TYPE_CHECKING:
    from hstv_hil.canbus.bus import BusConfig
    from hstv_hil.canbus.limits import LinkLimits
    from hstv_hil.canbus.linkstats import LinkPolicy
    from hstv_hil.firmware.sil import SilEcuNode
    from hstv_hil.realtime.clock import PacingConfig
    from hstv_hil.realtime.links import Link
    from hstv_hil.realtime.session import Session, SessionEvent
    from hstv_hil.realtime.xcprun import XcpRun


def bus_from_args(args: argparse.Namespace) -> BusConfig:
    from hstv_hil.canbus.bus import BusConfig, load_bus_config

    base = load_bus_config(args.bus_config) if args.bus_config else BusConfig()
    return BusConfig(
        interface=args.interface or base.interface,
        channel=args.channel or base.channel,
        bitrate=args.bitrate or base.bitrate,
    )


def cmd_run(args: argparse.Namespace) -> int:
    if args.command == "hil":
        _check_hil_bus(args)
        if args.probe:
            return _probe(args)
        if args.scenario is None:
            raise ConfigError("hil: which scenario? (or --probe to check the ECU answers)")
        return _run_session(args, "can", realtime=True, lockstep=args.lockstep)
    return _run_session(args, args.controller, realtime=args.realtime, lockstep=not args.realtime)


def _probe(args: argparse.Namespace) -> int:
    from hstv_hil.cli.probe import idle_rad_s, probe

    if args.scenario is not None:
        raise ConfigError(f"hil --probe drives nothing: leave out {args.scenario!r}")
    vehicle = load_vehicle(args.vehicle)
    ok, lines = probe(
        bus_from_args(args),
        link_policy(args),
        link_limits(args),
        idle_rad_s(vehicle.engine.idle_rpm),
    )
    print("\n".join(lines))
    return 0 if ok else 1


def _check_hil_bus(args: argparse.Namespace) -> None:
    """``hil`` talks to an ECU in another process or box: python-can's in-process virtual bus
    (the default elsewhere) would run the whole scenario with nobody listening."""
    if args.bus_config is None and not args.interface:
        raise ConfigError(
            "hil needs the bus the ECU is on: --interface I --channel C (e.g. socketcan can0, "
            "pcan PCAN_USBBUS1, or remote ws://127.0.0.1:54701/TOKEN/ for `hstv-hil bus serve`) or "
            "--bus-config F"
        )
    if bus_from_args(args).interface == "virtual":
        raise ConfigError(
            "hil on the virtual bus: no other process can join it; run `hstv-hil bus serve` "
            "and give --interface remote --channel ws://127.0.0.1:54701/TOKEN/, or use "
            "`hstv-hil run --controller virtual-ecu` for the in-process software ECU"
        )


def link_policy(args: argparse.Namespace) -> LinkPolicy:
    from hstv_hil.canbus.linkstats import LinkPolicy
    from hstv_hil.config import build

    fields = {
        "stale_ticks": args.stale_ticks,
        "fallback": args.fallback,
        "zero_after_ticks": args.zero_after_ticks,
        "answer_timeout_s": args.answer_timeout,
    }
    given = {name: value for name, value in fields.items() if value is not None}
    return build(LinkPolicy, given, "link options")


def link_limits(args: argparse.Namespace) -> LinkLimits:
    import dataclasses

    from hstv_hil.canbus.limits import LinkLimits, limit_flag
    from hstv_hil.config import build

    # each field from its flag (--max-link-loss: args.max_link_loss)
    fields = {f.name: getattr(args, limit_flag(f.name)[2:].replace("-", "_")) for f in
              dataclasses.fields(LinkLimits)}  # fmt: skip
    try:
        return build(LinkLimits, fields, "link limits")
    except ConfigError as exc:  # name the flag, not the field
        text = str(exc)
        for f in dataclasses.fields(LinkLimits):
            text = text.replace(f.name, limit_flag(f.name))
        raise ConfigError(text) from None


def _run_session(args: argparse.Namespace, link_kind: str, realtime: bool, lockstep: bool) -> int:
    from hstv_hil.canbus.inject import bus_load_warning, parse_rule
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
    limits = link_limits(args)  # bad limits fail now, not after the run
    controller = load_controller_checked(args, vehicle)
    bus = bus_from_args(args)
    policy = link_policy(args)
    rules = [parse_rule(text) for text in args.inject]
    if (warning := bus_load_warning(rules, bus.bitrate)) is not None:
        print(f"hstv-hil: warning: {warning}", file=sys.stderr)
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
            "link_policy": policy,
        },
        pacing_mode="real-time" if realtime else "lock-step",
        link=link_kind + (" lock-step" if lockstep and link_kind != "in-process" else ""),
        gyro=str(not args.no_gyro),
        inject="; ".join(args.inject),
    )
    xcp = _xcp_run(args, link_kind)
    link = open_link(
        link_kind,
        controller,
        bus=bus,
        lockstep=lockstep,
        inject=rules,
        log=args.log,
        policy=policy,
    )
    try:
        if xcp is not None:
            xcp.bus = link.bus or bus
            xcp.start()
        script = scenario.driver_timeline(vehicle)
        session = Session(
            vehicle,
            link.source if xcp is None else xcp.wrap(link.source),
            realtime=realtime,
            pacing=pacing,
            initial=scenario.initial_state(vehicle),
            script=script,
            gyro=not args.no_gyro,
            record=args.record,
            metadata=meta,
        )
        if link.can_link is not None:
            link.can_link.on_event = session.emit
        if xcp is not None:
            xcp.emit = session.emit
            xcp.follow()
        stopped_by = _drive(session, quiet=args.json)
        xcp_summary = xcp.finish(args.record) if xcp is not None else None
    finally:
        link.close()
    ticks = int(script.t_s.shape[0])
    report = RunReport(scenario.name, session, link, realtime, pacing, ticks, limits, xcp_summary)
    return report.finish(args, stopped_by)


def _xcp_run(args: argparse.Namespace, link_kind: str) -> XcpRun | None:
    from hstv_hil.realtime.xcprun import XcpRun, parse_write

    wanted = args.xcp_measure or args.xcp_set
    if args.xcp_a2l is None:
        if wanted:
            raise ConfigError("--xcp-measure / --xcp-set: give the ECU's A2L with --xcp-a2l F")
        return None
    if link_kind not in ("sil", "can"):
        raise ConfigError(
            f"XCP needs an ECU that answers it: --controller sil or hil (not {link_kind})"
        )
    names = [n.strip() for n in (args.xcp_measure or "").split(",") if n.strip()]
    if not names:
        raise ConfigError("--xcp-a2l: name the measurements with --xcp-measure a,b,...")
    writes = [parse_write(text) for text in args.xcp_set]
    return XcpRun(args.xcp_a2l, bus_from_args(args), names, writes)


def _drive(session: Session, quiet: bool = False) -> str | None:
    """Run the session to its end with a progress line; the signal that stopped it early
    (SIGINT or SIGTERM: both end the run the same way, files closed, summary printed).

    The handlers only note the signal: an exception raised at an arbitrary point of the main
    thread could leave a lock it holds (the telemetry ring's) taken, and the loop thread
    waiting on it forever; the main loop looks at the note at least every 0.5 s."""
    stopped_by: list[str] = []

    def on_signal(signum: int, _frame: object) -> None:
        stopped_by.append(signal.Signals(signum).name)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        session.start()
        while not stopped_by and not session.wait_finished(0.5):
            if not quiet:
                _progress_line(session)
    finally:
        session.stop()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if not quiet:
        print(file=sys.stderr)
    return stopped_by[0] if stopped_by else None


@dataclass
class RunReport:
    """The end of a `run` / `hil`: the summary (text or one JSON object), the link's verdict
    and the exit code."""

    scenario: str
    session: Session
    link: Link
    realtime: bool
    pacing: PacingConfig
    ticks_expected: int
    limits: LinkLimits
    xcp: dict[str, object] | None = None

    def finish(self, args: argparse.Namespace, stopped_by: str | None) -> int:
        events = self.session.drain_events()
        errors = [e for e in events if e.kind == "error"]
        can_link = self.link.can_link
        verdict = None
        if can_link is not None:
            verdict = can_link.stats.verdict(self.limits, own_clock=self.link.ecu is None)
        elif errors:
            verdict = (False, f"FAIL: {errors[0].message}")
        if args.json:
            print(json.dumps(self.summary(args, events, verdict, stopped_by), indent=1))
        else:
            self.print_text(args, events, stopped_by)
        for e in errors:
            print(f"hstv-hil: error at t = {e.t_s:.2f} s: {e.message}", file=sys.stderr)
        if verdict is not None:
            print(f"verdict: {verdict[1]}", file=sys.stderr if args.json else sys.stdout)
        if errors or (verdict is not None and not verdict[0]):
            return 1
        return {None: 0, "SIGINT": 130, "SIGTERM": 143}[stopped_by]

    def summary(
        self,
        args: argparse.Namespace,
        events: list[SessionEvent],
        verdict: tuple[bool, str] | None,
        stopped_by: str | None,
    ) -> dict[str, object]:
        st = self.session.stats()
        out: dict[str, object] = {
            "scenario": self.scenario,
            "ticks": st.ticks,
            "ticks_expected": self.ticks_expected,
            "stopped_by": stopped_by,
            "pacing": "real-time" if self.realtime else "lock-step",
            "tick_us_median": st.tick_us_median,
            "tick_us_p99": st.tick_us_p99,
            "lateness_us_p99": st.lateness.lateness_us_p99,
            "overruns": st.lateness.overruns,
            "recording_lost_ticks": st.recording_lost_ticks,
            "recorded": [str(p) for p in args.record],
        }
        link = self.link.stats()
        out.update(link.get("simulator", {}))
        if "software_ecu" in link:
            out["software_ecu"] = link["software_ecu"]
        if self.xcp is not None:
            out["xcp"] = self.xcp
        out["events"] = [
            {"t_s": round(e.t_s, 2), "kind": e.kind, "message": e.message} for e in events
        ]
        if verdict is not None:
            out["verdict"] = "PASS" if verdict[0] else "FAIL"
            out["verdict_line"] = verdict[1]
        return out

    def print_text(
        self, args: argparse.Namespace, events: list[SessionEvent], stopped_by: str | None
    ) -> None:
        st = self.session.stats()
        lat = st.lateness
        print(
            f"{self.scenario}: {st.ticks} ticks ({st.ticks * 0.01:.2f} s simulated), "
            f"{'real-time' if self.realtime else 'lock-step'}"
            + (f" - stopped by {stopped_by}" if stopped_by else "")
        )
        print(f"  tick compute   median {st.tick_us_median} us, p99 {st.tick_us_p99} us")
        if self.realtime:
            print(
                f"  lateness       p50 {lat.lateness_us_p50} us, p99 {lat.lateness_us_p99} us, "
                f"max {lat.lateness_us_max} us; overruns {lat.overruns}, skipped {lat.skipped}, "
                f"later than {self.pacing.late_bound_s * 1e6:g} us {lat.late}"
            )
            print(f"  SCHED_FIFO {st.sched_fifo}; timer slack {st.timer_slack}")
        for side, numbers in self.link.stats().items():
            print(f"  CAN {side:12s} " + ", ".join(f"{k} {v}" for k, v in numbers.items()))
        for e in events:
            if e.kind in ("link", "fault", "xcp"):
                print(f"  event at {e.t_s:7.2f} s: {e.kind}: {e.message}")
        if self.xcp is not None:
            x = self.xcp
            print(
                f"  XCP DAQ {x['samples']} samples of {len(x['signals'])} measurements "  # type: ignore[arg-type]
                f"(lost {x['lost']}, duplicated {x['duplicated']}), {len(x['writes'])} writes"  # type: ignore[arg-type]
            )
        for path in args.record:
            lost = st.recording_lost_ticks
            print(f"  recorded {path}" + (f" (lost {lost} ticks)" if lost else ""))
        if args.log:
            print(f"  bus log {args.log}")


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
    from hstv_hil.canbus.linkstats import ECU_TIMEOUT_CYCLES
    from hstv_hil.canbus.nodes import EcuNode

    config, cal = load_controller(args.controller_config)
    if args.calibration:
        cal = load_calibration(args.calibration)
    if args.answer_delay_ms < 0 or args.drop_every < 0 or args.answers_per_set < 1:
        raise ConfigError("--answer-delay-ms, --drop-every: must be >= 0; --answers-per-set >= 1")
    bus_config = bus_from_args(args)
    node: EcuNode | SilEcuNode
    if args.sil:
        from hstv_hil.firmware.sil import SilEcuNode

        if args.answer_delay_ms or args.drop_every or args.answers_per_set != 1:
            raise ConfigError("the misbehaviour options are the Python ECU's: not with --sil")
        node = SilEcuNode(open_bus(bus_config), config, cal, timeout=not args.no_timeout)
    else:
        node = EcuNode(
            open_bus(bus_config),
            Controller(config, cal),
            config.law.is_turned,
            timeout_cycles=None if args.no_timeout else ECU_TIMEOUT_CYCLES,
            answer_delay_s=args.answer_delay_ms / 1000.0,
            drop_every=args.drop_every,
            answers_per_set=args.answers_per_set,
        )
    bus = node.bus
    print(
        f"software ECU ({config.name or args.controller_config}"
        f"{', C, XCP on 0x7F0 / 0x7F1' if args.sil else ''}) on "
        f"{bus_config.interface} "
        f"{bus_config.channel}; Ctrl-C stops",
        file=sys.stderr,
        flush=True,
    )
    t_end = time.monotonic() + args.seconds if args.seconds is not None else math.inf
    next_report = time.monotonic() + 5.0
    interrupted = False
    try:
        while time.monotonic() < t_end:
            node.poll(0.005)
            if time.monotonic() >= next_report:
                next_report += 5.0
                s = node.stats
                print(
                    f"  sets {s.sets}, received {s.received}, sent {s.sent}, errors "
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


def cmd_bus(args: argparse.Namespace) -> int:
    import threading

    from hstv_hil.canbus.serve import (
        client_url,
        exposure_warning,
        make_server,
        new_token,
        tls_context,
    )

    bus = bus_from_args(args)
    context = tls_context(args.cert, args.key)
    token = args.token or new_token()
    server = make_server(
        bus,
        args.host,
        args.port,
        context,
        token,
        tuple(args.allow_origin),
        args.insecure_listen,
    )
    if (warning := exposure_warning(args.host, context is not None)) is not None:
        print(f"hstv-hil: warning: {warning}", file=sys.stderr)
    url = client_url(args.host, server.server_port, context is not None, token)
    print(
        f"serving {bus.interface} {bus.channel} at {url}: join with --interface remote "
        f"--channel {url}; Ctrl-C stops",
        file=sys.stderr,
        flush=True,
    )
    if args.seconds is not None:
        threading.Timer(args.seconds, server.shutdown).start()
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        server.serve_forever(poll_interval=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        server.server_close()
    print(f"bus server stopped ({len(server.clients)} clients still connected)", file=sys.stderr)
    return 0


def _raise_interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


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


REPLAY_CHANNELS = (
    "t_s",
    "speed_m_s",
    "x_m",
    "y_m",
    "yaw_rate_rad_s",
    "curvature_actual_1_m",
    "curvature_theoretical_1_m",
)


def cmd_replay(args: argparse.Namespace) -> int:
    from hstv_hil.canbus.buslog import BUS_LOG_SUFFIXES
    from hstv_hil.record.reader import read_recording

    if args.recording.suffix.lower() in BUS_LOG_SUFFIXES:
        return _replay_bus_log(args)
    rec = read_recording(args.recording)
    col = rec.columns
    missing = [n for n in REPLAY_CHANNELS if n not in col] + (
        [] if "pump_h_cmd" in col or "pump_h" in col else ["pump_h_cmd"]
    )
    if missing:
        raise ConfigError(
            f"{rec.path}: not a recording of hstv-hil (no {', '.join(missing)} column)"
        )
    if rec.rows == 0:
        print(f"{rec.path}: no ticks recorded")
        return 0
    t = col["t_s"]
    gaps = int(np.count_nonzero(np.abs(np.diff(t) - 0.01) > 1e-6)) if t.size > 1 else 0
    print(f"{rec.path}: {rec.rows} ticks, t {t[0]:.2f} .. {t[-1]:.2f} s, {gaps} gaps or resets")
    if "torn_rows" in rec.metadata:
        print("  torn           the last row was cut off (a killed run): left out")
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
    if "command_source" in col:
        print("  " + _link_line(col))
    _plot_replay(args, col)
    return 0


def _link_line(col: Mapping[str, np.ndarray]) -> str:
    from hstv_hil.signals import CommandOrigin

    source = col["command_source"].astype(int)
    shares = ", ".join(
        f"{o.label.replace('_', '-')} {np.count_nonzero(source == o)}"
        for o in CommandOrigin
        if np.any(source == o)
    )
    age = col["command_age_ticks"]
    worst = f"{np.nanmax(age):.0f}" if np.any(np.isfinite(age)) else "-"
    stale = int(np.count_nonzero(col["link_ok"] == 0))
    return f"link           ticks by source: {shares}; not fresh {stale}; max age {worst} ticks"


def _plot_replay(args: argparse.Namespace, col: Mapping[str, np.ndarray]) -> None:
    from hstv_hil.verify.plots import plot_run

    png = args.plot or args.recording.with_suffix(".png")
    plot_run(f"replay of {args.recording.name}", col, png)
    print(f"  plot: {png}")


def _replay_bus_log(args: argparse.Namespace) -> int:
    """A BLF / ASC log decoded through the DBC: the sets sent, the answers and how late they
    came; the path dead-reckoned from the drive-wheel speeds (no slip) and the gyro."""
    from hstv_hil.canbus.buslog import read_bus_log
    from hstv_hil.model.plant import actual_curvature, theoretical_curvature

    log = read_bus_log(args.recording)
    col = log.columns
    n = col["t_s"].shape[0]
    vehicle = load_vehicle(args.vehicle)
    r = vehicle.running_gear.drive_wheel_radius_m
    wl, wr = col["drive_wheel_left_rad_s"], col["drive_wheel_right_rad_s"]
    speed = np.nan_to_num(0.5 * r * (wl + wr))
    yaw = np.nan_to_num(col["yaw_rate_rad_s"])
    dt = np.diff(col["t_s"], prepend=col["t_s"][0])
    heading = np.cumsum(yaw * dt)
    col.update(
        vx_m_s=speed,
        speed_m_s=np.abs(speed),
        x_m=np.cumsum(speed * np.cos(heading) * dt),
        y_m=np.cumsum(speed * np.sin(heading) * dt),
        # the path's curvature (plant.actual_curvature) with the speed the bus carries: the
        # wheels' (no side velocity on the bus)
        curvature_actual_1_m=np.where(
            np.abs(speed) > 0.5,
            actual_curvature(speed, np.zeros_like(speed), yaw, vehicle.smoothing.speed_m_s),
            0.0,
        ),
        curvature_theoretical_1_m=theoretical_curvature(wl, wr, 0.5 * vehicle.body.track_gauge_m),
    )
    answered = np.isfinite(col["mode"])
    # the mode as last received (straight before the first answer), for the shading
    last = np.maximum.accumulate(np.where(answered, np.arange(n), -1))
    col["mode"] = np.where(last >= 0, col["mode"][np.maximum(last, 0)], 0.0)
    answer = col["answer_ms"][np.isfinite(col["answer_ms"])]
    print(f"{args.recording}: bus log, {n} sensor sets over {col['t_s'][-1]:.2f} s")
    if log.torn:
        print(f"  torn           the file stops making sense here ({log.torn}): read up to it")
    print("  frames         " + ", ".join(f"{k} {v}" for k, v in log.frames.items()))
    print(f"  answered       {log.answered} of {n} sets; {log.excess} further answers (excess)")
    if answer.size:
        p50, p99 = np.percentile(answer, [50, 99])
        print(f"  answer after   p50 {p50:.2f} ms, p99 {p99:.2f} ms, max {answer.max():.2f} ms")
    print(
        f"  speed          {col['speed_m_s'].min() * 3.6:.1f} .. "
        f"{col['speed_m_s'].max() * 3.6:.1f} km/h (drive wheels, {vehicle.name}, no slip)"
    )
    if np.any(answered):
        sub = {k: col[k][answered] for k in ("mode", "fault", "pump_h_cmd", "curvature_req_1_m")}
        print("\n".join(line for line in controller_summary(sub) if "modes" in line))
    _plot_replay(args, col)
    return 0


def _window_refused() -> str | None:
    """Why no window can open here (Qt asked without starting it), or None. A platform the
    user chose (QT_QPA_PLATFORM=offscreen, say) is theirs to run."""
    from hstv_hil.gui.platform import qt_platform

    qt = qt_platform()
    if qt.can_open_window or qt.platform in ("offscreen", "minimal"):
        return None
    return f"{qt.detail}; {qt.fix}" if qt.fix else qt.detail


def _headless_folder(out: Path | None) -> Path:
    """A new folder for the headless run: never one that holds an earlier run."""
    if out is not None:
        if out.exists() and any(out.iterdir()):
            raise ConfigError(f"--out {out}: not empty (the headless run never overwrites)")
        out.mkdir(parents=True, exist_ok=True)
        return out
    stem = f"hstv-run-{time.strftime('%Y%m%d-%H%M%S')}"
    for n in itertools.count(1):
        folder = Path(stem if n == 1 else f"{stem}-{n}")
        try:
            folder.mkdir()  # atomic: two runs in one second get a folder each
        except FileExistsError:
            continue
        return folder
    raise AssertionError("unreachable")


NEXT_STEPS = """next:
  hstv-hil doctor                                  what this machine has, and what to install
  hstv-hil simulate step-steer-wheel --controller in-process --plot step.png
  hstv-hil race run --course slalom --laws linear,hard-link --laps 2   automatic driver
  hstv-hil test ecu-acceptance --controller sil     the ECU acceptance suite on the C core
  hstv-hil gui --screenshot shot.png --drive s-manoeuvre-steering   the window, drawn offscreen"""


def _run_headless(args: argparse.Namespace, why: str) -> int:
    folder = _headless_folder(args.out)
    print(
        f"hstv-hil: no window here: {why}.\nRunning headless instead: the steered "
        f"S-manoeuvre into {folder}/ (run.csv, run.png, summary.txt)",
        file=sys.stderr,
    )
    headless = build_parser().parse_args(
        [
            "simulate",
            "s-manoeuvre-steering",
            "--controller",
            "in-process",
            "--out",
            str(folder / "run.csv"),
            "--plot",
            str(folder / "run.png"),
        ]
    )
    summary = io.StringIO()
    with contextlib.redirect_stdout(summary):
        code = cmd_simulate(headless)
    (folder / "summary.txt").write_text(summary.getvalue())
    print(summary.getvalue(), end="")
    print(NEXT_STEPS, file=sys.stderr)
    return code


def cmd_gui(args: argparse.Namespace) -> int:
    if args.campaign is not None and args.drive:
        raise ConfigError(
            f"--campaign with --drive {args.drive}: a scripted drive would go into the campaign "
            "as the driver's laps; people drive a campaign (gui --campaign F), the automatic "
            f"driver drives it headless (race run --campaign F); to watch the automatic driver: "
            "gui --course C --drive auto"
        )
    why = None if args.screenshot or args.bench else _window_refused()
    if args.campaign is not None and why is not None:
        raise ConfigError(
            f"people drive a campaign in the window, and no window can open here: {why}. "
            f"Headless, the automatic driver drives it: hstv-hil race run --campaign "
            f"{args.campaign}"
        )
    if why is not None:
        return _run_headless(args, why)
    if args.screenshot and not args.drive:
        raise ConfigError("--screenshot needs --drive SCENARIO (what to drive before the shot)")
    try:
        from hstv_hil.gui.app import run_gui
    except ImportError as exc:
        raise ConfigError(
            f"the GUI needs the gui extra ({exc.name} is missing): pip install 'hstv-hil[gui]'"
        ) from None
    bus = bus_from_args(args) if args.controller == "can" else None
    return run_gui(args, bus)
