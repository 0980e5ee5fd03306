"""The wheel calibration dialog: centre, range, dead zone, invert; saved to a TOML file."""

from __future__ import annotations

from pathlib import Path

from PySide6 import QtCore, QtWidgets

from hstv_hil.gui.joystick import Joystick, JoystickConfig, calibrated, save_joystick_config


class CalibrationDialog(QtWidgets.QDialog):
    def __init__(
        self, joystick: Joystick, save_to: Path, parent: QtWidgets.QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("Steering wheel calibration")
        self.joystick, self.save_to = joystick, save_to
        steer = joystick.config.steering
        self.centre, self.extreme = steer.centre, steer.centre + steer.half_range
        self.device = QtWidgets.QLabel()
        self.raw = QtWidgets.QLabel()
        self.steering_now = QtWidgets.QLabel()
        centre = QtWidgets.QPushButton("1. wheel straight: set centre")
        centre.clicked.connect(self.set_centre)
        self.sweep = QtWidgets.QCheckBox("2. recording range: turn to full lock both ways")
        self.sweep.toggled.connect(self._start_sweep)
        self.dead_zone = QtWidgets.QDoubleSpinBox()
        self.dead_zone.setRange(0.0, 0.3)
        self.dead_zone.setSingleStep(0.01)
        self.dead_zone.setValue(steer.dead_zone)
        self.invert = QtWidgets.QCheckBox("invert (turning left must give a positive angle)")
        self.invert.setChecked(steer.invert)
        save = QtWidgets.QPushButton(f"save to {save_to}")
        save.clicked.connect(self.save)
        form = QtWidgets.QFormLayout(self)
        form.addRow("device", self.device)
        form.addRow("raw axes", self.raw)
        form.addRow(centre)
        form.addRow(self.sweep)
        form.addRow("dead zone", self.dead_zone)
        form.addRow(self.invert)
        form.addRow("steering now", self.steering_now)
        form.addRow(save)
        self._timer = QtCore.QTimer(self)
        self._timer.timeout.connect(self.refresh)
        self._timer.start(30)

    def _axis_now(self) -> float | None:
        state = self.joystick.poll()
        axis = self.joystick.config.steering.axis
        if state is None or axis >= len(state.raw_axes):
            return None
        return state.raw_axes[axis]

    def set_centre(self) -> None:
        raw = self._axis_now()
        if raw is not None:
            self.centre = raw

    def _start_sweep(self, on: bool) -> None:
        if on:
            self.extreme = self.centre

    def refresh(self) -> None:
        state = self.joystick.poll()
        if state is None:
            self.device.setText("no device: plug one in")
            return
        self.device.setText(self.joystick.name)
        self.raw.setText("  ".join(f"{i}: {v:+6.0f}" for i, v in enumerate(state.raw_axes)))
        raw = state.raw_axes[self.joystick.config.steering.axis]
        if self.sweep.isChecked() and abs(raw - self.centre) > abs(self.extreme - self.centre):
            self.extreme = raw
        self.joystick.set_config(self.config())
        self.steering_now.setText(f"{state.steering_deg:+.1f} deg")

    def config(self) -> JoystickConfig:
        return calibrated(
            self.joystick.config,
            self.centre,
            self.extreme,
            self.dead_zone.value(),
            self.invert.isChecked(),
        )

    def save(self) -> None:
        save_joystick_config(self.config(), self.save_to)
        self.accept()
