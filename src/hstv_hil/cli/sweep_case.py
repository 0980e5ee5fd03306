"""``hstv-hil sweep case DIR I``: one case of a finished (or stopped) sweep run again here,
from the spec stored with its results, exactly as the sweep ran it; its metrics compared
with the dataset's row (they must be equal: the same inputs, the same code), and, for a
scenario case, its run drawn (``--plot``) and written out (``--csv``)."""

from __future__ import annotations

import argparse
import math
import tomllib
from pathlib import Path
from typing import Any

from hstv_hil.config import ConfigError


def _row(table: Any, index: int) -> dict[str, Any]:
    rows = table.to_pylist()
    found = [r for r in rows if r["index"] == index]
    if not found:
        raise ConfigError(f"case {index}: not in this dataset (it holds {len(rows)} rows)")
    return dict(found[-1])


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return bool(a == b)


def cmd_sweep_case(args: argparse.Namespace) -> int:
    from hstv_hil.parallel import call
    from hstv_hil.sweep.cases import run_case
    from hstv_hil.sweep.dataset import metric_names, read_results
    from hstv_hil.sweep.spec import parse_spec

    if args.dir is None or args.index is None:
        raise ConfigError("sweep case DIR I: which sweep's output directory, and which case?")
    table = read_results(args.dir)
    meta = table.schema.metadata or {}
    text = meta.get(b"hstv_hil.spec", b"").decode()
    name = meta.get(b"hstv_hil.spec_name", b"sweep").decode()
    spec = parse_spec(tomllib.loads(text), text, name)
    cases = spec.cases()
    if not 0 <= args.index < len(cases):
        raise ConfigError(f"case {args.index}: this sweep has cases 0 .. {len(cases) - 1}")
    case, row = cases[args.index], _row(table, args.index)
    outcome = call(run_case, args.index, case)
    print(
        f"case {args.index} of {name} (design point {spec.points()[args.index]}): {outcome.status}"
    )
    for k, v in case.items():
        print(f"  in  {k:36s} {v}")
    differ = []
    for m in metric_names(spec):
        now, then = (outcome.result or {}).get(m), row.get(m)
        now = float(now) if isinstance(now, int | float) and not isinstance(now, bool) else now
        mark = "" if _same(now, then) else f"   (the sweep's row: {then})"
        differ += [m] if mark else []
        shown = f"{now:.6g}" if isinstance(now, float) else str(now)
        print(f"  out {m:36s} {shown}{mark}")
    if row["status"] != outcome.status:
        differ.append("status")
    print(
        "the same as the sweep's row"
        if not differ
        else f"differs from the sweep's row in {', '.join(differ)}: the code or its inputs "
        "changed since (sweep.json records the sweep's commit)"
    )
    if args.plot or args.record:
        _draw(case, f"{name} case {args.index}", args.plot, args.record)
    return 0 if outcome.ok and not differ else 1


def _draw(case: dict[str, Any], title: str, plot: Path | None, record: Path | None) -> None:
    """The case's run again with every channel: drawn, recorded (a lap: its course and path)."""
    from hstv_hil.sweep.cases import lap_run, scenario_run, turn_run

    kind = case["kind"]
    if kind == "lap":
        if record is not None:
            raise ConfigError(
                "--record: a lap case keeps its lap's path only (drawn with --plot); record a "
                "lap with hstv-hil race run"
            )
        from hstv_hil.race.plots import lap_figure

        assert plot is not None
        lap_figure(*lap_run(case), f"{title}: {case.get('course', 'double-lane-change')}", plot)
        print(f"wrote {plot}")
        return
    from hstv_hil.cli.batch import run_columns
    from hstv_hil.verify.plots import plot_run

    run = scenario_run(case) if kind == "scenario" else turn_run(case)
    columns = run_columns(run.trajectory, run.channels)
    what = case.get("scenario", "steady turn") if kind == "scenario" else "steady turn"
    if record is not None:
        write_columns(columns, record, {"case": title})
        print(f"wrote {record}")
    if plot is not None:
        plot_run(f"{title}: {what}, {case.get('controller', 'paper')}", columns, plot)
        print(f"wrote {plot}")


def write_columns(columns: dict[str, Any], path: Path, metadata: dict[str, str]) -> None:
    """Named columns of equal length (``t_s`` first) as a recording: .mf4 or .csv."""
    import numpy as np

    from hstv_hil import __version__
    from hstv_hil.record import ChannelSpec, open_writer

    names = list(columns)
    writer = open_writer(
        path, [ChannelSpec(n) for n in names], {**metadata, "version": __version__}
    )
    writer.append(np.column_stack([np.asarray(columns[n], dtype=np.float64) for n in names]))
    writer.close()
