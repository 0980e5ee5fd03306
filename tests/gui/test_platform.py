"""Can Qt open a window? Asked without starting Qt: the xcb plugin's missing libraries (as
the dynamic loader sees them here), the packages that give them, and `gui` falling back to
the headless run with those names instead of Qt aborting the process."""

from __future__ import annotations

import ctypes
from pathlib import Path

import pytest

from hstv_hil.cli import main
from hstv_hil.gui import platform
from hstv_hil.gui.platform import install_line, missing_libraries, qt_platform


def xcb_plugin() -> Path:
    plugins = platform._plugin_dir()
    assert plugins is not None
    return plugins / "libqxcb.so"


def test_every_library_named_missing_is_really_missing() -> None:
    """What the check names cannot be loaded; what it does not name can (the plugin's own
    dependencies as this machine has them, whichever they are)."""
    missing = missing_libraries(xcb_plugin())
    for soname in missing:
        with pytest.raises(OSError):
            ctypes.CDLL(soname)
    assert all(s.startswith("lib") and ".so" in s for s in missing)


def test_the_install_line_names_both_distributions() -> None:
    line = install_line(("libxcb-icccm.so.4", "libxcb-keysyms.so.1"))
    assert line == (
        "Debian/Ubuntu: sudo apt install libxcb-icccm4 libxcb-keysyms1; "
        "Fedora: sudo dnf install xcb-util-keysyms xcb-util-wm"
    )


def test_no_display_and_a_chosen_offscreen_platform(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM"):
        monkeypatch.delenv(var, raising=False)
    qt = qt_platform()
    assert (qt.platform, qt.can_open_window, qt.detail) == (
        "xcb",
        False,
        "no display (DISPLAY unset)",
    )
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    assert qt_platform().platform == "offscreen"


def test_gui_names_the_missing_packages_and_runs_headless(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A display, but the xcb plugin cannot load (as on a plain Debian with Xvfb): one line
    with the packages, then the headless run; never Qt's abort."""
    monkeypatch.delenv("QT_QPA_PLATFORM", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("DISPLAY", ":97")
    monkeypatch.setattr(platform, "missing_libraries", lambda _: ("libxcb-icccm.so.4",))
    assert main(["gui", "--out", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert "the xcb plugin cannot load: libxcb-icccm.so.4 not found" in err
    assert "sudo apt install libxcb-icccm4" in err and "sudo dnf install xcb-util-wm" in err
    assert (tmp_path / "run" / "run.png").exists()
