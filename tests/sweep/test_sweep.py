"""`hstv-hil sweep`: specs and designs, the Parquet dataset, resume, failures, and the same
results serially, on a LocalCluster, and on a real scheduler with two worker processes
(one of them killed mid-sweep)."""

from __future__ import annotations

import collections
import contextlib
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from hstv_hil.cli import main
from hstv_hil.config import ConfigError
from hstv_hil.sweep.dataset import read_results
from hstv_hil.sweep.run import run_sweep
from hstv_hil.sweep.spec import load_spec, parse_spec

BIN = Path(sys.executable).parent
SMALL = """
description = "16 short steady turns"
metrics = ["k_rel_err", "k_actual_1_m", "steady", "pressure_max_pa", "ticks_trn_default"]
[case]
kind = "steady-turn"
gyro = false
duration_s = 5.0
[design]
kind = "grid"
[[vary]]
name = "gear"
values = ["1", "2"]
[[vary]]
name = "engine_rpm"
low = 1400.0
high = 2000.0
steps = 2
[[vary]]
name = "k_req_1_m"
values = [0.005, 0.012]
[[vary]]
name = "soil.mu_y_max"
values = [0.5, 0.7]
"""


def spec_file(tmp: Path, text: str = SMALL, name: str = "small") -> Path:
    path = tmp / f"{name}.toml"
    path.write_text(text, encoding="utf-8")
    return path


def rows_by_index(out: Path) -> dict[int, dict[str, Any]]:
    table = read_results(out).to_pylist()
    drop = ("wall_s", "worker")
    return {r["index"]: {k: v for k, v in r.items() if k not in drop} for r in table}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[int, Any]]:
    """The small sweep run serially, in this process."""
    tmp = tmp_path_factory.mktemp("reference")
    spec = load_spec(str(spec_file(tmp)))
    run = run_sweep(spec, tmp / "out", workers=1)
    assert (run.ok, run.failed) == (16, 0)
    return spec_file(tmp), rows_by_index(tmp / "out")


# ---------------------------------------------------------------------------- specs, designs


def test_the_shipped_spec_has_400_steady_turns_over_four_factors() -> None:
    spec = load_spec("steady-turns")
    cases = spec.cases()
    assert len(cases) == 400 and spec.design == "sobol"
    assert {c["gear"] for c in cases} == {"1", "2", "3", "4"}
    assert all(1300.0 <= c["engine_rpm"] <= 2200.0 for c in cases)
    assert all(0.5 <= c["soil.mu_y_max"] <= 0.9 for c in cases)
    assert load_spec("steady-turns").cases() == cases  # the same spec, the same cases


@pytest.mark.parametrize("design", ["random", "sobol", "lhs"])
def test_random_and_quasi_random_designs_fill_the_ranges(design: str, tmp_path: Path) -> None:
    text = SMALL.replace('kind = "grid"', f'kind = "{design}"\ncases = 64\nseed = 3')
    text = text.replace("steps = 2\n", "")
    cases = load_spec(str(spec_file(tmp_path, text))).cases()
    rpm = sorted(c["engine_rpm"] for c in cases)
    assert len(cases) == 64 and 1400.0 <= rpm[0] < 1450.0 and 1950.0 < rpm[-1] <= 2000.0
    assert {c["gear"] for c in cases} == {"1", "2"}
    if design == "lhs":  # one point in each of the 64 strata of every factor
        strata = sorted(int((r - 1400.0) / 600.0 * 64) for r in rpm)
        assert strata == list(range(64))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("[design]", "[design]\ncolour = 1"), "design.colour: unknown key"),
        (('kind = "grid"', 'kind = "taguchi"'), "one of grid, random, sobol, lhs"),
        (("steps = 2\n", ""), "grid design: give engine_rpm steps"),
        (('name = "gear"', 'name = "gears"'), "gears: not a field of a steady-turn case"),
        (('"soil.mu_y_max"', '"soil.grip"'), "soil.grip: unknown key"),
        (('"k_rel_err"', '"lap_time_s"'), "metric 'lap_time_s'"),
        (("low = 1400.0", "low = 2400.0"), "need low <= high"),
        (('[case]\nkind = "steady-turn"', '[case]\nkind = "drift"'), "kind = one of"),
    ],
)
def test_a_bad_spec_is_refused_before_anything_runs(
    edit: tuple[str, str], message: str, tmp_path: Path
) -> None:
    text = SMALL.replace(*edit)
    assert text != SMALL
    with pytest.raises(ConfigError, match=message):
        load_spec(str(spec_file(tmp_path, text)))


