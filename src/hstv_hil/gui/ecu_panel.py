"""The ECU panel (``gui --xcp-a2l F``): the ECU's inside over XCP beside the drive. Its
measurements live by DAQ on the step event, a characteristic read and written by name with
undo, and a log of every write with its simulated time. A refused connect is one line in the
panel (and Retry), never a dialog or a traceback."""

from __future__ import annotations

from collections.abc import Callable

from PySide6 import QtCore, QtWidgets

from hstv_hil.canbus.bus import BusConfig, open_bus
from hstv_hil.config import ConfigError
from hstv_hil.xcp.a2l import Description, Variable
from hstv_hil.xcp.master import XcpMaster

#: shown by default: the controller's state and the loop's terms
SHOWN = (
    "mode", "fault", "safe_mode", "k_req_1_m", "k_cmd_1_m", "factor", "correction",
    "dw_req_rad_s", "dw_meas_rad_s", "p_term_rad_s", "integral_rad_s", "pump_h",
)  # fmt: skip
REFRESH_MS = 100
FIRST_PARAMETER = "cfg.proportional_gain"  # the editor's first choice: the PI loop's gain


class EcuPanel(QtWidgets.QDockWidget):
    def __init__(
        self,
        description: Description,
        bus: Callable[[], BusConfig],
        now_s: Callable[[], float],
        parent: QtWidgets.QWidget | None = None,
    ) -> None:
        super().__init__("ECU (XCP)", parent)
        self.setObjectName("ecu-panel")
        self.description, self.bus, self.now_s = description, bus, now_s
        self.master: XcpMaster | None = None
        self.undo_stack: list[tuple[str, tuple[float | int, ...]]] = []
        self.shown = [n for n in SHOWN if n in description.measurements]
        body = QtWidgets.QWidget()
        layout = QtWidgets.QVBoxLayout(body)
        self.state = QtWidgets.QLabel("not connected")
        self.state.setWordWrap(True)
        retry = QtWidgets.QPushButton("Retry")
        retry.clicked.connect(self.connect_ecu)
        top = QtWidgets.QHBoxLayout()
        top.addWidget(self.state, 1)
        top.addWidget(retry)
        layout.addLayout(top)
        self.table = QtWidgets.QTableWidget(len(self.shown), 3)
        self.table.setHorizontalHeaderLabels(["measurement", "value", "unit"])
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QtWidgets.QAbstractItemView.EditTrigger.NoEditTriggers)
        for row, name in enumerate(self.shown):
            self.table.setItem(row, 0, QtWidgets.QTableWidgetItem(name))
            self.table.setItem(row, 1, QtWidgets.QTableWidgetItem("-"))
            unit = description.measurements[name].unit
            self.table.setItem(row, 2, QtWidgets.QTableWidgetItem("" if unit == "-" else unit))
        header = self.table.horizontalHeader()
        header.setSectionResizeMode(0, QtWidgets.QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(1, QtWidgets.QHeaderView.ResizeMode.Stretch)
        header.setSectionResizeMode(2, QtWidgets.QHeaderView.ResizeMode.ResizeToContents)
        self.table.verticalHeader().setDefaultSectionSize(22)
        layout.addWidget(self.table, 3)
        layout.addLayout(self._editor())
        layout.addWidget(QtWidgets.QLabel("writes"))
        self.log = QtWidgets.QListWidget()
        layout.addWidget(self.log, 1)
        body.setMinimumWidth(330)
        self.setWidget(body)
        self._timer = QtCore.QTimer(self)
        self._timer.timeout.connect(self.refresh)
        self.connect_ecu()

    def _editor(self) -> QtWidgets.QLayout:
        grid = QtWidgets.QGridLayout()
        self.parameter = QtWidgets.QComboBox()
        self.parameter.setEditable(True)  # type a name: the completer finds it
        names = sorted(n for n, v in self.description.characteristics.items() if self._editable(v))
        self.parameter.addItems(names)
        if FIRST_PARAMETER in names:
            self.parameter.setCurrentText(FIRST_PARAMETER)
        self.parameter.currentTextChanged.connect(self.read_parameter)
        self.value = QtWidgets.QLineEdit()
        self.value.returnPressed.connect(self.write_parameter)
        self.write_button = QtWidgets.QPushButton("Write")
        self.write_button.clicked.connect(self.write_parameter)
        self.undo_button = QtWidgets.QPushButton("Undo")
        self.undo_button.clicked.connect(self.undo)
        self.undo_button.setEnabled(False)
        self.current = QtWidgets.QLabel("")
        grid.addWidget(self.parameter, 0, 0, 1, 3)
        grid.addWidget(self.value, 1, 0)
        grid.addWidget(self.write_button, 1, 1)
        grid.addWidget(self.undo_button, 1, 2)
        grid.addWidget(self.current, 2, 0, 1, 3)
        return grid

    @staticmethod
    def _editable(v: Variable) -> bool:
        return v.kind == "VALUE" and not v.read_only

    # ---- connection ----
    def connect_ecu(self) -> None:
        self.close_ecu()
        master = XcpMaster(self.description, open_bus(self.bus()))
        try:
            info = master.connect()
            master.start_daq(self.shown)
        except ConfigError as exc:
            master.close()
            self.state.setText(f"not connected: {exc}")
            return
        self.master = master
        self.state.setText(f"connected to {info.id!r} ({self.description.path.name})")
        self._timer.start(REFRESH_MS)
        self.read_parameter(self.parameter.currentText())

    def close_ecu(self) -> None:
        self._timer.stop()
        if self.master is not None:
            self.master.close()
            self.master = None

    def refresh(self) -> None:
        """The newest sample of each measurement."""
        if self.master is None:
            return
        samples = self.master.samples()
        if not samples.rows:
            return
        last = dict(zip(samples.names, samples.rows[-1], strict=True))
        for row, name in enumerate(self.shown):
            v = self.description.measurements[name]
            value = last[name]
            label = v.label(value)
            text = label or (f"{value:.5g}" if isinstance(value, float) else str(value))
            item = self.table.item(row, 1)
            if item is not None:
                item.setText(text)

    # ---- calibration ----
    def read_parameter(self, name: str) -> None:
        if self.master is None or name not in self.description.characteristics:
            self.current.setText("")
            return
        try:
            (value,) = self.master.read(name)[:1]
        except ConfigError as exc:
            self.current.setText(str(exc))
            return
        unit = self.description.characteristics[name].unit
        self.current.setText(f"now {value:.9g} {'' if unit == '-' else unit}")
        self.value.setText(f"{value:.9g}")

    def write_parameter(self) -> None:
        name = self.parameter.currentText()
        try:
            value = float(self.value.text())
        except ValueError:
            self.current.setText(f"{self.value.text()!r}: not a number")
            return
        self._write(name, (value,), undoable=True)

    def undo(self) -> None:
        if self.undo_stack:
            name, values = self.undo_stack.pop()
            self._write(name, values, undoable=False)
        self.undo_button.setEnabled(bool(self.undo_stack))

    def _write(self, name: str, values: tuple[float | int, ...], undoable: bool) -> None:
        if self.master is None:
            self.current.setText("not connected")
            return
        try:
            before = self.master.read(name)
            self.master.write(name, values)
            after = self.master.read(name)
        except ConfigError as exc:
            self.current.setText(str(exc))
            return
        if undoable:
            self.undo_stack.append((name, before))
        self.undo_button.setEnabled(bool(self.undo_stack))
        what = "undo " if not undoable else ""
        line = f"t = {self.now_s():7.2f} s  {what}{name}: {before[0]:.6g} -> {after[0]:.6g}"
        self.log.insertItem(0, line)
        if name == self.parameter.currentText():
            self.read_parameter(name)
