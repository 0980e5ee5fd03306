"""A sweep's results: a Parquet dataset (pyarrow), one row per case.

    DIR/sweep.json            the spec's name, digest and text, the versions, the case count,
                              the code (commit, source digest) and every file the cases read
                              (text and digest: a resume refuses when any differs)
    DIR/results/part-*.parquet  rows as they finished, written in batches, each file whole
                                (written beside results/ and renamed into it: a crash loses
                                at most a batch and leaves nothing half-written in results/)

A row: ``index``, ``point`` (its design point), ``replicate``, ``key`` (digest of the
case's inputs), ``status`` (ok | failed),
``error``, ``wall_s``, ``worker``, one ``in.<factor>`` column per varied field, and the
metrics (null where the case failed). The spec and versions are also in every file's schema
metadata, so a part read alone still says where it came from.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from hstv_hil.config import ConfigError
from hstv_hil.parallel import Outcome, versions
from hstv_hil.sweep import provenance
from hstv_hil.sweep.cases import BOOL_METRICS, METRICS
from hstv_hil.sweep.spec import SweepSpec, case_key

FIXED = [
    ("index", pa.int64()),
    ("point", pa.int64()),  # the design point: cases crossed with a factor share theirs
    ("replicate", pa.int64()),  # 0 .. replicates - 1 (design.replicates)
    ("key", pa.string()),
    ("status", pa.string()),
    ("error", pa.string()),
    ("wall_s", pa.float64()),
    ("worker", pa.string()),
]


def metric_names(spec: SweepSpec) -> tuple[str, ...]:
    return spec.metrics or METRICS[spec.base["kind"]]


def schema(spec: SweepSpec) -> pa.Schema:
    fields = [pa.field(n, t) for n, t in FIXED]
    cases = spec.cases()
    for name in spec.inputs:
        kinds = {type(c[name]) for c in cases if c.get(name) is not None}
        if kinds <= {float, int}:
            tp = pa.float64()
        elif kinds == {bool}:
            tp = pa.bool_()
        else:
            tp = pa.string()
        fields.append(pa.field(f"in.{name}", tp))
    for m in metric_names(spec):
        fields.append(pa.field(m, pa.bool_() if m in BOOL_METRICS else pa.float64()))
    meta = {
        "hstv_hil.spec": spec.text,
        "hstv_hil.spec_name": spec.name,
        "hstv_hil.digest": spec.digest,
        "hstv_hil.versions": json.dumps(versions()),
    }
    return pa.schema(fields, metadata=meta)


class ResultWriter:
    """Rows in batches to part files; the batch is written every ``batch`` rows or
    ``every_s`` seconds, and whatever is left on ``flush``."""

    def __init__(self, out: Path, spec: SweepSpec, batch: int = 25, every_s: float = 5.0) -> None:
        self.dir = out / "results"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.spec, self.schema = spec, schema(spec)
        self._rows: list[dict[str, Any]] = []
        self._batch, self._every_s, self._last = batch, every_s, time.monotonic()
        self._part = 1 + max(
            (int(p.stem.split("-")[1]) for p in self.dir.glob("part-*.parquet")), default=0
        )

    def add(self, case: dict[str, Any], outcome: Outcome) -> None:
        row: dict[str, Any] = {
            "index": outcome.index,
            "point": self.spec.points()[outcome.index],
            "replicate": self.spec.layout.replicates[outcome.index],
            "key": case_key(case),
            "status": outcome.status,
            "error": outcome.error,
            "wall_s": outcome.wall_s,
            "worker": outcome.worker,
        }
        for name in self.spec.inputs:
            value = case.get(name)  # None: a when left it unset in this case
            text = self.schema.field(f"in.{name}").type == pa.string()
            row[f"in.{name}"] = str(value) if text and value is not None else value
        for m in metric_names(self.spec):
            value = (outcome.result or {}).get(m)
            row[m] = None if value is None else (bool(value) if m in BOOL_METRICS else float(value))
        self._rows.append(row)
        if len(self._rows) >= self._batch or time.monotonic() - self._last >= self._every_s:
            self.flush()

    def flush(self) -> None:
        self._last = time.monotonic()
        if not self._rows:
            return
        table = pa.Table.from_pylist(self._rows, schema=self.schema)
        path = self.dir / f"part-{self._part:06d}.parquet"
        # written beside results/, not in it: a half-written part left by a crash must not be
        # in the dataset (pq.read_table(DIR/results), pandas and polars read every file there)
        tmp = self.dir.parent / f".{path.name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, path)  # a part is there whole or not at all
        self._part += 1
        self._rows = []


def open_output(
    out: Path, spec: SweepSpec, cases: list[dict[str, Any]], allow_code_change: bool = False
) -> None:
    """Create the output, or check that it holds this spec's results computed from the same
    files and code (resume; ``provenance.check_resume``)."""
    info = out / "sweep.json"
    now_inputs, now_code = provenance.inputs(cases), provenance.code_state()
    if info.exists():
        held = json.loads(info.read_text(encoding="utf-8"))
        if held.get("digest") != spec.digest:
            raise ConfigError(
                f"--out {out}: holds the results of another spec ({held.get('spec_name')}, "
                f"digest {held.get('digest')}; this one {spec.digest}): choose another --out"
            )
        try:
            change = provenance.check_resume(held, now_inputs, now_code, allow_code_change)
        except ConfigError as exc:
            raise ConfigError(f"--out {out}: {exc}") from None
        if change is not None:  # allowed, and said where the rows are
            held.setdefault("code_changes", []).append(
                {"at": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "change": change, "code": now_code}
            )
            info.write_text(json.dumps(held, indent=1), encoding="utf-8")
        return
    out.mkdir(parents=True, exist_ok=True)
    body = {
        "spec_name": spec.name,
        "spec_path": spec.source,
        "digest": spec.digest,
        "cases": spec.n_cases,
        "spec": spec.text,
        "versions": versions(),
        "code": now_code,
        "inputs": now_inputs,
    }
    info.write_text(json.dumps(body, indent=1), encoding="utf-8")


@contextlib.contextmanager
def locked(out: Path) -> Iterator[None]:
    """One client at a time on an output: a second one would run every case again beside the
    first (130 rows for 120 cases). The lock file names its holder; one left by a process
    that is gone (same host) is taken over."""
    out.mkdir(parents=True, exist_ok=True)
    lock = out / ".lock"
    me = {"pid": os.getpid(), "host": socket.gethostname()}
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                holder = json.loads(lock.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                holder = {}
            if holder.get("host") == me["host"] and not _alive(int(holder.get("pid", -1))):
                lock.unlink(missing_ok=True)  # left by a process that is gone
                continue
            raise ConfigError(
                f"--out {out}: in use by pid {holder.get('pid', '?')} on {holder.get('host', '?')}"
                f" (its lock {lock}): wait for that sweep, or choose another --out"
            ) from None
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(me, f)
        break
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _parts(out: Path) -> list[Path]:
    return sorted((out / "results").glob("part-*.parquet"))


def record_workers(out: Path, workers: dict[str, dict[str, str]]) -> list[str]:
    """Each worker's versions into sweep.json (``workers``, kept over resumes); the lines
    that say where a worker's differ from this client's."""
    info = out / "sweep.json"
    held = json.loads(info.read_text(encoding="utf-8"))
    held.setdefault("workers", {}).update(workers)
    info.write_text(json.dumps(held, indent=1), encoding="utf-8")
    mine = versions()
    return [
        f"worker {name}: {key} {theirs[key]} (this client: {mine.get(key)})"
        for name, theirs in workers.items()
        for key in theirs
        if key != "platform" and theirs[key] != mine.get(key)
    ]


def drop_failed(out: Path) -> int:
    """Take the failed rows out of the dataset, so that they run again (``--retry-failed``);
    each part rewritten aside and renamed into place. How many rows went."""
    dropped = 0
    for part in _parts(out):
        table = pq.read_table(part)
        failed = pc.equal(table.column("status"), "failed")
        n = pc.sum(failed).as_py() or 0
        if n:
            aside = out / f".{part.name}.tmp"
            pq.write_table(table.filter(pc.invert(failed)), aside)
            os.replace(aside, part)
            dropped += n
    return dropped


def read_results(out: Path) -> pa.Table:
    """Every row of the dataset (one per case: a resumed sweep only adds cases not done)."""
    parts = _parts(out)
    if not parts:
        raise ConfigError(f"{out}: no results yet (results/part-*.parquet)")
    # promote: parts written before a column was added (a resume with --allow-code-change)
    return pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default")


def done_indices(out: Path) -> set[int]:
    return set(read_results(out).column("index").to_pylist()) if _parts(out) else set()
