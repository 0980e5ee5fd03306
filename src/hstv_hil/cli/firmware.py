"""`hstv-hil firmware build | export`: the C controller for the host (SIL) and for an ECU."""

from __future__ import annotations

import argparse
import sys

from hstv_hil.cli.batch import load_controller_checked
from hstv_hil.config import ConfigError
from hstv_hil.control.controller import Controller
from hstv_hil.model.params import load_vehicle


def cmd_build(args: argparse.Namespace) -> int:
    from hstv_hil.firmware import build

    module = build.load()
    ffi = module.ffi
    print(f"built {build.build_dir()}")
    print(f"  flags          {' '.join(build.STRICT_FLAGS)} (warnings are errors)")
    print(f"  compiler       {build.compiler()}")
    print(
        f"  state structs  controller {ffi.sizeof('hstv_controller_t')} bytes, ECU task "
        f"{ffi.sizeof('hstv_task_t')} bytes"
    )
    return 0


def cmd_footprint(args: argparse.Namespace) -> int:
    from hstv_hil.firmware import footprint

    fp = footprint.measure()
    if args.docs is not None:
        footprint.write_docs(args.docs, fp)
        print(f"wrote the footprint into {args.docs}", file=sys.stderr)
    else:
        print(footprint.markdown(fp), end="")
    return 0


def _controller(args: argparse.Namespace) -> tuple[Controller, str]:
    vehicle = load_vehicle(args.vehicle)
    controller = load_controller_checked(args, vehicle)
    source = f"controller {controller.config.name or args.controller_config}, calibration of " + (
        args.calibration or vehicle.name
    )
    return controller, source


def cmd_a2l(args: argparse.Namespace) -> int:
    from hstv_hil.firmware import a2l

    controller, source = _controller(args)
    binary = a2l.write(args.out, controller.cal, source, args.elf)
    print(f"wrote {args.out} (addresses of {binary})", file=sys.stderr)
    return 0


def cmd_fmu(args: argparse.Namespace) -> int:
    from hstv_hil.firmware.fmu import write_fmu

    if args.out.suffix.lower() != ".fmu":
        raise ConfigError(f"{args.out}: an FMU's name ends in .fmu")
    controller, source = _controller(args)
    write_fmu(args.out, controller.config, controller.cal, source, args.fmi)
    print(f"wrote {args.out} (FMI {args.fmi}.0 co-simulation, {source})", file=sys.stderr)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from hstv_hil.firmware.generate import export

    controller, source = _controller(args)
    written = export(args.directory, controller.config, controller.cal, source)
    for path in written:
        print(f"  {path}")
    print(f"wrote {len(written)} files for an ECU project ({source})", file=sys.stderr)
    return 0
