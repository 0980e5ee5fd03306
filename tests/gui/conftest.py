from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

pytest.importorskip("PySide6")
pytest.importorskip("pyqtgraph")

from PySide6 import QtCore

from hstv_hil.control.controller import load_controller
from hstv_hil.gui.window import MainWindow
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState


@pytest.fixture
def window(qtbot: object, vehicle: VehicleParams, tmp_path: Path) -> Iterator[MainWindow]:
    config, cal = load_controller("paper")
    settings = QtCore.QSettings(str(tmp_path / "gui.ini"), QtCore.QSettings.Format.IniFormat)
    w = MainWindow(
        vehicle, config, cal, initial=InitialState(speed_m_s=5.0, gear="2"), settings=settings
    )
    qtbot.addWidget(w)  # type: ignore[attr-defined]
    w.show()
    yield w
    w.close()


WindowFactory = Callable[..., MainWindow]


@pytest.fixture
def lockstep_window(qtbot: object, vehicle: VehicleParams, tmp_path: Path) -> WindowFactory:
    """Windows whose loop runs in this process, lock-step (deterministic, as fast as the
    machine goes), with their settings in tmp_path (``settings_values``) and the paper's
    controller; closed with the test."""

    def make(settings_values: dict[str, object] | None = None, **kw: object) -> MainWindow:
        config, cal = load_controller("paper")
        settings = QtCore.QSettings(str(tmp_path / "gui.ini"), QtCore.QSettings.Format.IniFormat)
        for key, value in (settings_values or {}).items():
            settings.setValue(key, value)
        w = MainWindow(
            vehicle,
            config,
            cal,
            settings=settings,
            realtime=False,
            own_process=False,
            **kw,  # type: ignore[arg-type]
        )
        qtbot.addWidget(w)  # type: ignore[attr-defined]
        w.show()
        return w

    return make