def test_an_unknown_top_level_key_names_what_is_allowed() -> None:
    with pytest.raises(
        ConfigError,
        match="allowed: description, case, design, vary, cross, derive, constraint, metrics",
    ):
        parse_spec({"case": {"kind": "lap"}, "cases": 3}, "", "x")


# ---------------------------------------------------------------------------- the dataset


def test_the_dataset_holds_inputs_metrics_and_the_spec(reference: tuple[Path, Any]) -> None:
    spec_path, rows = reference
    assert sorted(rows) == list(range(16))
    r = rows[0]
    assert r["status"] == "ok" and r["error"] == ""
    assert {"in.gear", "in.engine_rpm", "in.k_req_1_m", "in.soil.mu_y_max"} <= set(r)
    assert {"k_rel_err", "k_actual_1_m", "steady", "pressure_max_pa", "ticks_trn_default"} <= set(r)

    # the plant's yaw rate / speed against the request: without a gyro the slip map holds
    # k_actual at k_req on the soil it was fitted on (mu_y 0.7); on looser soil the tracks
    # slip less in the turn, which the map does not know: tighter turns
    def err(mu: float) -> list[float]:
        return [
            x["k_actual_1_m"] / x["in.k_req_1_m"] - 1
            for x in rows.values()
            if x["in.soil.mu_y_max"] == mu
        ]

    assert max(abs(e) for e in err(0.7)) <= 0.02
    assert sum(err(0.5)) / 8 > sum(err(0.7)) / 8 + 0.005
    out = spec_path.parent / "out"
    part = sorted((out / "results").glob("part-*.parquet"))[0]
    meta = pq.read_schema(part).metadata
    assert b"16 short steady turns" in meta[b"hstv_hil.spec"]
    assert json.loads(meta[b"hstv_hil.versions"])["hstv_hil"]
    info = json.loads((out / "sweep.json").read_text())
    assert info["cases"] == 16 and info["digest"] == load_spec(str(spec_path)).digest


def test_a_rerun_skips_what_is_done_and_another_spec_is_refused(
    reference: tuple[Path, Any], tmp_path: Path
) -> None:
    spec_path, rows = reference
    out = tmp_path / "out"
    shutil.copytree(spec_path.parent / "out", out)
    parts = sorted((out / "results").glob("part-*.parquet"))
    # as if the sweep had stopped after its first batch: the rest is run, nothing twice
    table = pq.read_table(parts[0]).slice(0, 5)
    for p in parts:
        p.unlink()
    pq.write_table(table, out / "results" / "part-000001.parquet")
    run = run_sweep(load_spec(str(spec_path)), out, workers=1)
    assert (run.skipped, run.ok) == (5, 11)
    assert rows_by_index(out) == rows
    again = run_sweep(load_spec(str(spec_path)), out, workers=1)
    assert (again.skipped, again.ok + again.failed) == (16, 0)
    other = spec_file(tmp_path, SMALL.replace("duration_s = 5.0", "duration_s = 6.0"), "other")
    with pytest.raises(ConfigError, match="holds the results of another spec"):
        run_sweep(load_spec(str(other)), out, workers=1)
    # other metrics are other columns: refused too, not a dataset that no longer reads
    fewer = spec_file(tmp_path, SMALL.replace('"steady", ', ""), "fewer")
    with pytest.raises(ConfigError, match="holds the results of another spec"):
        run_sweep(load_spec(str(fewer)), out, workers=1)


def test_a_failing_case_is_recorded_and_the_sweep_goes_on(tmp_path: Path) -> None:
    text = SMALL.replace("values = [0.005, 0.012]", "values = [0.005, 0.5]")  # beyond lock
    text = text.replace('values = ["1", "2"]', 'values = ["1"]')
    text = text.replace("values = [0.5, 0.7]", "values = [0.7]")
    run = run_sweep(load_spec(str(spec_file(tmp_path, text))), tmp_path / "out", workers=1)
    assert (run.ok, run.failed) == (2, 2)
    rows = rows_by_index(tmp_path / "out").values()
    failed = [r for r in rows if r["status"] == "failed"]
    assert all("beyond this law's reach" in r["error"] for r in failed)
    assert all(r["k_rel_err"] is None for r in failed)


