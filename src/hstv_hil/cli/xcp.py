"""`hstv-hil xcp connect | get | set | measure`: an XCP master on the ECU's bus, by A2L."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

from hstv_hil.config import ConfigError
from hstv_hil.xcp.a2l import Description
from hstv_hil.xcp.master import EcuInfo, XcpMaster


def _session(args: argparse.Namespace) -> tuple[Description, XcpMaster, EcuInfo]:
    from hstv_hil.canbus.bus import open_bus
    from hstv_hil.cli.live import bus_from_args
    from hstv_hil.xcp.a2l import read

    if args.bus_config is None and not args.interface:
        raise ConfigError(
            "xcp needs the bus the ECU is on: --interface I --channel C (e.g. remote "
            "ws://127.0.0.1:54701/TOKEN/ for `hstv-hil bus serve`) or --bus-config F"
        )
    description = read(args.a2l)
    master = XcpMaster(description, open_bus(bus_from_args(args)), timeout_s=args.timeout)
    try:
        info = master.connect()
    except ConfigError:
        master.close()
        raise
    return description, master, info


def _show(values: tuple[float | int, ...], unit: str, labels: str) -> str:
    text = ", ".join(f"{v:.9g}" for v in values)
    return f"{text} {unit}".rstrip() + (f" ({labels})" if labels else "")


def cmd_connect(args: argparse.Namespace) -> int:
    description, master, info = _session(args)
    master.close()
    out = {
        **dataclasses.asdict(info),
        "measurements": len(description.measurements),
        "characteristics": len(description.characteristics),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(
            f"connected: ECU {info.id!r}, MAX_CTO {info.max_cto}, MAX_DTO {info.max_dto}, "
            f"{out['measurements']} measurements and {out['characteristics']} characteristics "
            f"in {args.a2l.name}"
        )
    return 0


def cmd_get(args: argparse.Namespace) -> int:
    description, master, _ = _session(args)
    out = {}
    try:
        for name in args.names:
            v = description.find(name)
            values = master.read(name)
            out[name] = list(values)
            if not args.json:
                print(
                    f"{name} = {_show(values, v.unit, ', '.join(map(v.label, values)).strip(', '))}"
                )
    finally:
        master.close()
    if args.json:
        print(json.dumps(out, indent=2))
    return 0


def _assignment(text: str) -> tuple[str, tuple[float, ...]]:
    name, sep, value = text.partition("=")
    try:
        values = tuple(float(v) for v in value.split(","))
    except ValueError:
        values = ()
    if not sep or not name or not values:
        raise ConfigError(f"{text!r}: give NAME=VALUE (or NAME=V1,V2,... for a block)")
    return name.strip(), values


def cmd_set(args: argparse.Namespace) -> int:
    assignments = [_assignment(a) for a in args.assignments]
    description, master, _ = _session(args)
    try:
        for name, values in assignments:
            before = master.read(name)
            master.write(name, values)
            after = master.read(name)
            unit = description.find(name).unit
            print(f"{name}: {_show(before, unit, '')} -> {_show(after, unit, '')}")
    finally:
        master.close()
    return 0


def cmd_measure(args: argparse.Namespace) -> int:
    from hstv_hil.xcp.record import samples_times, write_mf4

    names = [n.strip() for n in args.signals.split(",") if n.strip()]
    if not names:
        raise ConfigError("--signals: name at least one measurement (comma-separated)")
    if args.seconds <= 0:
        raise ConfigError("--seconds: must be > 0")
    description, master, _ = _session(args)
    try:
        sampled = master.start_daq(names, prescaler=args.prescaler)
        t_end = time.monotonic() + args.seconds
        while (left := t_end - time.monotonic()) > 0:
            time.sleep(min(left, 1.0))
            print(f"\rmeasuring {args.seconds - left:5.1f} / {args.seconds:g} s", end="",
                  file=sys.stderr, flush=True)  # fmt: skip
        master.stop_daq()
        time.sleep(0.1)  # the last frames in flight
        samples = master.samples()
    finally:
        master.close()
    print(file=sys.stderr)
    expected = samples.events[-1] - samples.events[0] + 1 if samples.events else 0
    summary = {
        "signals": sampled,
        "samples": len(samples.rows),
        "events_spanned": expected,
        "lost": samples.lost,
        "duplicated": samples.duplicated,
        "seconds": args.seconds,
    }
    if args.record is not None:
        write_mf4(args.record, description, samples, samples_times(samples, by_counter=False))
        summary["record"] = str(args.record)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(
            f"{summary['samples']} samples of {len(sampled)} measurements, lost "
            f"{samples.lost}, duplicated {samples.duplicated}"
            + (f"; wrote {args.record}" if args.record else "")
        )
    if not samples.rows:
        print("hstv-hil: no DAQ sample arrived (is the ECU stepping: is a simulator sending?)",
              file=sys.stderr)  # fmt: skip
        return 1
    return 1 if samples.lost or samples.duplicated else 0


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from hstv_hil.cli.parser import bus_options

    xcp = sub.add_parser(
        "xcp", help="measure and calibrate the ECU over XCP on CAN (pyxcp, by its A2L)"
    )
    xcp_sub = xcp.add_subparsers(dest="xcp_command", required=True, metavar="WHAT")

    def common(p: argparse.ArgumentParser) -> None:
        p.add_argument("--a2l", type=Path, required=True, help="the ECU's A2L (hstv.a2l)")
        p.add_argument("--timeout", type=float, default=0.5, help="per command, s (0.5)")
        p.add_argument("--json", action="store_true", help="print JSON on stdout")
        bus_options(p)

    common(xcp_sub.add_parser("connect", help="connect, print what the ECU and the A2L say"))
    get = xcp_sub.add_parser("get", help="read measurements or characteristics by name")
    get.add_argument("names", nargs="+")
    common(get)
    put = xcp_sub.add_parser(
        "set", help="write characteristics (NAME=VALUE; the ECU applies each before its next step)"
    )
    put.add_argument("assignments", nargs="+", metavar="NAME=VALUE")
    common(put)
    measure = xcp_sub.add_parser("measure", help="DAQ on the 10 ms step event for a while")
    measure.add_argument("--signals", required=True, help="measurements, comma-separated")
    measure.add_argument("--seconds", type=float, default=10.0, help="how long (10)")
    measure.add_argument("--prescaler", type=int, default=1, help="every n-th step (1)")
    measure.add_argument("--record", type=Path, help="write the samples to this .mf4")
    common(measure)
