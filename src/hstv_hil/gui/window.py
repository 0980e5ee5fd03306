"""The driver's main window: vehicle view, steering wheel, controls, instruments, plots.

The window drives nothing itself: it sets the driver's controls on the Session and, on a
60 Hz timer, pulls the telemetry that arrived since the last redraw (``read_since``).

Keys (gui/driving.py: they act on their own timing, not the frames'): Left / Right turn the
wheel while held and it stays where it is let go, up to the law's lock; C centres it; Up / Down
move the accelerator while held; B brakes, more the longer it is held; Space turn-in-place
button (held), R N 1-9 gear (as many as the vehicle has; a change the gearbox would refuse is
refused, with the reason in the view), E starter (held: restarts a stalled engine), F5 start,
P pause / resume, Backspace reset.
"""

from __future__ import annotations

import datetime
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PySide6 import QtCore, QtGui, QtWidgets

from hstv_hil.canbus.bus import BusConfig
from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.control.laws import LAW_NAMES, SteeringLaw
from hstv_hil.gui.driver_view import DRIVER_CAMERAS, DriverView
from hstv_hil.gui.driving import KeyboardControls, gear_refusal
from hstv_hil.gui.ecu_panel import EcuPanel
from hstv_hil.gui.hud import Stage
from hstv_hil.gui.instruments import Instruments, ScrollingPlots
from hstv_hil.gui.joystick import Joystick
from hstv_hil.gui.race import RaceDirector, RaceSetup
from hstv_hil.gui.view import MAP_CAMERAS, VehicleView
from hstv_hil.gui.wheel import SteeringWheel
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState
from hstv_hil.realtime import LINKS
from hstv_hil.realtime.links import Link, open_link
from hstv_hil.realtime.metadata import run_metadata
from hstv_hil.realtime.process import ProcessSession, SessionSpec
from hstv_hil.realtime.session import Session, SessionEvent
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.scenarios.course import Course
from hstv_hil.scenarios.timetable import DriverTimeline
from hstv_hil.xcp.a2l import read as read_a2l

REDRAW_HZ = 60
PLOT_EVERY = 3  # frames: the scrolling plots at 20 Hz
SIDE_FIT_EVERY = 30  # frames: the side column's width checked twice a second
CAMERAS = DRIVER_CAMERAS + MAP_CAMERAS  # the first: a driver's window opens with it
NOTICE_MS = 4000  # a refused gear change stays in the view this long
CONTROL_KEYS = {
    QtCore.Qt.Key.Key_Left: "left",
    QtCore.Qt.Key.Key_Right: "right",
    QtCore.Qt.Key.Key_C: "centre",
    QtCore.Qt.Key.Key_Up: "accelerate",
    QtCore.Qt.Key.Key_Down: "decelerate",
    QtCore.Qt.Key.Key_B: "brake",
}
TRAIL_TICKS = 60_000  # 10 min of path
GEAR_KEYS = {  # the digits up to the vehicle's forward gears (set_gear ignores the rest)
    QtCore.Qt.Key.Key_R: "R",
    QtCore.Qt.Key.Key_N: "N",
    **{getattr(QtCore.Qt.Key, f"Key_{i}"): str(i) for i in range(1, 10)},
}