def test_a_case_past_its_timeout_is_stopped_and_recorded_failed(tmp_path: Path) -> None:
    """timeout_s stops a running case (checked every simulated second), on the C core's
    compiled loop and on the Python controller alike; a resume with more time retries it.
    1 us of wall time is past at the first check whatever the machine's speed (0.05 s was a
    race: a fast day ran the C core's 60 s in less)."""
    text = SMALL.replace('values = ["1", "2"]', 'values = ["1"]').replace("steps = 2", "steps = 1")
    text = text.replace("duration_s = 5.0", 'duration_s = 60.0\ncore = "auto"')
    fast = text.replace("values = [0.5, 0.7]", "values = [0.7]")
    spec = load_spec(str(spec_file(tmp_path, "timeout_s = 1e-6\n" + fast)))
    assert spec.timeout_s == 1e-6 and len(spec.cases()) == 2
    run = run_sweep(spec, tmp_path / "out", workers=1)
    assert (run.ok, run.failed) == (0, 2)
    rows = rows_by_index(tmp_path / "out").values()
    assert all(
        r["error"].startswith("TimeoutError: timeout_s = 1e-06: stopped after") for r in rows
    )
    python = fast.replace('core = "auto"', 'core = "python"')
    run = run_sweep(
        load_spec(str(spec_file(tmp_path, "timeout_s = 1e-6\n" + python, "py"))),
        tmp_path / "py",
        workers=1,
    )
    assert run.failed == 2
    assert "TimeoutError" in rows_by_index(tmp_path / "py")[0]["error"]
    more = load_spec(str(spec_file(tmp_path, "timeout_s = 600\n" + fast)))
    assert more.digest == spec.digest  # the time given is not the spec's content
    run = run_sweep(more, tmp_path / "out", workers=1, retry_failed=True)
    assert (run.retried, run.ok) == (2, 2)


def test_retry_failed_runs_the_failed_cases_again_in_their_place(tmp_path: Path) -> None:
    text = SMALL.replace("values = [0.005, 0.012]", "values = [0.005, 0.5]")  # beyond lock
    text = text.replace('values = ["1", "2"]', 'values = ["1"]')
    text = text.replace("values = [0.5, 0.7]", "values = [0.7]")
    spec, out = load_spec(str(spec_file(tmp_path, text))), tmp_path / "out"
    assert (run_sweep(spec, out, workers=1).failed, run_sweep(spec, out, workers=1).skipped) == (
        2,
        4,
    )
    again = run_sweep(spec, out, workers=1, retry_failed=True)
    assert (again.retried, again.skipped, again.failed) == (2, 2, 2)  # they fail again: the law
    assert sorted(read_results(out).column("index").to_pylist()) == [0, 1, 2, 3]  # once each


