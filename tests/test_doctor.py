"""`hstv-hil doctor`: every area reported with a fix where something is missing, exit 1
only when something every command needs is missing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hstv_hil.canbus.backends import BACKENDS
from hstv_hil.cli import main
from hstv_hil.gui import platform


def doctor(capsys: pytest.CaptureFixture[str]) -> tuple[int, dict[str, object]]:
    code = main(["doctor", "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_every_area_is_reported_and_this_machine_can_run(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out = doctor(capsys)
    findings = out["findings"]
    assert code == 0 and out["ok"] is True
    areas = {f["area"] for f in findings}
    assert {
        "python",
        "package",
        "cache",
        "window",
        "joystick",
        "can",
        "compiler",
        "sweeps",
    } <= areas
    assert {f["name"] for f in findings if f["area"] == "can"} == set(BACKENDS)
    assert all(f["fix"] for f in findings if not f["ok"]), "every miss says what to do"
    names = {f["name"] for f in findings if f["area"] == "package"}
    assert {"numpy", "numba", "python-can", "tomli-w"} <= names  # from pyproject.toml


def test_an_unwritable_kernel_cache_fails_naming_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(blocker / "cache"))
    assert main(["doctor"]) == 1
    text = capsys.readouterr().out
    assert "FAIL cache" in text and "not writable" in text and "NUMBA_CACHE_DIR" in text
    assert text.rstrip().splitlines()[-1].startswith("FAIL: numba kernels")


def test_missing_xcb_libraries_are_named_with_their_packages(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("QT_QPA_PLATFORM", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("DISPLAY", ":97")
    monkeypatch.setattr(platform, "missing_libraries", lambda _: ("libxcb-keysyms.so.1",))
    code, out = doctor(capsys)
    (window,) = [f for f in out["findings"] if f["area"] == "window"]  # type: ignore[attr-defined]
    assert code == 0  # the window is not needed: gui falls back to the headless run
    assert "libxcb-keysyms.so.1 not found" in window["detail"]
    assert (
        "apt install libxcb-keysyms1" in window["fix"]
        and "dnf install xcb-util-keysyms" in window["fix"]
    )
