"""A vehicle that names no calibration: one is fitted on first use, cached by the vehicle's
content, and said in one line; where nothing can fit it, Eq. 13 runs with a warning, never
silently; ``calibration = "derived"`` asks for Eq. 13 on purpose."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from hstv_hil import closedloop
from hstv_hil.cli import main
from hstv_hil.model.params import load_vehicle

LIGHT = Path(__file__).parent / "data" / "light-soft-12t.toml"


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The calibrations' cache in a folder of this test's (the firmware and kernels keep
    theirs: moving XDG_CACHE_HOME would rebuild them)."""
    real = closedloop.fitted_calibration_path
    monkeypatch.setattr(closedloop, "fitted_calibration_path", lambda v: tmp_path / real(v).name)
    monkeypatch.setattr(closedloop, "_said", set())
    return tmp_path


def test_a_vehicle_without_a_calibration_is_fitted_once_and_then_read_from_the_cache(
    cache: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """On the light vehicle cut to its first three gears (the whole one's fit, every gear and
    R, takes about a minute on two workers: docs/control.md)."""
    few_gears = cache / "light-three-gears.toml"
    text = LIGHT.read_text()
    few_gears.write_text(text.replace("[5.2, 3.4, 2.3, 1.6, 1.15, 0.85]", "[5.2, 3.4, 2.3]"))
    assert few_gears.read_text() != text
    argv = ["simulate", "s-manoeuvre-steering", "--vehicle", str(few_gears), "--controller",
            "in-process"]  # fmt: skip
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "light-soft-12t names no calibration: fitting its slip map once" in err
    (cached,) = cache.glob("light-soft-12t-*.toml")
    assert "[[slip_map]]" in cached.read_text()
    closedloop._said.clear()
    assert main(argv) == 0  # the second run reads it
    err = capsys.readouterr().err
    assert "fitting" not in err and f"the one fitted for it ({cached})" in err
    edited = dataclasses.replace(load_vehicle(str(few_gears)), name="light-soft-12t")
    edited = dataclasses.replace(edited, body=dataclasses.replace(edited.body, mass_kg=12500.0))
    assert closedloop.fitted_calibration_path(edited) != cached  # another content, another key


def test_without_a_fitter_eq_13_runs_with_a_warning_and_derived_runs_quietly(
    cache: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(closedloop, "FIT_ON_FIRST_USE", None)  # an API call, a sweep worker
    vehicle = load_vehicle(str(LIGHT))
    cal = closedloop.calibration_for(vehicle)
    assert cal.slip_map == () and cal.slip_correction == 1.0
    assert "warning: light-soft-12t names no calibration: running on Eq. 13 alone" in (
        capsys.readouterr().err
    )
    derived = dataclasses.replace(vehicle, calibration="derived")
    assert closedloop.calibration_for(derived) == cal
    assert capsys.readouterr().err == ""