def test_failed_cases_fail_the_command_unless_allowed(tmp_path: Path) -> None:
    text = SMALL.replace("values = [0.005, 0.012]", "values = [0.005, 0.5]")  # beyond lock
    text = text.replace('values = ["1", "2"]', 'values = ["1"]').replace("steps = 2", "steps = 1")
    text = text.replace("values = [0.5, 0.7]", "values = [0.7]")
    spec = spec_file(tmp_path, text)
    args = ["sweep", str(spec), "--workers", "1", "--json"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 1  # 1 of 2 failed
    assert main([*args, "--out", str(tmp_path / "b"), "--allow-failures", "0.5"]) == 0


PROVENANCE = """
[case]
kind = "steady-turn"
vehicle = "VEHICLE"
gyro = false
duration_s = 1.0
gear = "2"
engine_rpm = 1600.0
[design]
kind = "grid"
[[vary]]
name = "k_req_1_m"
values = [0.005, 0.01, 0.015]
"""


def test_a_resume_refuses_an_edited_vehicle_or_other_code(tmp_path: Path) -> None:
    """The rows of a sweep are computed from its files and its code: after the vehicle file
    changed, or the code, a resume would put rows of two vehicles (or plants) under one
    key. Refused naming the file; the code change only with --allow-code-change, recorded."""
    vehicle = tmp_path / "my-vehicle.toml"
    shipped = Path(__file__).parents[2] / "configs" / "vehicle" / "hstv-18t.toml"
    vehicle.write_text(shipped.read_text(encoding="utf-8"), encoding="utf-8")
    spec = load_spec(str(spec_file(tmp_path, PROVENANCE.replace("VEHICLE", str(vehicle)))))
    out = tmp_path / "out"
    assert run_sweep(spec, out, workers=1).ok == 3
    info = json.loads((out / "sweep.json").read_text())
    held = info["inputs"][f"vehicle:{vehicle}"]
    assert held["text"] == vehicle.read_text(encoding="utf-8") and len(held["sha256"]) == 64
    assert any(k.startswith("calibration:") for k in info["inputs"])
    assert len(info["code"]["source_sha256"]) == 64
    vehicle.write_text(re.sub(r"mass_kg = ([0-9.]+)", r"mass_kg = \g<1>1", held["text"]))
    with pytest.raises(ConfigError, match=f"{vehicle.name} changed since this sweep began"):
        run_sweep(spec, out, workers=1)
    vehicle.write_text(held["text"], encoding="utf-8")  # restored: the resume goes on
    assert run_sweep(spec, out, workers=1).skipped == 3
    info["code"]["source_sha256"] = "0" * 64  # as if another version had run it
    (out / "sweep.json").write_text(json.dumps(info))
    with pytest.raises(ConfigError, match="the code differs from the sweep's"):
        run_sweep(spec, out, workers=1)
    run_sweep(spec, out, workers=1, allow_code_change=True)
    changes = json.loads((out / "sweep.json").read_text())["code_changes"]
    assert len(changes) == 1 and "the code differs" in changes[0]["change"]


def test_a_second_client_on_one_output_is_refused(tmp_path: Path) -> None:
    """Two clients on one --out both ran everything (130 rows for 120 cases): the output
    is locked by the first; a lock whose process is gone is taken over."""
    import socket

    spec = load_spec(str(spec_file(tmp_path, PROVENANCE.replace("VEHICLE", "hstv-18t"))))
    out = tmp_path / "out"
    out.mkdir()
    lock = out / ".lock"
    lock.write_text(json.dumps({"pid": os.getppid(), "host": socket.gethostname()}))
    with pytest.raises(ConfigError, match=f"in use by pid {os.getppid()}"):
        run_sweep(spec, out, workers=1)
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    lock.write_text(json.dumps({"pid": int(gone.stdout), "host": socket.gethostname()}))
    assert run_sweep(spec, out, workers=1).ok == 3
    assert not lock.exists()


def test_one_case_alone_reproduces_its_row(reference: tuple[Path, Any]) -> None:
    spec_path, rows = reference
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["sweep", str(spec_path), "--case", "5", "--json"]) == 0
    alone = json.loads(buf.getvalue())
    assert alone["metrics"]["k_rel_err"] == rows[5]["k_rel_err"]


def test_the_report_draws_and_lists_the_worst_cases(
    reference: tuple[Path, Any], tmp_path: Path
) -> None:
    spec_path, rows = reference
    out = spec_path.parent / "out"
    html = tmp_path / "r.html"
    with contextlib.redirect_stdout(io.StringIO()):
        assert (
            main(
                [
                    "sweep",
                    "report",
                    str(out),
                    "--out",
                    str(html),
                    "--metric",
                    "k_rel_err",
                    "--x",
                    "engine_rpm",
                    "--y",
                    "gear",
                ]
            )
            == 0
        )
    page = html.read_text()
    assert page.count("<img") == 1 and html.with_suffix(".png").stat().st_size > 10_000
    worst = max(rows.values(), key=lambda r: abs(r["k_rel_err"]))
    assert f"--case {worst['index']}</code>" in page
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        argv = ["sweep", "report", str(out), "--out", str(html), "--metric", "lap_time_s"]
        assert main(argv) == 2
    assert "--metric lap_time_s: not in this sweep" in err.getvalue()


