from __future__ import annotations

import os
from collections.abc import Iterator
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
