"""Run a sweep (``hstv-hil sweep SPEC``): the cases not done yet, on the executor, each row
kept as it arrives; a progress line; Ctrl-C keeps what finished.

``compare_serial = K`` first runs K of the pending cases serially in this process (they are
kept like any other) to measure the serial throughput in the same command; the speed-up is
the executor's throughput over it, start-up of the cluster included.
"""

from __future__ import annotations

import functools
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from hstv_hil import parallel
from hstv_hil.sweep.cases import run_case
from hstv_hil.sweep.dataset import (
    ResultWriter,
    done_indices,
    drop_failed,
    locked,
    open_output,
    record_workers,
)
from hstv_hil.sweep.spec import SweepSpec


@dataclass
class SweepRun:
    cases: int
    skipped: int  # done before (resumed)
    retried: int = 0  # failed rows taken out to run again (--retry-failed)
    ok: int = 0
    failed: int = 0
    wall_s: float = 0.0
    where: str = ""
    workers: int = 1
    interrupted: bool = False
    stopped_by: str | None = None  # SIGINT or SIGTERM
    serial_runs: int = 0
    serial_wall_s: float = 0.0
    parallel_runs: int = 0
    parallel_wall_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        ran = self.ok + self.failed
        out: dict[str, Any] = {
            "cases": self.cases,
            "skipped": self.skipped,
            "retried": self.retried,
            "ok": self.ok,
            "failed": self.failed,
            "wall_s": round(self.wall_s, 3),
            "runs_per_s": round(ran / self.wall_s, 3) if self.wall_s > 0 else None,
            "executor": self.where,
            "workers": self.workers,
            "interrupted": self.interrupted,
            "stopped_by": self.stopped_by,
        }
        if self.serial_runs:
            serial = self.serial_runs / self.serial_wall_s
            out["serial_runs"] = self.serial_runs
            out["serial_runs_per_s"] = round(serial, 3)
            if self.parallel_runs and self.parallel_wall_s > 0:
                rate = self.parallel_runs / self.parallel_wall_s
                out["parallel_runs_per_s"] = round(rate, 3)
                out["speedup_vs_serial"] = round(rate / serial, 3)
        return out


class Progress:
    """done / failed / rate / ETA on one line (redrawn on a terminal, else at the first
    result and every 5 s)."""

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.total, self.stream = total, stream or sys.stderr  # stderr as it is now
        self.t0 = self._last = time.monotonic()
        self.tty = self.stream.isatty()

    def update(self, run: SweepRun, final: bool = False) -> None:
        now = time.monotonic()
        done = run.ok + run.failed
        if not (final or self.tty or done == 1 or now - self._last >= 5.0):
            return
        self._last = now
        rate = done / (now - self.t0) if now > self.t0 else 0.0
        left = self.total - done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        line = f"sweep: {done}/{self.total} done, {run.failed} failed, {rate:.2f} runs/s, ETA {eta}"
        end = "\n" if final or not self.tty else ""
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()


class Terminated(KeyboardInterrupt):
    """SIGTERM (what batch schedulers send): ended like Ctrl-C, every finished row kept."""


def _sigterm_as_interrupt() -> Callable[[], None]:
    """Turn SIGTERM into :class:`Terminated` while the sweep runs; returns the undo."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def raise_terminated(_signum: int, _frame: object) -> None:
        raise Terminated

    previous = signal.signal(signal.SIGTERM, raise_terminated)

    def undo() -> None:
        signal.signal(signal.SIGTERM, previous)

    return undo


def run_sweep(
    spec: SweepSpec,
    out: Path,
    workers: int = 2,
    scheduler: str | None = None,
    compare_serial: int = 0,
    progress: Progress | None = None,
    allow_code_change: bool = False,
    retry_failed: bool = False,
) -> SweepRun:
    cases = spec.cases()
    case_fn = functools.partial(run_case, timeout_s=spec.timeout_s)
    with locked(out):
        open_output(out, spec, cases, allow_code_change)
        retried = drop_failed(out) if retry_failed else 0
        done = done_indices(out)
        pending = [(i, c) for i, c in enumerate(cases) if i not in done]
        run = SweepRun(cases=len(cases), skipped=len(done), retried=retried)
        writer = ResultWriter(out, spec)
        progress = progress or Progress(len(pending))
        t0 = time.perf_counter()
        seen: dict[str, dict[str, str]] = {}  # each worker's versions, from its first row

        def keep(outcome: parallel.Outcome) -> None:
            if outcome.versions is not None:
                seen[outcome.worker] = outcome.versions
            writer.add(cases[outcome.index], outcome)
            if outcome.ok:
                run.ok += 1
            else:
                run.failed += 1
            progress.update(run)

        signal_back = _sigterm_as_interrupt()
        try:
            serial, rest = pending[:compare_serial], pending[compare_serial:]
            for outcome in parallel.Executor().run(case_fn, serial):
                keep(outcome)
            run.serial_runs, run.serial_wall_s = len(serial), time.perf_counter() - t0
            t1 = time.perf_counter()
            if rest:
                with parallel.executor(workers, scheduler) as ex:
                    run.where, run.workers = ex.where, ex.workers
                    for outcome in ex.run(case_fn, rest):
                        keep(outcome)
            run.parallel_runs, run.parallel_wall_s = len(rest), time.perf_counter() - t1
        except KeyboardInterrupt as exc:
            run.interrupted = True
            run.stopped_by = "SIGTERM" if isinstance(exc, Terminated) else "SIGINT"
        finally:
            signal_back()
            writer.flush()
            for line in record_workers(out, seen):
                print(f"hstv-hil: warning: {line}", file=sys.stderr)
            run.wall_s = time.perf_counter() - t0
            progress.update(run, final=True)
        return run