class MainWindow(QtWidgets.QMainWindow):
    def __init__(
        self,
        vehicle: VehicleParams,
        config: ControllerConfig,
        calibration: Calibration,
        *,
        link_kind: str = "in-process",
        bus: BusConfig | None = None,
        realtime: bool = True,
        initial: InitialState | None = None,
        script: DriverTimeline | None = None,
        settings: QtCore.QSettings | None = None,
        own_process: bool = True,
        joystick: Joystick | None = None,
        race: RaceSetup | None = None,
        restore_law: bool = True,
        xcp_a2l: Path | None = None,
    ) -> None:
        """``restore_law``: take the law saved by the last session (False when the command
        line named a controller config: what was asked for wins)."""
        super().__init__()
        self._restore_law = restore_law
        self.setWindowTitle(f"hstv-hil - {vehicle.name}")
        self.vehicle, self.config, self.cal, self.bus = vehicle, config, calibration, bus
        self.law = config.law
        self.settings = settings or QtCore.QSettings("hstv-hil", "gui")
        initial = initial or InitialState(gear="N")
        # The loop runs in a process of its own (realtime/process.py says why); a scripted
        # screenshot run keeps it in this process, lock-step and deterministic.
        self.link: Link | None = None
        self.session: Session | ProcessSession
        if own_process:
            spec = SessionSpec(
                vehicle, config, calibration, link_kind, bus, realtime, initial, script
            )
            self._new_session: Callable[[], Session | ProcessSession] = lambda: ProcessSession(spec)
        else:
            self.link = open_link(link_kind, Controller(config, calibration), bus=bus)
            self._new_session = lambda: Session(
                vehicle, self._link().source, realtime=realtime, initial=initial, script=script
            )
        self.session = self._new_session()
        self.link_kind = link_kind
        self.joystick = joystick
        self._scripted = script is not None
        self._events: list[str] = []
        self.session.add_listener(self._on_event)
        self._seq = 0
        # telemetry kept for drawing: a buffer twice the trail, compacted when full (amortised
        # O(1) per row; copying the whole history every frame would hold the GIL for ms)
        self._buf = np.zeros((2 * TRAIL_TICKS, len(COLUMN)))
        self._n = 0
        self.clock = time.monotonic  # the keys' and frames' time base (a test sets its own)
        self.keys = KeyboardControls(lock_deg=config.law.alpha_max_deg, t=self.clock())
        self._keys_applied = (0.0, 0.0, 0.0)  # the controls as the keys last set them
        self._wheel_was_connected = False
        self._calibrating = False  # the wheel dialog is open
        self.blind = False
        self.countdown_s = float(str(self.settings.value("countdown_s", 3.0)))
        # practice laps from rest at the start line instead of the course's rolling start
        self.standing_start = str(self.settings.value("standing_start", False)).lower() == "true"
        self._countdown_end: float | None = None
        self._countdown_went = False  # the countdown reached 0 and started (or resumed) the loop
        self.restart_box: QtWidgets.QMessageBox | None = None  # asking to restart a timed lap
        self._before_reset = False  # rows from before a reset may still arrive: not drawn
        self._last_tick = -1.0  # of the last row seen (drawn or dropped)
        self._build()
        self.ecu_panel = self._ecu_panel(xcp_a2l) if xcp_a2l is not None else None
        self._restore()
        self.show_still(initial)
        self.race: RaceDirector | None = None
        if race is not None:
            self.race = RaceDirector(self, race.course, race.campaign, race.driver)
            self._side.insertWidget(1, self.race.panel)
            if race.campaign is not None:  # blind: the law is shown only as its letter
                for action in self._law_actions:
                    action.setVisible(False)
                self.set_blind(True)
            self.race.begin()
        self.frames = 0
        self.redraw_ms: list[float] = []  # each redraw's duration (gui --bench)
        self._timer = QtCore.QTimer(self)
        self._timer.setTimerType(QtCore.Qt.TimerType.PreciseTimer)
        self._timer.timeout.connect(self.redraw)
        self._timer.start(int(1000 / REDRAW_HZ))

    # ---- layout ----
    def _build(self) -> None:
        law = self.config.law
        self.view = VehicleView(self.vehicle)
        self.driver_view = DriverView(self.vehicle)
        self.stage = Stage(self.driver_view, self.view)
        self.hud = self.stage.hud
        self.camera = CAMERAS[0]
        self.wheel = SteeringWheel(law.alpha_max_deg, law.dead_zone_deg)
        self._notice_timer = QtCore.QTimer(self)
        self._notice_timer.setSingleShot(True)
        self._notice_timer.timeout.connect(lambda: self.notify(""))
        self.wheel.angleChanged.connect(lambda a: self.session.set_driver(steering_angle_deg=a))
        self.instruments = Instruments()
        self.plots = ScrollingPlots()
        self.accel = QtWidgets.QSlider(QtCore.Qt.Orientation.Vertical)
        self.brake = QtWidgets.QSlider(QtCore.Qt.Orientation.Vertical)
        for slider in (self.accel, self.brake):
            slider.setRange(0, 100)
            slider.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
            slider.valueChanged.connect(self._pedals)
        self.gears = QtWidgets.QButtonGroup(self)
        gear_box = QtWidgets.QHBoxLayout()
        for name in self.vehicle.gear_names():
            b = QtWidgets.QPushButton(name)
            b.setCheckable(True)
            b.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
            b.setFixedWidth(34)
            self.gears.addButton(b)
            gear_box.addWidget(b)
            b.clicked.connect(lambda _=False, g=name: self.set_gear(g))
        self.turn_button = QtWidgets.QPushButton("turn in place (Space)")
        self.turn_button.setCheckable(True)
        self.turn_button.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
        self.turn_button.toggled.connect(lambda on: self.session.set_driver(turn_in_place=on))

        side = self._side = QtWidgets.QVBoxLayout()
        side.addWidget(self.wheel, 3)
        pedals = QtWidgets.QHBoxLayout()
        for title, slider in (("accelerator", self.accel), ("brake", self.brake)):
            col = QtWidgets.QVBoxLayout()
            col.addWidget(slider, 1, QtCore.Qt.AlignmentFlag.AlignHCenter)
            col.addWidget(QtWidgets.QLabel(title))
            pedals.addLayout(col)
        pedals.addWidget(self.instruments, 3)
        side.addLayout(pedals, 3)
        side.addLayout(gear_box)
        side.addWidget(self.turn_button)
        left = QtWidgets.QSplitter(QtCore.Qt.Orientation.Vertical)
        left.addWidget(self.stage)
        left.addWidget(self.plots)
        left.setSizes([620, 280])
        central = QtWidgets.QWidget()
        row = QtWidgets.QHBoxLayout(central)
        row.addWidget(left, 3)
        panel = QtWidgets.QWidget()
        panel.setLayout(side)
        # the side column scrolls where the screen is short: the window fits 700 px
        scroll = QtWidgets.QScrollArea()
        scroll.setWidget(panel)
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QtWidgets.QFrame.Shape.NoFrame)
        scroll.setHorizontalScrollBarPolicy(QtCore.Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        scroll.setMaximumWidth(450 + scroll.verticalScrollBar().sizeHint().width())
        self._side_scroll = scroll
        row.addWidget(scroll, 1)
        self.setCentralWidget(central)
        self._toolbar()
        self.status = QtWidgets.QLabel("stopped")
        self.statusBar().addPermanentWidget(self.status)
        self.set_gear(self.session.driver.gear)

    def _ecu_panel(self, a2l: Path) -> EcuPanel:
        """The ECU panel on the bus of the ECU the loop drives: the window's own SIL link, or
        the bus an ECU elsewhere is on (a SIL ECU inside the loop's process is out of reach)."""
        if self.link is None and not (self.link_kind == "can" and self.bus is not None):
            raise ConfigError(
                "the ECU panel (--xcp-a2l) needs an ECU this window can reach: --controller can "
                "with its bus (e.g. `hstv-hil ecu --sil` on `hstv-hil bus serve`)"
            )

        def bus() -> BusConfig:
            if self.link is not None and self.link.bus is not None:
                return self.link.bus
            assert self.bus is not None
            return self.bus

        panel = EcuPanel(read_a2l(a2l), bus, lambda: max(self._last_tick + 1, 0) * 0.01, self)
        self.addDockWidget(QtCore.Qt.DockWidgetArea.RightDockWidgetArea, panel)
        return panel

    def _toolbar(self) -> None:
        bar = self.addToolBar("session")
        bar.setObjectName("session")
        self.start_action = bar.addAction("Start (F5)", self.start)
        self.pause_action = bar.addAction("Pause (P)", self.toggle_pause)
        bar.addAction("Reset (Backspace)", self.request_reset)
        bar.addSeparator()
        links = LINKS if self.link_kind in LINKS else (*LINKS, self.link_kind)  # an FMU's too
        self.link_box = self._combo(bar, "link", links, self.link_kind, self.switch_link)
        before = len(bar.actions())
        self.law_box = self._combo(bar, "law", LAW_NAMES, self.config.law.name, self.switch_law)
        self._law_actions = bar.actions()[before:]
        self.camera_box = self._combo(bar, "camera", CAMERAS, self.camera, self.set_camera)
        self.record_box = QtWidgets.QCheckBox("record")
        self.record_box.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
        self.record_box.toggled.connect(self.set_recording)
        bar.addWidget(self.record_box)
        bar.addSeparator()
        bar.addAction("Wheel...", self.calibrate_wheel)

    def _combo(
        self,
        bar: QtWidgets.QToolBar,
        title: str,
        items: tuple[str, ...],
        current: str,
        on_change: object,
    ) -> QtWidgets.QComboBox:
        bar.addWidget(QtWidgets.QLabel(f" {title} "))
        box = QtWidgets.QComboBox()
        box.addItems(list(items))
        box.setCurrentText(current)
        box.setFocusPolicy(QtCore.Qt.FocusPolicy.NoFocus)
        box.currentTextChanged.connect(on_change)
        bar.addWidget(box)
        return box

    def _on_event(self, e: SessionEvent) -> None:
        at = "" if math.isnan(e.t_s) else f"{e.t_s:.2f} s "  # a dead process says no time
        self._events.append(f"{at}{e.kind}: {e.message}")

    def _watch_loop(self) -> None:
        """The loop gone without being stopped (its process killed, an error): said in the
        view at the next frame, with the way back (F5)."""
        died = self.session.died
        if died and not self.hud.alert:
            self.hud.alert = f"{died}: F5 restarts it"
            self.statusBar().showMessage(self.hud.alert)

    def _restart_loop(self) -> None:
        """A new loop (a new process) where the last one died: the vehicle from its initial
        state; a race's lap in progress is a DNF, as at a reset."""
        self.session.stop()
        self.session = self._new_session()
        self.session.add_listener(self._on_event)
        self._seq, self.hud.alert = 0, ""
        self.forget_trail()  # a new loop has no rows yet: nothing from before to drop
        self._relink(self.link_kind, self.law)  # the link and the law driven when it died

    def _link(self) -> Link:
        assert self.link is not None  # an in-process loop always has its link
        return self.link

    # ---- actions ----
    def start(self) -> None:
        """Run; a timed lap driven by hand first counts down (``countdown_s``, QSettings).
        A campaign's next stint waits, paused, for this too (``RaceDirector.awaiting_start``)."""
        if self._countdown_end is not None:
            return
        next_stint = self.race is not None and self.race.awaiting_start
        if self.session.running and not next_stint:
            return
        if not self.session.running and self.session.wait_finished(0):  # a loop runs once
            if self.session.died and not self.scripted:
                self._restart_loop()
            else:
                self.notify("this run has ended: close the window and start another")
                return
        if self.race is not None and not self.scripted and self.countdown_s > 0:
            self._countdown_end, self._countdown_went = self.clock() + self.countdown_s, False
            self._count_down()
        else:
            self._go()

    def _go(self) -> None:
        if self.race is not None:
            self.race.awaiting_start = False
        if not self.session.running:
            self.session.start()
        elif self.session.paused:
            self.session.resume()

    def _count_down(self) -> None:
        """3, 2, 1 in the HUD on the keys' clock, then GO for a second as the loop starts."""
        if self._countdown_end is None or self.race is None:
            return
        left = self._countdown_end - self.clock()
        if left > 0:
            self.race.countdown = str(math.ceil(left))
            return
        if not self._countdown_went:
            self._countdown_went = True
            self._go()
        self.race.countdown = "GO" if left > -1.0 else None
        if left <= -1.0:
            self._countdown_end = None

    def toggle_pause(self) -> None:
        if self.session.paused:
            self.session.resume()
        else:
            self.session.pause()

    def reset(self) -> None:
        self.session.reset()
        self.forget_trail()
        self.wheel.set_angle(0.0)
        self.release_keys()

    def forget_trail(self) -> None:
        """The trail and the plots start again (a reset; the race's next lap or stint); rows
        from before the reset still on their way are dropped until the tick goes back."""
        self._n = 0
        self._before_reset = self.session.seq > 0
        empty = np.zeros(0)
        self.plots.plot_window(empty, {n: empty for n, _, _ in ScrollingPlots.SIGNALS})

    def request_reset(self) -> None:
        """Backspace / Reset: at once, except in a campaign's timed lap, where it asks first
        (a confirmed restart is stored as one and left out of the analysis)."""
        race = self.race
        if race is None or race.campaign is None or not race.timer.lap_running:
            self.reset()
            return
        if self.restart_box is not None:
            return  # already asking
        box = QtWidgets.QMessageBox(
            QtWidgets.QMessageBox.Icon.Question,
            "Restart the lap?",
            "Restart this lap from the start? It is stored as a restart and left out of the "
            "analysis.",
            QtWidgets.QMessageBox.StandardButton.Yes | QtWidgets.QMessageBox.StandardButton.No,
            self,
        )
        box.setDefaultButton(QtWidgets.QMessageBox.StandardButton.No)
        self.restart_box = box

        def answered(button: int) -> None:
            self.restart_box = None
            if button == QtWidgets.QMessageBox.StandardButton.Yes and race.timer.lap_running:
                race.restart_next = True
                self.reset()

        box.finished.connect(answered)
        box.open()

    def release_keys(self) -> None:
        """After a reset the keys start from nothing held: a key still down acts again only
        once released and pressed (else it would bring back the old wheel angle)."""
        k = self.keys
        k.held.clear()
        k.centring = False
        self._sync_keys()
        self._keys_applied = (k.angle_deg, k.accelerator, k.brake)  # the controls as they are

    def set_gear(self, gear: str) -> bool:
        """Select a gear unless the gearbox would refuse it at the present speed (then the
        reason is shown in the HUD and the gear stays); whether it was taken."""
        current = self.session.driver.gear
        speed_kmh = 3.6 * float(self._buf[self._n - 1, COLUMN["vx_m_s"]]) if self._n else 0.0
        why = gear_refusal(self.vehicle, current, gear, speed_kmh)
        if why:
            self.notify(why)
            gear = current
        self.session.set_driver(gear=gear)
        for b in self.gears.buttons():
            b.setChecked(b.text() == gear)
        return not why

    def notify(self, text: str) -> None:
        """A message in the HUD (first in its column of notices) for NOTICE_MS of the wall
        clock (it is about the window, not the lap: it fades while paused too), and in the
        status bar; "" clears it."""
        self.hud.flash = text
        self.hud.update()
        if text:
            self._notice_timer.start(NOTICE_MS)
            self.statusBar().showMessage(text, NOTICE_MS)

    def set_blind(self, on: bool) -> None:
        """Blind stints: no readout that tells the laws apart (k req, the required-curvature
        preview, pump, pressures); the engineer's window (no campaign) shows them all."""
        self.blind = on
        self.instruments.set_blind(on)
        self.view.set_blind(on)
        self.driver_view.blind = on

    def _pedals(self) -> None:
        self.session.set_driver(
            accelerator=self.accel.value() / 100, brake=self.brake.value() / 100
        )

    def _controller(self, law: str | SteeringLaw) -> Controller:
        return Controller(self.config.with_law(law), self.cal)

    def _relink(self, kind: str, law: str | SteeringLaw) -> None:
        if isinstance(self.session, ProcessSession):
            self.session.switch_link(kind, law)  # the child opens it (errors as events)
        else:
            new = open_link(kind, self._controller(law), bus=self.bus)
            old, self.link = self.link, new
            self.session.switch_controller(new.source)
            if old is not None:
                QtCore.QTimer.singleShot(300, old.close)  # after the loop has let go of it
        self.link_kind = kind

    def switch_link(self, kind: str) -> None:
        try:
            self._relink(kind, self.law)
        except Exception as exc:  # an adapter that is not there: say so, keep the old link
            self.statusBar().showMessage(f"cannot switch to {kind}: {exc}", 8000)
            self.link_box.blockSignals(True)
            self.link_box.setCurrentText(self.link_kind)
            self.link_box.blockSignals(False)

    def switch_law(self, law_name: str) -> None:
        self.set_law(self.config.with_law(law_name).law)

    def set_law(self, law: SteeringLaw) -> None:
        """Drive with this law from now on (a campaign's laws carry their own parameters)."""
        self._relink(self.link_kind, law)
        self.law = law
        self.keys.set_lock(law.alpha_max_deg)
        self.wheel.set_lock(law.alpha_max_deg, law.dead_zone_deg)

    def set_camera(self, mode: str) -> None:
        """chase / heading-up: the driver's view; follow / fixed: the map. The minimap is
        shown wherever the whole course is not already in view."""
        self.camera = mode
        if mode in DRIVER_CAMERAS:
            self.driver_view.camera = mode
            self.stage.show_view(self.driver_view)
        else:
            self.view.camera = mode
            self.stage.show_view(self.view)
            if mode == "fixed":
                self.view.frame_course()
        self.hud.minimap = mode != "fixed"
        if self._n:
            self._draw(self._buf[: self._n])

    def show_course(self, course: Course) -> None:
        for view in (self.view, self.driver_view, self.hud):
            view.show_course(course)
        if self.camera == "fixed":  # restored from the settings before the course was known
            self.view.frame_course()

    def mark_cones(self, hit: set[int]) -> None:
        self.view.mark_cones(hit)
        self.driver_view.mark_cones(hit)

    def set_recording(self, on: bool) -> None:
        if not on:
            self.session.stop_recording()
            return
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        path = Path(str(self.settings.value("record_dir", "."))) / f"hstv-run-{stamp}.mf4"
        meta = run_metadata(
            f"GUI run on {self.vehicle.name}",
            {"vehicle": self.vehicle, "controller": self.config, "calibration": self.cal},
            link=self.link_kind,
            law=self.law.name,
        )
        self.session.start_recording([path], meta)
        self.statusBar().showMessage(f"recording to {path}", 5000)

    # ---- a real wheel (SDL2) ----
    def calibrate_wheel(self) -> None:
        if self.joystick is None:
            self.statusBar().showMessage("no wheel support: start with --joystick", 5000)
            return
        from hstv_hil.gui.calibration import CalibrationDialog

        path = Path(str(self.settings.value("joystick_file", "hstv-joystick.toml")))
        self._calibrating = True  # the dialog reads the wheel: its buttons map, not drive
        try:
            CalibrationDialog(self.joystick, path, self, law_lock_deg=self.law.alpha_max_deg).exec()
        finally:
            self._calibrating = False

    def read_wheel(self) -> None:
        """The wheel and its pedals drive while a device is connected; otherwise nothing
        changes and the keyboard and mouse drive."""
        if self._calibrating:
            return
        state = self.joystick.poll() if self.joystick is not None else None
        if state is None or self.scripted:
            return
        self.wheel.set_angle(state.steering_deg)
        if state.accelerator is not None:
            self.accel.setValue(round(100 * state.accelerator))
        if state.brake is not None:
            self.brake.setValue(round(100 * state.brake))
        cfg = self.joystick.config if self.joystick is not None else None
        if cfg is None:
            return
        gears = list(self.vehicle.gear_names())
        now = gears.index(self.session.driver.gear)
        if cfg.gear_up_button in state.pressed and now + 1 < len(gears):
            self.set_gear(gears[now + 1])
        if cfg.gear_down_button in state.pressed and now > 0:
            self.set_gear(gears[now - 1])
        if cfg.turn_in_place_button >= 0:
            self.turn_button.setChecked(cfg.turn_in_place_button in state.held)

    # ---- keyboard ----
    def keyPressEvent(self, event: QtGui.QKeyEvent) -> None:
        key = QtCore.Qt.Key(event.key())
        if event.isAutoRepeat():
            return
        if key in GEAR_KEYS and GEAR_KEYS[key] in self.vehicle.gear_names():
            self.set_gear(GEAR_KEYS[key])
        elif key in CONTROL_KEYS:
            if self.session.running and self.session.paused:
                return  # paused: the controls are frozen
            self._sync_keys()
            self.keys.press(CONTROL_KEYS[key], self.clock())
        elif key == QtCore.Qt.Key.Key_Space:
            self.turn_button.setChecked(True)
        elif key == QtCore.Qt.Key.Key_E:
            self.session.set_driver(starter=True)
        elif key == QtCore.Qt.Key.Key_F5:
            self.start()
        elif key == QtCore.Qt.Key.Key_P:
            self.toggle_pause()
        elif key == QtCore.Qt.Key.Key_Backspace:
            self.request_reset()
        else:
            super().keyPressEvent(event)

    def keyReleaseEvent(self, event: QtGui.QKeyEvent) -> None:
        if event.isAutoRepeat():
            return
        key = QtCore.Qt.Key(event.key())
        if key in CONTROL_KEYS:
            self.keys.release(CONTROL_KEYS[key], self.clock())
        elif key == QtCore.Qt.Key.Key_Space:
            self.turn_button.setChecked(False)
        elif key == QtCore.Qt.Key.Key_E:
            self.session.set_driver(starter=False)

    @property
    def scripted(self) -> bool:
        """A scenario's script drives (``--drive``): the controls only show what it does."""
        return self._scripted

    def _sync_keys(self) -> None:
        """The keys go on from wherever the mouse or a slider left the controls."""
        k = self.keys
        k.advance(self.clock())
        if not k.held:
            k.angle_deg = max(-k.lock_deg, min(k.lock_deg, self.wheel.angle_deg))
            k.accelerator, k.brake = self.accel.value() / 100, self.brake.value() / 100

    def drive_by_keys(self) -> None:
        """The controls as the keys have moved them up to now."""
        if self.scripted:
            return
        k = self.keys
        if self.session.running and self.session.paused:  # frozen: the pause time is lost
            k.t = max(k.t, self.clock())
            return
        if self.wheel.dragging:
            k.set_angle(self.wheel.angle_deg, self.clock())
            return
        k.advance(self.clock())
        state = (k.angle_deg, k.accelerator, k.brake)
        if state != self._keys_applied:  # only what the keys moved: not the mouse's settings
            self._keys_applied = state
            self.wheel.set_angle(k.angle_deg)
            self.accel.setValue(round(100 * k.accelerator))
            self.brake.setValue(round(100 * k.brake))

    # ---- redraw at 60 Hz from the telemetry ----
    def redraw(self) -> None:
        start = time.perf_counter()
        self._redraw()
        self.redraw_ms.append(1e3 * (time.perf_counter() - start))
        if len(self.redraw_ms) > 100_000:
            del self.redraw_ms[:50_000]

    def _redraw(self) -> None:
        self.frames += 1
        self.read_wheel()
        wheel_connected = self.joystick is not None and self.joystick.connected
        if self._wheel_was_connected and not wheel_connected:  # the keys take over, centred
            self._sync_keys()
            self.keys.centring = True
        self._wheel_was_connected = wheel_connected
        if not wheel_connected:
            self.drive_by_keys()
        self._watch_loop()
        batch = self.session.read_since(self._seq)
        self._seq = batch.last_seq
        self._count_down()
        if self.race is not None:
            self.race.feed(batch.rows)
        self._append(batch.rows[-TRAIL_TICKS:])
        if self._n:
            self._draw(self._buf[: self._n])
        self._status()

    def _append(self, rows: np.ndarray) -> None:
        """Onto the trail; from a reset on (the tick goes back) the trail starts again, so it
        never joins the position before the reset to the start."""
        if rows.shape[0]:
            ticks = np.concatenate(([self._last_tick], rows[:, COLUMN["tick"]]))
            self._last_tick = float(ticks[-1])
            back = np.flatnonzero(np.diff(ticks) < 0)
            if back.size:
                rows, self._n, self._before_reset = rows[back[-1] :], 0, False
            elif self._before_reset:
                return
        n = rows.shape[0]
        if self._n + n > self._buf.shape[0]:
            keep = TRAIL_TICKS - n
            self._buf[:keep] = self._buf[self._n - keep : self._n]
            self._n = keep
        self._buf[self._n : self._n + n] = rows
        self._n += n

    def show_still(self, at: InitialState) -> None:
        """The vehicle where it stands before any telemetry (before F5, after a reset)."""
        row = np.zeros((1, len(COLUMN)))
        for name, value in (("x_m", at.x_m), ("y_m", at.y_m), ("heading_rad", at.heading_rad)):
            row[0, COLUMN[name]] = value
        row[0, COLUMN["vx_m_s"]] = at.speed_m_s
        self._draw_views(row)

    def _draw(self, h: np.ndarray) -> None:
        self._draw_views(h)
        c, last = COLUMN, h[-1]
        self.instruments.show_row(last)
        if self.scripted:
            self.wheel.display(float(last[c["steering_angle_deg"]]))
            for slider, name in ((self.accel, "accelerator"), (self.brake, "brake")):
                slider.blockSignals(True)
                slider.setValue(round(100 * float(last[c[name]])))
                slider.blockSignals(False)
        if self.frames % PLOT_EVERY and self.session.running:  # 30 s plots: not every frame
            return
        recent = h[-3000:]
        self.plots.plot_window(
            recent[:, c["t_s"]], {n: recent[:, c[n]] for n, _, _ in ScrollingPlots.SIGNALS}
        )

    def _draw_views(self, h: np.ndarray) -> None:
        c, last = COLUMN, h[-1]
        step = max(1, h.shape[0] // 4000)  # the trail drawn with at most ~4000 points
        trail = np.concatenate([h[:-1:step], h[-1:]])
        x, y, heading = (float(last[c[n]]) for n in ("x_m", "y_m", "heading_rad"))
        vx, k_req, k_act = (
            float(last[c[n]]) for n in ("vx_m_s", "curvature_req_1_m", "curvature_actual_1_m")
        )
        if self.camera in DRIVER_CAMERAS:
            r = self.vehicle.running_gear.drive_wheel_radius_m
            self.driver_view.set_pose(
                x,
                y,
                heading,
                float(last[c["t_s"]]),
                vx=vx,
                k_req=k_req,
                k_act=k_act,
                track_speed_m_s=(
                    r * float(last[c["drive_wheel_left_rad_s"]]),
                    r * float(last[c["drive_wheel_right_rad_s"]]),
                ),
                trail=trail[:, [c["x_m"], c["y_m"]]],
            )
        else:
            self.view.update_pose(trail[:, c["x_m"]], trail[:, c["y_m"]], heading, vx, k_req, k_act)
        self.hud.pose = (x, y, heading)
        self.hud.update()

    def _status(self) -> None:
        if self.frames % SIDE_FIT_EVERY == 0:  # a layout query: not at every frame
            self._fit_side()
        s = self.session
        if not s.running:
            ended = "ended (the script is done)" if self.scripted else "ended"
            ready = "stopped - F5 starts" if s.ready else "starting the loop..."
            self.status.setText(ended if s.wait_finished(0) else ready)
            return
        lat = s.stats(last=100).lateness
        state = "paused" if s.paused else ("real time" if s.realtime else "lock-step")
        rec = ", recording" if s.recording else ""
        if self.joystick is not None:
            rec += f" | wheel: {self.joystick.name or 'none (keyboard)'}"
        self.status.setText(
            f"{state}{rec} | link {self.link_kind} | lateness p99 {lat.lateness_us_p99:.0f} us"
            f" | overruns {lat.overruns}"
        )
        if self._events:
            self.statusBar().showMessage(self._events[-1], 5000)
            self._events.clear()

    # ---- settings ----
    def _restore(self) -> None:
        """Layout and the driver's choices from the last session (simulation parameters come
        only from the config files)."""
        k = self.keys
        k.steer_rate_deg_s = float(str(self.settings.value("steer_rate_deg_s", k.steer_rate_deg_s)))
        k.centre_rate_deg_s = float(
            str(self.settings.value("centre_rate_deg_s", k.centre_rate_deg_s))
        )
        law = str(self.settings.value("law", self.config.law.name))
        if self._restore_law and law in LAW_NAMES and law != self.law_box.currentText():
            self.law_box.setCurrentText(law)
        geometry = self.settings.value("geometry")
        if geometry is not None:
            self.restoreGeometry(geometry)
        else:
            self.resize(1400, 900)
        camera = str(self.settings.value("camera", self.camera))
        if camera in CAMERAS:
            self.camera_box.setCurrentText(camera)
        self.set_camera(self.camera_box.currentText())

    def showEvent(self, event: QtGui.QShowEvent) -> None:
        self._fit_side()
        super().showEvent(event)

    def _fit_side(self) -> None:
        """The side column as wide as what it holds now (a race's panel is added after the
        layout is built, the instruments' values widen once driving), plus its scroll bar:
        it scrolls, never clips; it only grows, so it does not jitter."""
        scroll, inner_widget = self._side_scroll, self._side_scroll.widget()
        inner = inner_widget.minimumSizeHint().width() if inner_widget is not None else 0
        wanted = inner + scroll.verticalScrollBar().sizeHint().width()
        if wanted > scroll.minimumWidth():
            scroll.setMinimumWidth(wanted)

    def closeEvent(self, event: QtGui.QCloseEvent) -> None:
        self.settings.setValue("geometry", self.saveGeometry())
        self.settings.setValue("camera", self.camera)
        self.settings.setValue("law", self.law_box.currentText())
        self.settings.setValue("steer_rate_deg_s", self.keys.steer_rate_deg_s)
        self.settings.setValue("centre_rate_deg_s", self.keys.centre_rate_deg_s)
        self._timer.stop()
        if self.ecu_panel is not None:
            self.ecu_panel.close_ecu()
        self.session.stop()
        if self.link is not None:
            self.link.close()
        if self.race is not None:
            self.race.release()
        super().closeEvent(event)
