"""`hstv-hil` command line. ``main`` dispatches to the batch commands (``cli/batch.py``:
simulate, verify, fsm, bench) and the live ones (``cli/live.py``: run, hil, ecu, can,
replay, gui); ``cli/parser.py`` holds the parser. A user error is one line, exit 2."""

from __future__ import annotations

import argparse
import os
import select
import sys
from collections.abc import Callable, Sequence

from hstv_hil import closedloop
from hstv_hil.cli import batch, live
from hstv_hil.cli.parser import build_parser
from hstv_hil.config import ConfigError
from hstv_hil.fmu.controller import link_kind
from hstv_hil.model.params import VehicleParams

__all__ = ["main"]


def _command(args: argparse.Namespace) -> Callable[[argparse.Namespace], int]:
    if args.command == "verify":
        return {
            "stage1": batch.cmd_verify_stage1,
            "stage2": batch.cmd_verify_stage2,
            "curvature": batch.cmd_verify_curvature,
        }[args.stage]
    if args.command == "firmware":
        from hstv_hil.cli import firmware

        return {
            "build": firmware.cmd_build,
            "export": firmware.cmd_export,
            "footprint": firmware.cmd_footprint,
            "a2l": firmware.cmd_a2l,
            "fmu": firmware.cmd_fmu,
        }[args.firmware_command]
    if args.command == "xcp":
        from hstv_hil.cli import xcp

        return {
            "connect": xcp.cmd_connect,
            "get": xcp.cmd_get,
            "set": xcp.cmd_set,
            "measure": xcp.cmd_measure,
        }[args.xcp_command]
    if args.command == "doctor":
        from hstv_hil.cli.doctor import cmd_doctor

        return cmd_doctor
    if args.command == "test":
        from hstv_hil.cli.acceptance import cmd_test

        return cmd_test
    if args.command == "sweep":
        from hstv_hil.cli.sweep import cmd_sweep

        return cmd_sweep
    if args.command == "race":
        from hstv_hil.cli import race

        return {
            "run": race.cmd_race_run,
            "report": race.cmd_race_report,
            "course": race.cmd_race_course,
            "status": race.cmd_race_status,
            "limit": race.cmd_race_limit,
            "analysis-check": race.cmd_race_analysis_check,
        }[args.race_command]
    return {
        "simulate": batch.cmd_simulate,
        "calibrate": batch.cmd_calibrate,
        "fsm": batch.cmd_fsm,
        "bench": batch.cmd_bench,
        "run": live.cmd_run,
        "hil": live.cmd_run,
        "ecu": live.cmd_ecu,
        "can": live.cmd_can,
        "bus": live.cmd_bus,
        "replay": live.cmd_replay,
        "gui": live.cmd_gui,
    }[args.command]


def _stdout_reader_gone() -> bool:
    """Whether stdout is a pipe whose reading end has closed (poll reports an error)."""
    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in poller.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


def _fit_on_first_use(vehicle: VehicleParams) -> None:
    from hstv_hil.verify.calibrate import fit_on_first_use

    fit_on_first_use(vehicle)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    before, closedloop.FIT_ON_FIRST_USE = closedloop.FIT_ON_FIRST_USE, _fit_on_first_use
    try:
        if getattr(args, "fmu_map", None) is not None:  # one link kind from here on
            args.controller = link_kind(args.controller, args.fmu_map)
        return _command(args)(args)
    except ConfigError as exc:
        print(f"hstv-hil: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        if _stdout_reader_gone():  # our reader went away (`| head`): not an error
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115  (for the interpreter's exit)
            return 0
        raise
    except OSError as exc:
        print(f"hstv-hil: error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hstv-hil: interrupted", file=sys.stderr)
        return 130
    finally:
        closedloop.FIT_ON_FIRST_USE = before  # a caller of main() in-process keeps its own