def test_the_report_ranks_the_inputs_by_what_they_explain_and_fits_a_screen(
    reference: tuple[Path, Any], tmp_path: Path
) -> None:
    """The default heat map is over the two inputs that explain the most of the metric's
    variance (eta^2 checked against its definition); the figure is at most 1 100 px wide;
    a yes/no metric lists the cases where it is no."""
    import matplotlib.image

    from hstv_hil.sweep.report import explained

    spec_path, rows = reference
    html = tmp_path / "r.html"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["sweep", "report", str(spec_path.parent / "out"), "--out", str(html)]) == 0
    page = html.read_text()
    assert "<h2>k_rel_err</h2>" in page  # a steady-turn sweep's headline
    table = {k: [r[k] for r in rows.values()] for k in next(iter(rows.values()))}
    ok = list(range(len(table["index"])))
    y = np.asarray(table["k_rel_err"])
    for name in ("gear", "soil.mu_y_max"):  # by definition: between-group / total variance
        groups = [y[np.asarray(table[f"in.{name}"]) == v] for v in set(table[f"in.{name}"])]
        between = sum(g.size * (g.mean() - y.mean()) ** 2 for g in groups) / y.size
        assert explained(table, ok, "k_rel_err", name) == pytest.approx(between / y.var())
    share = sorted(
        ((explained(table, ok, "k_rel_err", a), a) for a in ("gear", "engine_rpm",
         "k_req_1_m", "soil.mu_y_max")), reverse=True,
    )  # fmt: skip
    assert f"{share[0][1]} {share[0][0]:.1%}, {share[1][1]} {share[1][0]:.1%}" in page
    width = matplotlib.image.imread(html.with_suffix(".png")).shape[1]
    assert width <= 1100
    with contextlib.redirect_stdout(io.StringIO()):
        argv = ["sweep", "report", str(spec_path.parent / "out"), "--out", str(html)]
        assert main([*argv, "--metric", "steady"]) == 0
    unsteady = [r["index"] for r in rows.values() if r["steady"] is False]
    assert f"Cases where steady is no ({len(unsteady)})" in html.read_text()


def test_a_report_of_a_sweep_where_nothing_succeeded_says_so(tmp_path: Path) -> None:
    text = SMALL.replace("values = [0.005, 0.012]", "values = [0.5]")  # beyond lock
    text = text.replace('values = ["1", "2"]', 'values = ["1"]').replace("steps = 2", "steps = 1")
    run_sweep(load_spec(str(spec_file(tmp_path, text))), tmp_path / "out", workers=1)
    html = tmp_path / "r.html"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["sweep", "report", str(tmp_path / "out"), "--out", str(html)]) == 0
    page = html.read_text()
    assert "No case gave a value of k_rel_err" in page and "Failed (2)" in page


# ---------------------------------------------------------------------------- executors


def test_a_local_cluster_gives_the_serial_results(
    reference: tuple[Path, Any], tmp_path: Path
) -> None:
    spec_path, rows = reference
    run = run_sweep(load_spec(str(spec_path)), tmp_path / "out", workers=2)
    assert run.where == "LocalCluster of 2 processes" and run.ok == 16
    assert rows_by_index(tmp_path / "out") == rows
    workers = {r["worker"] for r in read_results(tmp_path / "out").to_pylist()}
    assert len(workers) == 2  # both processes ran cases


def dask_worker(address: str, name: str, log: Any, env: dict[str, str]) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [
            str(BIN / "dask"),
            "worker",
            address,
            "--nthreads",
            "1",
            "--no-nanny",
            "--no-dashboard",
            "--name",
            name,
            "--host",
            "127.0.0.1",
        ],
        stdout=log,
        stderr=log,
        env=env,
    )


@contextlib.contextmanager
def dask_cluster(
    tmp: Path, workers: int = 2
) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """`dask scheduler` and `dask worker` processes on 127.0.0.1, as a user starts them."""
    info = tmp / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    log = open(tmp / "dask.log", "wb")  # noqa: SIM115
    procs = [
        subprocess.Popen(
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(info),
            ],
            stdout=log,
            stderr=log,
            env=env,
        )
    ]
    try:
        deadline = time.monotonic() + 120
        while not info.exists() or not info.read_text().strip():
            assert procs[0].poll() is None and time.monotonic() < deadline, "no scheduler"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        procs += [dask_worker(address, f"w{n}", log, env) for n in range(workers)]
        from dask.distributed import Client

        if workers:
            with Client(address, timeout="60s") as client:
                client.wait_for_workers(workers, timeout=120)
        yield address, procs
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=30)
        log.close()


