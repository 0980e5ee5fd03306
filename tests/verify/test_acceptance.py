"""The shipped ECU acceptance suite: it passes, with the same verdict case by case, on the
in-process controller, the Python software ECU and the C ECU task (SIL) over the virtual bus;
the C and Python ECUs give the same record tick for tick on the frame cases; and it fails,
naming the cases, when the controller or the ECU is wrong."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from hstv_hil.cli import main
from hstv_hil.closedloop import controller_on
from hstv_hil.config import ConfigError
from hstv_hil.model.params import load_vehicle
from hstv_hil.realtime.telemetry import WALL_CLOCK_CHANNELS
from hstv_hil.verify.acceptance.runner import CaseResult, LinkSetup, run_suite
from hstv_hil.verify.acceptance.suite import load_suite

SUITE, _ = load_suite("ecu-acceptance")


def have_compiler() -> str | None:
    from hstv_hil.firmware import build

    try:
        build.compiler()
        build.load()
    except ConfigError as exc:
        return f"skipped: no C compiler ({exc})"
    return None


NO_CC = have_compiler()


def run(link: str, controller: str = "paper", vehicle: str = "hstv-18t", **kw: object):  # type: ignore[no-untyped-def]
    v = load_vehicle(vehicle)
    config, cal = controller_on(v, controller)
    return run_suite(SUITE.case, v, config, cal, LinkSetup(link), **kw)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def results() -> dict[str, list[CaseResult]]:
    links = ["in-process", "virtual-ecu"] + ([] if NO_CC else ["sil"])
    return {link: run(link, keep=link != "in-process") for link in links}


def test_the_suite_covers_what_the_issue_names() -> None:
    names = [c.name for c in SUITE.case]
    assert len(names) >= 25
    for prefix in ("fsm-", "pivot-", "fault-", "curvature-gear-", "can-"):
        assert any(n.startswith(prefix) for n in names), prefix
    assert sum(c.needs == "frames" for c in SUITE.case) >= 5


def test_every_case_passes_on_every_link_with_the_same_verdicts(
    results: dict[str, list[CaseResult]],
) -> None:
    for link, res in results.items():
        bad = [
            f"{r.name}: {r.verdict} {r.message}" for r in res if r.verdict not in ("pass", "skip")
        ]
        assert not bad, (link, bad)
    # the same verdicts everywhere; skipped only where the link lacks what a case needs:
    # frames (in-process has none) or XCP (only the C ECU answers it)
    for link, res in results.items():
        for case, r in zip(SUITE.case, res, strict=True):
            missing = (case.needs == "frames" and link == "in-process") or (
                case.needs_xcp and link != "sil"
            )
            assert r.verdict == ("skip" if missing else "pass"), (link, case.name)
    assert sum(c.needs_xcp for c in SUITE.case) >= 3


@pytest.mark.skipif(NO_CC is not None, reason=NO_CC or "")
def test_the_c_ecu_records_what_the_python_ecu_records(
    results: dict[str, list[CaseResult]],
) -> None:
    """Every case (sensor faults, lost, late, corrupted and garbage frames): the two ECUs'
    records equal in every channel but the wall-clock ones."""
    for case, py, c in zip(SUITE.case, results["virtual-ecu"], results["sil"], strict=True):
        if case.needs_xcp:
            continue  # the Python ECU has no XCP: skipped there
        assert py.record is not None and c.record is not None
        for name, column in py.record.items():
            if name not in WALL_CLOCK_CHANNELS:
                np.testing.assert_array_equal(column, c.record[name], err_msg=f"{py.name} {name}")


BROKEN = """name = "broken"
[faults]
recovery_time_s = 0.5   # the contract says 1 s
debounce_ticks = 1      # the contract says 3
"""
NAMED = {
    "fault-wheel-right-missing",
    "fault-recovery-after-recovery-time",
    "fault-short-glitch-debounced",
    "fault-wheel-out-of-range",
}


@pytest.mark.parametrize("link", ["in-process", "sil"])
def test_a_broken_controller_config_fails_the_cases_that_check_it(
    tmp_path: Path, link: str, capsys: pytest.CaptureFixture[str]
) -> None:
    if link == "sil" and NO_CC:
        pytest.skip(NO_CC)
    config = tmp_path / "broken.toml"
    config.write_text(BROKEN)
    junit = tmp_path / "a.xml"
    args = ["test", "ecu-acceptance", "--controller", link, "--controller-config", str(config)]
    args += ["--case", "fault-*", "--junit", str(junit), "--json"]
    assert main(args) == 1
    out = json.loads(capsys.readouterr().out)
    failed = {r["name"] for r in out["results"] if r["verdict"] == "fail"}
    assert failed == NAMED
    assert out["verdict"] == "FAIL" and out["failed"] == len(NAMED)
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite is not None and suite.get("failures") == str(len(NAMED))
    cases = suite.findall("testcase")
    assert len(cases) == out["cases"]
    for case in cases:
        failure = case.find("failure")
        assert (failure is not None) == (case.get("name") in NAMED)
        if failure is not None:
            assert "expect[" in (failure.get("message") or "") and " s" in (failure.text or "")


@pytest.mark.parametrize(
    ("change", "failing"),
    [
        (
            "k_max_1_m = 0.12",
            {
                "law-curvature-request",
                "law-dead-zone",
                "law-k-max-at-full-lock",
                "law-pump-makes-the-required-speed-difference",
            },
        ),
        ("dead_zone_deg = 3.0", {"law-curvature-request", "law-dead-zone"}),
    ],
)
def test_a_wrong_law_fails_the_law_cases_with_expected_and_seen(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: str, failing: set[str]
) -> None:
    """A k_max 20 % off, a dead zone 1 deg wide: the law cases compare with the suite's own
    law (paper.toml), not with what the ECU reports, and name both numbers."""
    paper = (Path(__file__).parents[2] / "configs" / "controller" / "paper.toml").read_text()
    key = change.split(" = ")[0]
    wrong = "\n".join(change if line.startswith(key) else line for line in paper.splitlines())
    config = tmp_path / "wrong.toml"
    config.write_text(wrong)
    args = ["test", "ecu-acceptance", "--controller-config", str(config), "--case", "law-*"]
    assert main([*args, "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert {r["name"] for r in out["results"] if r["verdict"] == "fail"} == failing
    if "k_max" in change:
        k_max = next(r for r in out["results"] if r["name"] == "law-k-max-at-full-lock")
        assert "(compared: k_req = 0.12; k_max = 0.1)" in k_max["message"]
        pump = next(r for r in out["results"] if r["name"].startswith("law-pump"))
        assert "dw_law_rad_s = 5.6" in pump["message"]  # Eq. 14 at the plant's speed


def test_an_ecu_with_a_slower_sensor_timeout_fails_the_timeout_cases(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The Python ECU waiting 8 cycles instead of 3 before its safe mode."""
    import hstv_hil.realtime.links as links

    monkeypatch.setattr(links, "ECU_TIMEOUT_CYCLES", 8)
    cases = tuple(c for c in SUITE.case if c.name.startswith("can-sensor"))
    v = load_vehicle("hstv-18t")
    config, cal = controller_on(v, "paper")
    res = {r.name: r for r in run_suite(cases, v, config, cal, LinkSetup("virtual-ecu"))}
    assert res["can-sensor-frames-timeout"].verdict == "fail"
    assert "sensor_frames_timeout" in res["can-sensor-frames-timeout"].message
    assert res["can-sensor-length-rejected"].verdict == "fail"
    assert res["can-sensor-checksum-rejected"].verdict == "pass"  # 2 ticks: no timeout either way


def test_the_suite_on_the_32_t_vehicle_in_process() -> None:
    res = run("in-process", vehicle="hstv-32t")
    assert all(r.verdict in ("pass", "skip") for r in res), [
        (r.name, r.message) for r in res if r.verdict not in ("pass", "skip")
    ]


def test_text_summary_and_exit_codes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["test", "ecu-acceptance", "--case", "fsm-*"]) == 0
    out = capsys.readouterr().out
    assert "PASS  fsm-straight-to-trn-default" in out
    assert out.strip().splitlines()[-1].endswith("- PASS")
    assert main(["test", "ecu-acceptance", "--case", "nothing-*"]) == 2
    assert "matches no case" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[suite]\nname = "x"\n[[case]]\nname = "a"\nscenario = "step-steer"\n'
        '[[case.expect]]\ncheck = "h = 0"\n'
    )
    assert main(["test", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "case 'a'" in err[0] and "not an expression" in err[0]
    assert main(["test", "ecu-acceptance", "--controller", "can"]) == 2
