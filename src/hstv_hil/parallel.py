"""Many independent cases on one executor: in this process, or on dask.distributed.

``executor(workers, scheduler)`` gives a serial executor for one worker and no scheduler,
else a dask ``Client``: on a LocalCluster of ``workers`` single-threaded processes on
127.0.0.1, or on an existing scheduler (``tcp://HOST:PORT``). Both run the same ``call``
around the case function, so a case gives the same outcome on either.

Every case has an outcome: an exception in the case is ``failed`` with its text; a case whose
worker died more often than the scheduler allows (distributed's ``allowed-failures``; each
death re-runs it on another worker) is ``failed`` with that reason. Outcomes arrive as they
complete, each with its case's index, so the caller can keep them as they come.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from hstv_hil.config import ConfigError

CaseFunction = Callable[[Any], Any]


@dataclass(frozen=True)
class Outcome:
    index: int
    status: str  # "ok" | "failed"
    result: Any = None  # what the case function returned; None if it failed
    error: str = ""
    wall_s: float = 0.0
    worker: str = ""
    versions: dict[str, str] | None = None  # the worker's, with its first outcome only

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def versions() -> dict[str, str]:
    """What the numbers depend on besides the inputs: this process's code and libraries."""
    import platform
    from importlib.metadata import version

    from hstv_hil import __version__

    out = {"hstv_hil": __version__, "python": platform.python_version()}
    for name in ("numpy", "scipy", "numba", "python-can", "dask", "pyarrow"):
        out[name] = version(name)
    out["platform"] = platform.platform()
    return out


_REPORTED: list[bool] = []  # this process has sent its versions with an outcome


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _first_versions() -> dict[str, str] | None:
    if _REPORTED:
        return None
    _REPORTED.append(True)
    return versions()


def call(fn: CaseFunction, index: int, case: Any) -> Outcome:
    """Run one case and say how it went (never raises for the case's own errors)."""
    t0 = time.perf_counter()
    try:
        result = fn(case)
    except Exception as exc:  # a failing case is recorded, never fatal
        last = traceback.extract_tb(exc.__traceback__)[-1]
        where = f" ({os.path.basename(last.filename)}:{last.lineno})"
        error = f"{type(exc).__name__}: {exc}{where}"
        wall_s = time.perf_counter() - t0
        return Outcome(
            index, "failed", error=error, wall_s=wall_s, worker=_worker_name(),
            versions=_first_versions(),
        )  # fmt: skip
    return Outcome(
        index, "ok", result, wall_s=time.perf_counter() - t0, worker=_worker_name(),
        versions=_first_versions(),
    )  # fmt: skip


class Executor:
    """Serial: every case in this process, in order."""

    workers = 1
    where = "serial, in this process"

    def run(self, fn: CaseFunction, cases: Sequence[tuple[int, Any]]) -> Iterator[Outcome]:
        for index, case in cases:
            yield call(fn, index, case)

    def close(self) -> None:
        pass

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: A worker's statistical profiler samples the running case's stack every 10 ms (taking the
#: GIL), its monitors wake every 20-500 ms: with the defaults a 20 s steady turn took 24 %
#: longer on a worker than serially, with these 4-6 % (median over 400 cases). Set for the
#: workers we start; an external ``dask worker`` takes them as environment variables
#: (docs/sweeps.md).
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
}


#: Cases submitted ahead per worker: enough to keep each busy between results, few enough
#: that a worker's death costs little.
IN_FLIGHT_PER_WORKER = 2
WAIT_NOTE_S = 5.0  # a scheduler with no worker: said this often


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class DaskExecutor(Executor):
    def __init__(self, workers: int = 2, scheduler: str | None = None) -> None:
        import dask
        from dask.distributed import Client, LocalCluster

        dask.config.set(QUIET_WORKERS)  # the nannies hand this config to their workers

        if scheduler:
            try:
                self._client = Client(scheduler, timeout="10s")
            except OSError as exc:
                raise ConfigError(f"--scheduler {scheduler}: cannot connect ({exc})") from exc
            self._cluster = None
            self.where = f"scheduler {scheduler}"
            self._wait_for_workers(scheduler)
        else:
            with _sigint_ignored():  # the workers start with it ignored (inherited)
                self._cluster = LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,  # the plant is one thread; one case per core
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                )
            self._client = Client(self._cluster)
            from hstv_hil._worker_plugins import IgnoreSigint

            self._client.register_plugin(IgnoreSigint())  # and on a restarted worker too
            self.where = f"LocalCluster of {workers} processes"
        self.workers = max(1, len(self._client.scheduler_info()["workers"]))

    def _wait_for_workers(self, scheduler: str) -> None:
        """A scheduler without workers would take the cases and never run them: say so
        every WAIT_NOTE_S until one connects."""
        while not self._client.scheduler_info()["workers"]:
            try:
                self._client.wait_for_workers(1, timeout=WAIT_NOTE_S)
            except TimeoutError:
                print(
                    f"hstv-hil: waiting for workers (0 connected to {scheduler}): start one "
                    f"with `dask worker {scheduler}`; Ctrl-C stops",
                    file=sys.stderr,
                    flush=True,
                )

    def run(self, fn: CaseFunction, cases: Sequence[tuple[int, Any]]) -> Iterator[Outcome]:
        """Outcomes as they complete. At most IN_FLIGHT_PER_WORKER cases a worker are
        submitted at a time, and each future is released once its outcome is taken: a
        result the client still held was recomputed when the worker holding it died (a
        worker killed at 73 % re-ran 42 of 120 cases); now only what it had not delivered."""
        from dask.distributed import as_completed

        run = uuid.uuid4().hex[:8]  # keys name the case: case-<index>-<run>
        todo = iter(cases)
        futures: dict[Any, int] = {}
        flow = as_completed()

        def submit_next() -> None:
            for index, case in todo:
                future = self._client.submit(call, fn, index, case, key=f"case-{index}-{run}")
                futures[future] = index
                flow.add(future)
                return

        for _ in range(IN_FLIGHT_PER_WORKER * self.workers):
            submit_next()
        try:
            for future in flow:
                index = futures.pop(future)
                try:
                    outcome = future.result()
                except Exception as exc:  # KilledWorker: it died with the case too often
                    outcome = Outcome(index, "failed", error=f"{type(exc).__name__}: {exc}")
                future.release()
                submit_next()
                yield outcome
        finally:
            self._client.cancel(list(futures))

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def executor(workers: int = 1, scheduler: str | None = None) -> Executor:
    if workers < 1:
        raise ConfigError(f"--workers {workers}: must be >= 1")
    if scheduler is None and workers == 1:
        return Executor()
    return DaskExecutor(workers, scheduler)


def run_all(
    fn: CaseFunction,
    cases: Sequence[Any],
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[Outcome]:
    """Every case's outcome, in the cases' order."""
    out: dict[int, Outcome] = {}
    with executor(workers) as ex:
        for outcome in ex.run(fn, list(enumerate(cases))):
            out[outcome.index] = outcome
            if progress is not None:
                progress(len(out), len(cases))
    return [out[i] for i in range(len(cases))]


def results(
    fn: CaseFunction,
    cases: Sequence[Any],
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
    name: Callable[[int], str] = str,
) -> list[Any]:
    """Every case's result in order, for a verification: it does not go on past a failed
    case (``name(index)`` says which in the error)."""
    outcomes = run_all(fn, cases, workers, progress)
    failed = [o for o in outcomes if not o.ok]
    if failed:
        raise RuntimeError(f"{name(failed[0].index)} failed: {failed[0].error}")
    return [o.result for o in outcomes]
