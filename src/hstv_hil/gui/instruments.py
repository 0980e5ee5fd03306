"""Instruments (numbers a driver reads at a glance) and the scrolling 30 s plot."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pyqtgraph as pg
from PySide6 import QtWidgets

from hstv_hil.gui.text import plain, signed
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.signals import CommandOrigin, Fault, Mode
from hstv_hil.verify.plots import MODE_COLOURS  # one colour per mode, in plots and window

GEARS = {-1: "R", 0: "N"}
PLOT_WINDOW_S = 30.0


class Instruments(QtWidgets.QFrame):
    def __init__(self) -> None:
        super().__init__()
        self.setFrameShape(QtWidgets.QFrame.Shape.StyledPanel)
        grid = QtWidgets.QGridLayout(self)
        self.values: dict[str, QtWidgets.QLabel] = {}
        self.names: dict[str, QtWidgets.QLabel] = {}
        self._sheets: dict[str, str] = {}
        rows = (
            ("speed", "speed"),
            ("rpm", "engine"),
            ("gear", "gear"),
            ("mode", "mode"),
            ("fault", "fault"),
            ("h", "pump h"),
            ("pressure", "lines"),
            ("curvature", "k req / act"),
            ("link", "command"),
        )
        for i, (key, title) in enumerate(rows):
            name = QtWidgets.QLabel(title)
            value = QtWidgets.QLabel("-")
            value.setObjectName(key)
            big = key in ("speed", "gear", "mode")
            value.setStyleSheet(f"font-size: {18 if big else 13}px; font-weight: bold;")
            grid.addWidget(name, i, 0)
            grid.addWidget(value, i, 1)
            self.values[key] = value
            self.names[key] = name

    #: the readouts that tell one law from another (blind stints hide them)
    LAW_READOUTS = ("h", "pressure", "curvature")

    def set_blind(self, on: bool) -> None:
        for key in self.LAW_READOUTS:
            self.names[key].setVisible(not on)
            self.values[key].setVisible(not on)

    def _style(self, key: str, sheet: str) -> None:
        """Restyling a label is costly (a style-sheet parse and a relayout): only on change."""
        if self._sheets.get(key) != sheet:
            self._sheets[key] = sheet
            self.values[key].setStyleSheet(sheet)

    def show_row(self, row: npt.NDArray[np.float64]) -> None:
        c, v = COLUMN, self.values
        speed_kmh = row[c["speed_m_s"]] * 3.6 * np.sign(row[c["vx_m_s"]] or 1)
        v["speed"].setText(f"{plain(speed_kmh, 1, 5)} km/h")
        v["rpm"].setText(f"{plain(row[c['engine_rad_s']] * 60 / (2 * np.pi), 0, 5)} rpm")
        gear = int(row[c["gear"]])
        v["gear"].setText(GEARS.get(gear, str(gear)))
        mode = Mode(int(row[c["mode"]]))
        v["mode"].setText(mode.label)
        self._style(
            "mode",
            f"font-size: 18px; font-weight: bold; color: white; padding: 2px 6px; "
            f"background: {MODE_COLOURS[mode]}; border-radius: 4px;",
        )
        fault = int(row[c["fault"]])
        known = Fault.from_code(fault)
        v["fault"].setText(known.label if known is not None else str(fault))
        self._style(
            "fault", "font-size: 13px; font-weight: bold;" + (" color: #c0392b;" if fault else "")
        )
        v["h"].setText(
            f"{signed(row[c['pump_h_cmd']], 3)}  (e_p {signed(row[c['swashplate']], 3)})"
        )
        v["pressure"].setText(
            f"{plain(row[c['pressure_pr_pa']] / 1e6, 1, 4)} / "
            f"{plain(row[c['pressure_ret_pa']] / 1e6, 1, 4)} MPa"
        )
        v["curvature"].setText(
            f"{signed(row[c['curvature_req_1_m']], 4)} / "
            f"{signed(row[c['curvature_actual_1_m']], 4)} 1/m"
        )
        v["link"].setText(link_text(row))
        self._style(
            "link",
            "font-size: 13px; font-weight: bold;"
            + ("" if row[c["link_ok"]] else " color: #c0392b;"),
        )


def link_text(row: npt.NDArray[np.float64]) -> str:
    """Where the applied command came from: 'in-process', 'ecu, 0 ticks old', 'fallback,
    7 ticks old' (a stale ECU command held or replaced by h = 0), 'fallback, none yet'."""
    origin = CommandOrigin(int(row[COLUMN["command_source"]]))
    if origin is CommandOrigin.IN_PROCESS:
        return "in-process"
    age = row[COLUMN["command_age_ticks"]]
    return f"{origin.label}, " + ("none yet" if math.isnan(age) else f"{age:.0f} ticks old")


class ScrollingPlots(pg.GraphicsLayoutWidget):
    """v_x, v_y and yaw rate over the last 30 s, each over at least its minimum span (so that
    1e-9 m/s of noise stays a flat line, and an empty plot has sensible ticks)."""

    SIGNALS = (  # channel, label, minimum span shown
        ("vx_m_s", "vx m/s", 2.0),
        ("vy_m_s", "vy m/s", 0.5),
        ("yaw_rate_rad_s", "yaw rad/s", 0.2),
    )

    def __init__(self) -> None:
        super().__init__()
        self.setBackground("#fbfbf8")
        self.curves = {}
        self.plots: dict[str, pg.PlotItem] = {}
        for i, (name, title, span) in enumerate(self.SIGNALS):
            plot = self.addPlot(row=i, col=0)
            plot.setLabel("left", title)
            plot.getAxis("left").enableAutoSIPrefix(False)
            plot.setYRange(-span / 2, span / 2, padding=0.1)
            plot.setXRange(0.0, PLOT_WINDOW_S, padding=0)
            self.plots[name] = plot
            plot.getAxis("left").setWidth(60)
            plot.setMouseEnabled(x=False, y=False)
            if i < len(self.SIGNALS) - 1:
                plot.hideAxis("bottom")  # one time axis for the three (axes are costly to draw)
            # each given the same range (plot_window), not linked: a link matches them in
            # pixels, and the plots' widths differ by their axes
            self.curves[name] = plot.plot(pen=pg.mkPen("#2c3e50", width=2))
        self.ci.layout.setSpacing(10)  # room between the stacked plots' tick labels

    def plot_window(
        self, t: npt.NDArray[np.float64], columns: dict[str, npt.NDArray[np.float64]]
    ) -> None:
        """The last PLOT_WINDOW_S of simulated time, the axis scrolling with it; from the
        last reset on only (time going back), so two runs are never drawn over each other."""
        back = np.flatnonzero(np.diff(t) < 0)
        first = int(back[-1]) + 1 if back.size else 0
        t, columns = t[first:], {k: v[first:] for k, v in columns.items()}
        keep = t >= t[-1] - PLOT_WINDOW_S if t.size else np.zeros(0, dtype=bool)
        start = max(0.0, float(t[-1]) - PLOT_WINDOW_S) if t.size else 0.0
        for plot in self.plots.values():
            plot.setXRange(start, start + PLOT_WINDOW_S, padding=0)
        for name, _, span in self.SIGNALS:
            values = columns[name][keep]
            self.curves[name].setData(t[keep], values)
            if values.size:
                lo, hi = float(values.min()), float(values.max())
                mid, half = (lo + hi) / 2, max(hi - lo, span) / 2
                self.plots[name].setYRange(mid - half, mid + half, padding=0.1)
