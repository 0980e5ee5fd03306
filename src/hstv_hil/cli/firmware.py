"""`hstv-hil firmware build | export`: the C controller for the host (SIL) and for an ECU."""

from __future__ import annotations

import argparse
import sys

from hstv_hil.cli.batch import load_controller_checked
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


def cmd_export(args: argparse.Namespace) -> int:
    from hstv_hil.firmware.generate import export

    vehicle = load_vehicle(args.vehicle)
    controller = load_controller_checked(args, vehicle)
    source = f"controller {controller.config.name or args.controller_config}, calibration of " + (
        args.calibration or vehicle.name
    )
    written = export(args.directory, controller.config, controller.cal, source)
    for path in written:
        print(f"  {path}")
    print(f"wrote {len(written)} files for an ECU project ({source})", file=sys.stderr)
    return 0
