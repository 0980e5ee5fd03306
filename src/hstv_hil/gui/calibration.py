"""The wheel calibration dialog: the steering axis (centre, range, dead zone, invert, the
wheel's lock in degrees), the pedal axes (which axis, released and pressed readings), the
buttons (press the one to use), and live bars of what the window gets from each; saved to a
TOML file (configs/joystick/ format)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from PySide6 import QtCore, QtWidgets

from hstv_hil.gui.joystick import (
    AxisMap,
    Joystick,
    JoystickConfig,
    WheelState,
    calibrated,
    save_joystick_config,
)

BUTTONS = (
    ("gear_up_button", "gear up"),
    ("gear_down_button", "gear down"),
    ("turn_in_place_button", "turn in place"),
)
PEDALS = ("accelerator", "brake")


def pedal_axis(axis: int, released: float, pressed: float) -> AxisMap:
    """The map that reads 0 at ``released`` and 1 at ``pressed`` (either direction)."""
    return AxisMap(
        axis=axis,
        centre=(released + pressed) / 2,
        half_range=max(abs(pressed - released) / 2, 1.0),
        dead_zone=0.0,
        invert=pressed < released,
    )


def _bar(maximum: int) -> QtWidgets.QProgressBar:
    bar = QtWidgets.QProgressBar()
    bar.setRange(0, maximum)
    bar.setTextVisible(True)
    return bar


class PedalRow(QtWidgets.QWidget):
    """One pedal: its axis (or none), 'released' / 'pressed' from the axis now, a live bar."""

    def __init__(self, name: str, current: AxisMap | None) -> None:
        super().__init__()
        row = QtWidgets.QHBoxLayout(self)
        row.setContentsMargins(0, 0, 0, 0)
        self.axis = QtWidgets.QComboBox()
        self.axis.addItems(["none"] + [f"axis {i}" for i in range(8)])
        self.axis.setCurrentIndex(0 if current is None else current.axis + 1)
        self.axis.setObjectName(f"{name}_axis")
        lo = current.centre - current.half_range if current is not None else 32767.0
        hi = current.centre + current.half_range if current is not None else -32768.0
        self.released, self.pressed = (
            (hi, lo) if current is not None and current.invert else (lo, hi)
        )
        self.set_released = QtWidgets.QPushButton("released")
        self.set_pressed = QtWidgets.QPushButton("pressed")
        self.bar = _bar(100)
        for widget in (self.axis, self.set_released, self.set_pressed, self.bar):
            row.addWidget(widget)

    def axis_index(self) -> int | None:
        return self.axis.currentIndex() - 1 if self.axis.currentIndex() > 0 else None

    def mapping(self) -> AxisMap | None:
        axis = self.axis_index()
        return None if axis is None else pedal_axis(axis, self.released, self.pressed)


class CalibrationDialog(QtWidgets.QDialog):
    def __init__(
        self,
        joystick: Joystick,
        save_to: Path,
        parent: QtWidgets.QWidget | None = None,
        *,
        law_lock_deg: float | None = None,
    ) -> None:
        super().__init__(parent)
        self.setWindowTitle("Wheel, pedals and buttons")
        self.joystick, self.save_to, self.law_lock_deg = joystick, save_to, law_lock_deg
        cfg = joystick.config
        steer = cfg.steering
        self.centre, self.extreme = steer.centre, steer.centre + steer.half_range
        self.device = QtWidgets.QLabel()
        self.raw = QtWidgets.QLabel()
        self.raw.setStyleSheet("font-family: monospace")
        centre = QtWidgets.QPushButton("1. wheel straight: set centre")
        centre.clicked.connect(self.set_centre)
        self.sweep = QtWidgets.QCheckBox("2. recording range: turn to full lock both ways")
        self.sweep.toggled.connect(self._start_sweep)
        self.lock = QtWidgets.QDoubleSpinBox()
        self.lock.setRange(10.0, 1080.0)
        self.lock.setSuffix(" deg at full axis")
        self.lock.setValue(cfg.steering_lock_deg)
        self.dead_zone = QtWidgets.QDoubleSpinBox()
        self.dead_zone.setRange(0.0, 0.3)
        self.dead_zone.setSingleStep(0.01)
        self.dead_zone.setValue(steer.dead_zone)
        self.invert = QtWidgets.QCheckBox("invert (turning left must give a positive angle)")
        self.invert.setChecked(steer.invert)
        self.steering_bar = _bar(1000)
        self.steering_now = QtWidgets.QLabel()
        self.pedals = {name: PedalRow(name, getattr(cfg, name)) for name in PEDALS}
        for name, row in self.pedals.items():
            row.set_released.clicked.connect(lambda _=False, n=name: self.set_pedal(n, "released"))
            row.set_pressed.clicked.connect(lambda _=False, n=name: self.set_pedal(n, "pressed"))
        self.buttons = {key: int(getattr(cfg, key)) for key, _ in BUTTONS}
        self.button_labels: dict[str, QtWidgets.QPushButton] = {}
        self.listening: str | None = None  # the button mapping waiting for a press
        self._held: frozenset[int] = frozenset()  # buttons held at the last poll
        self._held_at_listen: frozenset[int] = frozenset()
        save = QtWidgets.QPushButton(f"save to {save_to}")
        save.clicked.connect(self.save)
        form = QtWidgets.QFormLayout(self)
        form.addRow("device", self.device)
        form.addRow("raw axes", self.raw)
        form.addRow(QtWidgets.QLabel("<b>Steering</b>"))
        form.addRow(centre)
        form.addRow(self.sweep)
        form.addRow("wheel lock", self.lock)
        form.addRow("dead zone", self.dead_zone)
        form.addRow(self.invert)
        form.addRow("steering now", self.steering_bar)
        form.addRow("", self.steering_now)
        form.addRow(QtWidgets.QLabel("<b>Pedals</b> (axis; press each end, then its button)"))
        for name, row in self.pedals.items():
            form.addRow(name, row)
        form.addRow(QtWidgets.QLabel("<b>Buttons</b> (click, then press the wheel's button)"))
        for key, title in BUTTONS:
            button = QtWidgets.QPushButton()
            button.clicked.connect(lambda _=False, k=key: self.listen(k))
            self.button_labels[key] = button
            form.addRow(title, button)
        form.addRow(save)
        self._show_buttons()
        self._timer = QtCore.QTimer(self)
        self._timer.timeout.connect(self.refresh)
        self._timer.start(30)

    def _axis_now(self, axis: int) -> float | None:
        state = self.joystick.poll()
        if state is None or axis >= len(state.raw_axes):
            return None
        return state.raw_axes[axis]

    def set_centre(self) -> None:
        raw = self._axis_now(self.joystick.config.steering.axis)
        if raw is not None:
            self.centre = raw

    def set_pedal(self, name: str, end: str) -> None:
        """The pedal's axis as it reads now is its released (or pressed) end."""
        row = self.pedals[name]
        axis = row.axis_index()
        raw = self._axis_now(axis) if axis is not None else None
        if raw is not None:
            setattr(row, end, raw)

    def listen(self, key: str) -> None:
        self.listening = key
        self._held_at_listen = self._held
        self._show_buttons()

    def _show_buttons(self) -> None:
        for key, button in self.button_labels.items():
            n = self.buttons[key]
            text = (
                "press a button on the wheel..."
                if key == self.listening
                else (f"button {n}" if n >= 0 else "none")
            )
            button.setText(text)

    def _start_sweep(self, on: bool) -> None:
        if on:
            self.extreme = self.centre

    def refresh(self) -> None:
        """One poll: the dialog's settings as they stand applied first, so that the live bars
        show what the window would get with them."""
        self.joystick.set_config(self.config())
        state = self.joystick.poll()
        if state is None:
            self.device.setText("no device: plug one in")
            return
        self.device.setText(self.joystick.name)
        self.raw.setText("  ".join(f"{i}: {v:+6.0f}" for i, v in enumerate(state.raw_axes)))
        raw = state.raw_axes[self.joystick.config.steering.axis]
        if self.sweep.isChecked() and abs(raw - self.centre) > abs(self.extreme - self.centre):
            self.extreme = raw
        # a button held now that was not when the mapping was clicked (held, not "pressed":
        # a press edge goes to whichever poll sees it first)
        new = state.held - self._held_at_listen
        if self.listening is not None and new:
            self.buttons[self.listening] = min(new)
            self.listening = None
            self._show_buttons()
        self._held = state.held
        self._show_live(state)

    def _show_live(self, state: WheelState) -> None:
        """What the window gets: the angle (stopped at the law's lock, as the window's wheel
        stops), each pedal 0-100 %."""
        angle = state.steering_deg
        full = self.lock.value()
        self.steering_bar.setValue(round(500 * (1 + max(-1.0, min(1.0, angle / full)))))
        self.steering_bar.setFormat(f"{angle:+.1f} deg")
        lock = self.law_lock_deg
        if lock is not None and abs(angle) > lock:
            shown = max(-lock, min(lock, angle))
            self.steering_now.setText(
                f"the window stops at the law's lock: {shown:+.1f} deg (wheel {angle:+.1f})"
            )
        else:
            self.steering_now.setText(
                f"{angle:+.1f} deg" + (f" (law's lock {lock:.0f})" if lock else "")
            )
        for name, row in self.pedals.items():
            value = getattr(state, name)
            row.bar.setValue(round(100 * value) if value is not None else 0)
            row.bar.setFormat(f"{100 * value:.0f} %" if value is not None else "not mapped")

    def config(self) -> JoystickConfig:
        cfg = calibrated(
            self.joystick.config,
            self.centre,
            self.extreme,
            self.dead_zone.value(),
            self.invert.isChecked(),
        )
        return replace(
            cfg,
            steering_lock_deg=self.lock.value(),
            accelerator=self.pedals["accelerator"].mapping(),
            brake=self.pedals["brake"].mapping(),
            gear_up_button=self.buttons["gear_up_button"],
            gear_down_button=self.buttons["gear_down_button"],
            turn_in_place_button=self.buttons["turn_in_place_button"],
        )

    def save(self) -> None:
        save_joystick_config(self.config(), self.save_to)
        self.accept()
