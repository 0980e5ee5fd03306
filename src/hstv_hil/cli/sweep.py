"""`hstv-hil sweep SPEC` and `hstv-hil sweep report DIR`."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from hstv_hil.config import ConfigError

if TYPE_CHECKING:
    from hstv_hil.sweep.spec import SweepSpec


def cmd_sweep(args: argparse.Namespace) -> int:
    if args.spec == "report":
        return _report(args)
    if args.spec == "case":
        from hstv_hil.cli.sweep_case import cmd_sweep_case

        return cmd_sweep_case(args)
    from hstv_hil.sweep.spec import load_spec

    spec = load_spec(args.spec)
    if args.case is not None:
        return _one_case(spec, args.case, args.json)
    from hstv_hil.sweep.run import run_sweep

    out = args.out or Path("sweeps") / spec.name
    if args.compare_serial < 0:
        raise ConfigError(f"--compare-serial {args.compare_serial}: must be >= 0")
    layout, reps = spec.layout, spec.replicates
    combos = (len(layout.cases) // reps + layout.dropped) // spec.n_cases
    print(
        f"sweep {spec.name}: {len(layout.cases)} cases ({spec.n_cases} {spec.design} points"
        + (f" x {combos} crossed" if spec.crossed else "")
        + (f" x {reps} replicates" if reps > 1 else "")
        + (f"; {layout.dropped} dropped by the constraints" if layout.dropped else "")
        + (f"; each stopped after {spec.timeout_s:g} s" if spec.timeout_s else "")
        + f") -> {out}",
        file=sys.stderr,
    )
    if not 0.0 <= args.allow_failures <= 1.0:
        raise ConfigError(f"--allow-failures {args.allow_failures:g}: a fraction, 0 .. 1")
    run = run_sweep(
        spec,
        out,
        args.workers,
        args.scheduler,
        args.compare_serial,
        allow_code_change=args.allow_code_change,
        retry_failed=args.retry_failed,
    )
    result = {"spec": spec.name, "out": str(out), **run.to_json()}
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"{run.ok + run.failed} run ({run.ok} ok, {run.failed} failed), {run.skipped} done "
            f"before, in {run.wall_s:.1f} s ({run.where or 'serial, in this process'})"
            + (
                f"; {result['speedup_vs_serial']} x the serial rate"
                if "speedup_vs_serial" in result
                else ""
            )
            + (" - interrupted: run it again to go on" if run.interrupted else "")
        )
        print(f"results: {out}/results (Parquet); `hstv-hil sweep report {out}` to look at them")
    if run.interrupted:
        return 143 if run.stopped_by == "SIGTERM" else 130
    ran = run.ok + run.failed
    if run.failed and run.failed > args.allow_failures * ran:
        print(
            f"hstv-hil: {run.failed} of {ran} cases failed (allowed: "
            f"{args.allow_failures:g} of them, --allow-failures): their rows say why (error)",
            file=sys.stderr,
        )
        return 1
    return 0


def _one_case(spec: SweepSpec, index: int, as_json: bool) -> int:
    from hstv_hil.parallel import call
    from hstv_hil.sweep.cases import run_case

    cases = spec.cases()
    if not 0 <= index < len(cases):
        raise ConfigError(f"--case {index}: this sweep has cases 0 .. {len(cases) - 1}")
    outcome = call(run_case, index, cases[index])
    body = {
        "case": index,
        "inputs": cases[index],
        "status": outcome.status,
        "error": outcome.error,
        "metrics": outcome.result,
        "wall_s": round(outcome.wall_s, 3),
    }
    if as_json:
        print(json.dumps(body))
    else:
        print(
            f"case {index} of {spec.name}: {outcome.status}"
            + (f" ({outcome.error})" if outcome.error else "")
        )
        for k, v in cases[index].items():
            print(f"  in  {k:28s} {v}")
        for k, v in (outcome.result or {}).items():
            print(f"  out {k:28s} {v:.6g}" if isinstance(v, float) else f"  out {k:28s} {v}")
    return 0 if outcome.ok else 1


def _report(args: argparse.Namespace) -> int:
    from hstv_hil.sweep.report import write_report

    if args.dir is None:
        raise ConfigError("sweep report DIR: which sweep's output directory?")
    html_path = args.out or args.dir / "report.html"
    inputs = [a for a in (args.x, args.y) if a]
    files = write_report(args.dir, html_path, args.metric or None, inputs or None)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0
