"""``hstv-hil gui``: the window, a headless screenshot run, and the redraw benchmark."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable

import numpy as np
from PySide6 import QtCore, QtWidgets

from hstv_hil.canbus.bus import BusConfig
from hstv_hil.closedloop import controller_on, mismatch_line
from hstv_hil.config import ConfigError
from hstv_hil.gui.race import RaceSetup
from hstv_hil.gui.window import MainWindow
from hstv_hil.model.params import load_vehicle
from hstv_hil.race.campaign import open_or_create
from hstv_hil.race.driver import load_driver
from hstv_hil.race.runner import auto_timeline, course_start
from hstv_hil.realtime.process import ProcessSession, prestart
from hstv_hil.realtime.session import Session
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.scenarios.course import load_course
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, load_scenario

SETTLE_TICKS = 100  # the first second of a phase


def _pump(app: QtWidgets.QApplication, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        app.processEvents()
        time.sleep(0.002)


def _pump_until(
    app: QtWidgets.QApplication, condition: Callable[[], bool], what: str, timeout_s: float = 60.0
) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > end:
            raise RuntimeError(f"the loop's process did not {what} in {timeout_s:.0f} s")
        _pump(app, 0.002)


def _race(args: argparse.Namespace) -> RaceSetup | None:
    if args.campaign is not None and args.controller == "can":
        raise ConfigError(
            "--campaign with --controller can: the ECU on the bus steers with its own law, so "
            "the campaign's laws would not be the ones driven; use in-process or virtual-ecu"
        )
    if args.campaign is not None:
        campaign = open_or_create(
            args.campaign,
            course=args.course,
            laws=args.laws,
            laps=args.laps,
            controller=args.controller_config,
            vehicle=args.vehicle,
            seed=args.seed,
            calibration=args.calibration,
            practice=args.practice,
        )
        driver = args.driver
        while not driver:
            name, ok = QtWidgets.QInputDialog.getText(None, "hstv-hil", "Driver's name:")
            if not ok:
                campaign.close()
                raise ConfigError("--campaign: no driver's name given")
            driver = name.strip()
        try:  # before the window and its loop's process exist
            campaign.lock_driver(campaign.add_driver(driver))
        except ConfigError:
            campaign.close()
            raise
        return RaceSetup(campaign.course(), campaign, driver)
    if args.course is not None:
        return RaceSetup(load_course(args.course))
    return None


def run_gui(args: argparse.Namespace, bus: BusConfig | None) -> int:
    if not args.screenshot:  # (a screenshot run keeps its loop in this process)
        prestart()  # the loop's fork server imports while Qt starts and the window is built
    no_screen = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if (args.screenshot or args.bench) and "QT_QPA_PLATFORM" not in os.environ and no_screen:
        os.environ["QT_QPA_PLATFORM"] = "offscreen"
    existing = QtWidgets.QApplication.instance()
    app = existing if isinstance(existing, QtWidgets.QApplication) else QtWidgets.QApplication([])
    race = _race(args)
    if race is not None and race.campaign is not None:  # as it was when the campaign began
        vehicle, (config, cal) = race.campaign.vehicle(), race.campaign.controller()
    else:
        vehicle = load_vehicle(args.vehicle)
        config, cal = controller_on(vehicle, args.controller_config or "paper", args.calibration)
        line = mismatch_line(vehicle, cal)
        if line is not None:
            print(f"hstv-hil: warning: {line}", file=sys.stderr)
    settings = QtCore.QSettings("hstv-hil", "gui")
    kw: dict[str, object] = {"link_kind": args.controller, "bus": bus, "settings": settings}
    kw["restore_law"] = args.controller_config is None  # --controller-config wins
    kw["xcp_a2l"] = args.xcp_a2l
    if race is not None:
        kw["race"] = race
        kw["initial"] = course_start(race.course)
    if args.joystick:
        from hstv_hil.gui.joystick import Joystick, load_joystick_config

        kw["joystick"] = Joystick(load_joystick_config(args.joystick))
    if args.drive == "auto" and race is not None:
        driver = load_driver("auto")
        kw["script"] = auto_timeline(
            vehicle, config, cal, race.course, driver, args.seconds or 60.0
        )
    elif args.drive:
        scenario = load_scenario(args.drive)
        seconds = args.seconds or scenario.duration_s
        kw["initial"] = scenario.initial_state(vehicle)
        kw["script"] = scenario.driver_timeline(vehicle).truncated(round(seconds / CONTROL_TICK_S))
    if args.drive:
        kw["realtime"] = not args.screenshot  # a screenshot run goes as fast as it can
        kw["own_process"] = not args.screenshot
    window = MainWindow(vehicle, config, cal, **kw)  # type: ignore[arg-type]
    if args.camera:
        window.camera_box.setCurrentText(args.camera)
    if args.screenshot or args.bench:
        window.resize(1400, 900)  # the same picture / figure whatever the last layout
    window.show()
    if args.bench:
        return _bench(app, window, args.seconds or 60.0, args.json)
    if args.drive:
        window.start()
    if args.screenshot:
        while not window.session.wait_finished(0.01):
            app.processEvents()
        window.redraw()
        _pump(app, 0.3)
        window.grab().save(str(args.screenshot))
        print(f"wrote {args.screenshot} ({window.session.seq} ticks driven)")
        window.close()
        return 0
    return int(app.exec())


def _p99(values: list[float]) -> float:
    return round(float(np.percentile(values, 99)), 3) if values else 0.0


def _settled_p99(session: ProcessSession | Session) -> float | None:
    """Lateness p99 over the ticks after the first second (the start-up's late ticks, the
    child's first calls, weigh more in a short phase than in a long one)."""
    lateness = session.read_since(0).rows[SETTLE_TICKS:, COLUMN["lateness_us"]]
    return _p99(list(lateness)) if lateness.size else None


def _bench(app: QtWidgets.QApplication, window: MainWindow, seconds: float, as_json: bool) -> int:
    """Frames and the loop's lateness with the window redrawing, the wheel swinging +-30 deg;
    first the same loop alone (another session of the same spec, no window drawing) for a
    third of the time, to compare in the same run. paint_ms: the time each pass of the event
    loop spends outside ``redraw()`` (Qt's painting and the events)."""
    settled_without, startup = None, {}
    alone_s = seconds / 3
    if isinstance(window.session, ProcessSession):
        window._timer.stop()
        _pump(app, 3.0)  # the window's own loop process finishes starting first
        created = time.monotonic()
        alone = ProcessSession(window.session.spec)
        alone.set_driver(gear="3", accelerator=0.5)
        _pump_until(app, lambda: alone.ready, "come up")  # how long a window's loop takes
        ready = time.monotonic()
        alone.start()
        _pump_until(app, lambda: alone.seq > 0, "send telemetry")  # F5 with the loop up
        startup = {
            "loop_ready_s": round(ready - created, 3),
            "start_to_first_telemetry_s": round(time.monotonic() - ready, 3),
        }
        _pump(app, alone_s)
        alone.stop()
        without = alone.stats().lateness
        settled_without = _settled_p99(alone)
        window._timer.start()
    else:
        without = None
    window.set_gear("3")
    window.accel.setValue(50)
    window.countdown_s = 0.0  # measured from the first tick
    window.start()
    t0 = time.monotonic()
    frames0, paint_ms = window.frames, []
    while time.monotonic() - t0 < seconds:
        window.wheel.set_angle(30.0 * math.sin(2 * math.pi * (time.monotonic() - t0) / 8.0))
        redraws = len(window.redraw_ms)
        start = time.perf_counter()
        app.processEvents()
        took = 1e3 * (time.perf_counter() - start) - sum(window.redraw_ms[redraws:])
        if len(window.redraw_ms) > redraws:  # a frame was drawn in this pass
            paint_ms.append(took)
        time.sleep(0.001)
    window.session.stop()
    st = window.session.stats()  # the whole run's
    out = {
        "seconds": seconds,
        "size": [window.width(), window.height()],
        "fps": round((window.frames - frames0) / seconds, 1),
        "redraw_hz_timer": round(1000 / window._timer.interval(), 1),
        "redraw_ms_p50": round(float(np.median(window.redraw_ms)), 3) if window.redraw_ms else 0,
        "redraw_ms_p99": _p99(window.redraw_ms),
        "paint_ms_p99": _p99(paint_ms),
        "lateness_us_p50": st.lateness.lateness_us_p50,
        "lateness_us_p99": st.lateness.lateness_us_p99,
        "lateness_us_max": st.lateness.lateness_us_max,
        "lateness_us_p99_without_gui": without.lateness_us_p99 if without else None,
        "lateness_us_p99_settled": _settled_p99(window.session),
        "lateness_us_p99_settled_without_gui": settled_without,
        "overruns": st.lateness.overruns,
        "overruns_without_gui": without.overruns if without else None,
        "tick_us_median": st.tick_us_median,
        "ticks": st.ticks,
        "sched_fifo": st.sched_fifo,
        "load_1min": round(os.getloadavg()[0], 2),
        **startup,
    }
    window.close()
    if as_json:
        print(json.dumps(out))
    else:
        for key, value in out.items():
            print(f"{key:30s} {value}")
    return 0
