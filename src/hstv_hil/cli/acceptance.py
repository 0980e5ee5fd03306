"""`hstv-hil test SUITE.toml`: an acceptance suite on one controller link, with verdicts."""

from __future__ import annotations

import argparse
import json
import sys

from hstv_hil.cli.batch import controller_for
from hstv_hil.config import ConfigError
from hstv_hil.control.controller import load_controller
from hstv_hil.model.params import load_vehicle


def cmd_test(args: argparse.Namespace) -> int:
    from hstv_hil.canbus.linkstats import LinkPolicy
    from hstv_hil.cli.live import bus_from_args
    from hstv_hil.verify.acceptance.report import SuiteRun, result_line
    from hstv_hil.verify.acceptance.runner import CaseResult, LinkSetup, run_suite
    from hstv_hil.verify.acceptance.suite import load_suite

    suite, path = load_suite(args.suite)
    cases = suite.select(args.case)
    vehicle = load_vehicle(args.vehicle or suite.suite.vehicle)
    args.controller_config = args.controller_config or suite.suite.controller
    config, cal = controller_for(args, vehicle, strict=True)
    if args.controller == "can" and args.bus_config is None and not args.interface:
        raise ConfigError("test --controller can needs the ECU's bus: --interface I --channel C")
    if args.controller == "sil":
        from hstv_hil.firmware.build import load

        load()  # build (or find) the library first: a missing compiler is one line, exit 2
    timeout = args.answer_timeout  # None: the policy's, from the ECU's clock
    if timeout is not None and not 0.0 < timeout <= 10.0:
        raise ConfigError(f"--answer-timeout {timeout:g}: must be > 0 and <= 10 s")
    if args.xcp_a2l is not None and args.controller != "can":
        raise ConfigError("--xcp-a2l: for --controller can (sil uses its library's A2L)")
    link = LinkSetup(
        args.controller,
        bus_from_args(args) if args.controller == "can" else None,
        LinkPolicy(answer_timeout_s=timeout),
        args.xcp_a2l,
    )
    out = sys.stderr if args.json else sys.stdout
    print(
        f"{suite.suite.name} ({path}): {len(cases)} cases on {args.controller}, {vehicle.name}, "
        f"controller {config.name or args.controller_config}",
        file=out,
        flush=True,
    )

    def say(i: int, result: CaseResult) -> None:
        print(f"[{i + 1:2d}/{len(cases)}]" + result_line(result)[1:], file=out, flush=True)

    specified = load_controller(suite.suite.controller)[0].law  # what the law cases expect
    results = run_suite(cases, vehicle, config, cal, link, progress=say, law=specified)
    run = SuiteRun(
        suite.suite.name, args.controller, vehicle.name, config.name or "custom", results
    )
    if args.junit is not None:
        run.write_junit(args.junit)
        print(f"wrote {args.junit}", file=out)
    if args.json:
        print(json.dumps(run.to_json(), indent=1))
    print(run.summary_line(), file=out)
    return 0 if run.passed else 1