def test_a_real_scheduler_with_two_workers_gives_the_same_results(
    reference: tuple[Path, Any], tmp_path: Path
) -> None:
    spec_path, rows = reference
    with dask_cluster(tmp_path) as (address, procs):
        done = subprocess.run(
            [
                str(BIN / "hstv-hil"),
                "sweep",
                str(spec_path),
                "--scheduler",
                address,
                "--out",
                str(tmp_path / "out"),
                "--json",
            ],
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert done.returncode == 0, done.stderr
        out = json.loads(done.stdout)
        assert out["executor"] == f"scheduler {address}" and out["workers"] == 2
        assert (out["ok"], out["failed"]) == (16, 0)
        assert rows_by_index(tmp_path / "out") == rows
        # each worker's versions recorded; the same installation: no warning
        held = json.loads((tmp_path / "out" / "sweep.json").read_text())
        assert len(held["workers"]) == 2 and "warning: worker" not in done.stderr
        assert all(v["numba"] == held["versions"]["numba"] for v in held["workers"].values())
    assert all(p.poll() is not None for p in procs)  # stopped after


def test_a_scheduler_without_workers_says_so_until_one_comes(
    reference: tuple[Path, Any], tmp_path: Path
) -> None:
    spec_path, rows = reference
    with dask_cluster(tmp_path, workers=0) as (address, procs):
        sweep = subprocess.Popen(
            [str(BIN / "hstv-hil"), "sweep", str(spec_path), "--scheduler", address,
             "--out", str(tmp_path / "out"), "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert sweep.stderr is not None
        for line in sweep.stderr:  # the wait is said before any worker exists
            if "waiting for workers (0 connected" in line:
                break
        with open(tmp_path / "worker.log", "wb") as log:
            procs.append(dask_worker(address, "late", log, dict(os.environ)))
            out, _ = sweep.communicate(timeout=600)
        assert sweep.returncode == 0 and json.loads(out)["ok"] == 16
        assert rows_by_index(tmp_path / "out") == rows


def test_a_worker_killed_mid_sweep_loses_and_duplicates_nothing(
    reference: tuple[Path, Any], tmp_path: Path
) -> None:
    """SIGKILL to one worker while it runs a case: the scheduler gives that case to the other
    worker; every case is in the dataset once, with the serial run's results (that run on
    the C core, this one on the Python controller: a case lasts long enough to be caught
    running, and the figures are the same bit for bit)."""
    _, rows = reference
    spec_path = spec_file(tmp_path, SMALL.replace("[case]\n", '[case]\ncore = "python"\n'))
    from dask.distributed import Client

    with dask_cluster(tmp_path) as (address, procs), Client(address) as watcher:
        result: dict[str, Any] = {}
        watcher.get_task_stream()  # the scheduler records the tasks from its first call on
        t0 = time.time()
        thread = threading.Thread(
            target=lambda: result.update(
                run=run_sweep(load_spec(str(spec_path)), tmp_path / "out", scheduler=address)
            )
        )
        thread.start()
        victim = procs[1]
        victim_address = None
        deadline = time.monotonic() + 300
        while victim_address is None:  # wait until the victim is running a case
            assert thread.is_alive() and time.monotonic() < deadline, "the sweep ended first"
            for addr, keys in watcher.processing().items():
                info = watcher.scheduler_info()["workers"].get(addr, {})
                if keys and info.get("name") == "w0":
                    victim_address, running = addr, keys
            time.sleep(0.02)
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=30)
        thread.join(timeout=600)
        # every task the workers finished, from the scheduler: a case computed twice (its
        # result held by the client while its worker died) would be there twice
        finished = [t["key"] for t in watcher.get_task_stream(start=t0)]
    computed = collections.Counter(int(str(k).split("-")[1]) for k in finished)
    assert sorted(computed) == list(range(16)) and set(computed.values()) == {1}, computed
    run = result["run"]
    assert run.ok + run.failed == 16
    got = rows_by_index(tmp_path / "out")
    assert sorted(got) == list(range(16))  # each case once
    assert len(read_results(tmp_path / "out")) == 16
    ok = {i: r for i, r in got.items() if r["status"] == "ok"}
    same = [i for i in ok if {**ok[i], "key": ""} == {**rows[i], "key": ""}]  # key: the core
    assert same == list(ok)
    killed_case = int(str(running[0]).split("-")[1])
    # re-run on the survivor (or, had it died there too often, recorded as failed)
    assert killed_case in ok or "KilledWorker" in got[killed_case]["error"]


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_ctrl_c_and_sigterm_keep_every_finished_case(
    tmp_path: Path, signum: signal.Signals, code: int
) -> None:
    """SIGINT (or SIGTERM, what batch schedulers send) once the progress line says cases are
    done: exit 130 (143), and the dataset holds exactly the cases the last progress line
    counts, each once (the rest a re-run's)."""
    # the Python controller: ~1 s a case, so that the signal finds cases still to run
    text = SMALL.replace("duration_s = 5.0", 'duration_s = 20.0\ncore = "python"')
    text = text.replace('kind = "grid"', 'kind = "random"\ncases = 80').replace("steps = 2\n", "")
    spec = spec_file(tmp_path, text)
    proc = subprocess.Popen(
        [
            str(BIN / "hstv-hil"),
            "sweep",
            str(spec),
            "--workers",
            "1",
            "--out",
            str(tmp_path / "out"),
            "--json",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stderr is not None
    for line in proc.stderr:  # the first progress line: at least one case is done
        if line.startswith("sweep: ") and not line.startswith("sweep: 0/"):
            break
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    result = json.loads(out)
    assert result["interrupted"] is True and 1 <= result["ok"] < 80
    assert result["stopped_by"] == signum.name
    last = [ln for ln in err.splitlines() if ln.startswith("sweep: ")][-1]
    assert last.startswith(f"sweep: {result['ok']}/80 done")
    rows = read_results(tmp_path / "out").to_pylist()
    assert len(rows) == len({r["index"] for r in rows}) == result["ok"]
    assert all(r["status"] == "ok" for r in rows)


def test_ctrl_c_at_a_terminal_stops_a_local_cluster_in_a_few_lines(tmp_path: Path) -> None:
    """A terminal's Ctrl-C reaches the whole process group (the client and its LocalCluster's
    workers): the client says it stopped, the workers print nothing (they printed ~65 lines
    of tracebacks)."""
    text = SMALL.replace("duration_s = 5.0", 'duration_s = 20.0\ncore = "python"')
    text = text.replace('kind = "grid"', 'kind = "random"\ncases = 40').replace("steps = 2\n", "")
    argv = [str(BIN / "hstv-hil"), "sweep", str(spec_file(tmp_path, text)), "--workers", "2"]
    proc = subprocess.Popen(
        [*argv, "--out", str(tmp_path / "out")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own group, as a shell's foreground job
    )
    assert proc.stderr is not None
    for line in proc.stderr:
        if line.startswith("sweep: ") and not line.startswith("sweep: 0/"):
            break
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and len(err.splitlines()) <= 4, err
    assert "interrupted: run it again to go on" in out


def test_scenario_and_lap_cases_measure_what_kinematics_says(tmp_path: Path) -> None:
    """Kinds scenario and lap, fields reached by dotted names: the S-manoeuvre's held yaw
    rate is k_req v (20 deg of wheel on the law's k_max, the slip map at work), and a lap's
    time is its timed distance over its mean speed."""
    scenario = spec_file(
        tmp_path,
        """
[case]
kind = "scenario"
scenario = "s-manoeuvre-steering"
[[vary]]
name = "controller.law.k_max_1_m"
values = [0.05, 0.1]
""",
        "sc",
    )
    run = run_sweep(load_spec(str(scenario)), tmp_path / "sc", workers=1)
    assert (run.ok, run.failed) == (2, 0)
    for r in read_results(tmp_path / "sc").to_pylist():
        k_req = (20.0 - 2.0) / (60.0 - 2.0) * r["in.controller.law.k_max_1_m"]
        assert r["yaw_rate_max_rad_s"] == pytest.approx(k_req * 30.0 / 3.6, rel=0.03)
        assert r["path_deviation_max_m"] < 5.0 and r["fault_ticks"] == 0
    lap = spec_file(
        tmp_path,
        """
[case]
kind = "lap"
course = "double-lane-change"
[[vary]]
name = "speed_kmh"
values = [20.0, 30.0]
""",
        "lap",
    )
    run = run_sweep(load_spec(str(lap)), tmp_path / "lap", workers=1)
    assert (run.ok, run.failed) == (2, 0)
    from hstv_hil.scenarios.course import load_course

    gates = {g.kind: g.at_m for g in load_course("double-lane-change").gates}
    length = gates["finish"] - gates["start"]  # the timed distance, along the lane centre
    for r in read_results(tmp_path / "lap").to_pylist():
        assert r["finished"] and r["clean"]
        assert r["lap_time_s"] == pytest.approx(length / (r["mean_speed_kmh"] / 3.6), rel=0.03)
