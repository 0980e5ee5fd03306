"""The driver's cameras against geometry, the view's moving parts (treads, falling cones),
camera switching, and the window's cold states (vehicle drawn before F5, no "-0.0", plots
with a minimum span)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PySide6 import QtGui

from hstv_hil.gui.camera import ChaseCamera, TopDownCamera
from hstv_hil.gui.driver_view import CONE_FALL_S, CONE_HEIGHT_M, DriverView, cone_tip
from hstv_hil.gui.instruments import Instruments, ScrollingPlots
from hstv_hil.gui.text import lap_clock, plain, signed
from hstv_hil.gui.window import MainWindow
from hstv_hil.model.params import VehicleParams
from hstv_hil.realtime.telemetry import COLUMN
from hstv_hil.scenarios.timetable import load_scenario
from tests.gui.conftest import WindowFactory

W, H = 1000.0, 600.0


@pytest.mark.parametrize("heading", [0.0, 2.0, -2.8])
def test_chase_camera_perspective(heading: float) -> None:
    cam = ChaseCamera()
    cam.follow(10.0, -5.0, heading, 0.0)
    c, s = math.cos(heading), math.sin(heading)
    # behind the vehicle at back_m, and looking along its heading
    assert (cam.x, cam.y) == pytest.approx((10.0 - cam.back_m * c, -5.0 - cam.back_m * s))
    forward, _, _ = cam._axes()
    along_axis = cam.position() + 50.0 * forward
    px, ok = cam.project(along_axis[None, :], W, H)
    assert ok[0] and px[0] == pytest.approx((W / 2, H / 2))
    # ground far ahead converges on the horizon; a point left of the path is left on screen
    far = np.array([[10.0 + 1e6 * c, -5.0 + 1e6 * s, 0.0]])
    assert cam.project(far, W, H)[0][0, 1] == pytest.approx(cam.horizon_px(W, H), abs=0.5)
    left = np.array([[10.0 + 20 * c - 3 * s, -5.0 + 20 * s + 3 * c, 0.0]])
    assert cam.project(left, W, H)[0][0, 0] < W / 2
    # a pinhole (level here, to write it down): x = W/2 - f lateral / d, height f 2 m / d
    level = ChaseCamera(pitch_deg=0.0)
    level.follow(10.0, -5.0, heading, 0.0)
    f = level.focal_px(W)
    for d in (20.0, 40.0):
        at = (level.x + d * c - 3 * s, level.y + d * s + 3 * c)  # d ahead, 3 m left
        px, _ = level.project(np.array([[*at, 0.0], [*at, 2.0]]), W, H)
        assert px[0, 0] == pytest.approx(W / 2 - f * 3.0 / d)
        assert px[0, 1] - px[1, 1] == pytest.approx(f * 2.0 / d)
    # behind the camera: not drawn
    behind = np.array([[cam.x - 5 * c, cam.y - 5 * s, 0.0]])
    assert not cam.project(behind, W, H)[1][0]


def test_chase_camera_swings_with_a_first_order_lag() -> None:
    cam = ChaseCamera(lag_s=0.35)
    cam.follow(0.0, 0.0, 0.0, 0.0)
    cam.follow(0.0, 0.0, 1.0, 0.35)  # a 1 rad step, one time constant later
    assert cam.yaw == pytest.approx(1.0 - math.exp(-1.0))
    positions = []
    for i in range(200):  # a 10 m/s turn at 0.5 rad/s, 60 frames a second
        t = i / 60
        cam.follow(10 * t, 0.0, 0.5 * t, 1 / 60)
        positions.append((cam.x, cam.y))
    steps = np.hypot(*np.diff(np.array(positions), axis=0).T)
    assert steps.max() < 0.5  # no jumps: at most a few frames' travel per frame


@pytest.mark.parametrize("heading", [0.0, 1.0, 3.0])
def test_heading_up_turns_the_whole_scene(heading: float) -> None:
    cam = TopDownCamera(lag_s=0.0)
    cam.follow(3.0, 4.0, heading, 0.0)
    c, s = math.cos(heading), math.sin(heading)
    world = np.array([[3.0, 4.0, 0], [3 + 10 * c, 4 + 10 * s, 0], [3 - 10 * s, 4 + 10 * c, 0]])
    px, _ = cam.project(world, W, H)
    scale = H / cam.metres_per_height
    assert px[0] == pytest.approx((W / 2, (1 - cam.ahead_fraction) * H))  # room in front
    assert px[1] == pytest.approx(px[0] - (0.0, 10 * scale))  # ahead: straight up
    assert px[2] == pytest.approx(px[0] - (10 * scale, 0.0))  # left: straight left


@pytest.mark.parametrize("heading", [0.0, 1.0, 3.0])
def test_follow_is_north_up_with_room_ahead(heading: float) -> None:
    cam = TopDownCamera(north_up=True, lag_s=0.0)
    cam.follow(3.0, 4.0, heading, 0.0)
    px, _ = cam.project(np.array([[3.0, 4.0, 0], [13.0, 4.0, 0], [3.0, 14.0, 0]]), W, H)
    scale = H / cam.metres_per_height
    assert px[1] - px[0] == pytest.approx((10 * scale, 0.0))  # +x: right
    assert px[2] - px[0] == pytest.approx((0.0, -10 * scale))  # +y: up, whatever the heading
    lead = cam.lead_fraction * H  # the vehicle that far behind the middle, along its heading
    expected = (W / 2 - lead * math.cos(heading), H / 2 + lead * math.sin(heading))
    assert px[0] == pytest.approx(expected)
    cam.zoom(1.0)
    assert cam.metres_per_height == pytest.approx(60.0 / 1.15)


def test_cone_falls_away_from_the_vehicle() -> None:
    base = np.array([5.0, 5.0, 0.0])
    assert cone_tip(base, None, 0.0) == pytest.approx(base + np.array([0, 0, CONE_HEIGHT_M]))
    half = cone_tip(base, CONE_FALL_S / 2, math.pi / 2)
    assert half[2] == pytest.approx(CONE_HEIGHT_M * math.cos(math.pi / 4))
    down = cone_tip(base, 2 * CONE_FALL_S, math.pi / 2)  # fallen towards +y, flat
    assert down == pytest.approx(base + np.array([0, CONE_HEIGHT_M, 0]), abs=1e-12)


@pytest.mark.parametrize("which", ["vehicle", "vehicle32"])
def test_treads_run_at_each_tracks_speed_and_the_view_paints(
    qtbot: object, request: pytest.FixtureRequest, which: str
) -> None:
    view = DriverView(request.getfixturevalue(which))  # both shipped vehicles' geometry
    qtbot.addWidget(view)  # type: ignore[attr-defined]
    view.resize(800, 500)
    view.set_pose(0.0, 0.0, 0.0, 1.0, track_speed_m_s=(4.0, 1.0))
    view.set_pose(1.0, 0.0, 0.0, 1.5, track_speed_m_s=(4.0, 1.0))
    assert view.tread_m == pytest.approx([2.0, 0.5])
    view.set_pose(0.0, 0.0, 0.0, 0.0)  # a reset: time went back, nothing runs on
    assert view.tread_m == pytest.approx([2.0, 0.5])
    for camera in ("chase", "heading-up"):
        view.camera = camera
        image = view.grab().toImage()
        # the hull is where the camera puts the vehicle's roof
        roof = np.array([[0.0, 0.0, 1.8]])
        ((x, y),) = view.cam.project(roof, view.width(), view.height())[0]
        colour = QtGui.QColor(image.pixel(round(x), round(y) + 3))
        assert colour.green() > colour.blue() + 20, (camera, colour.name())  # olive, not sky


def test_cold_window_shows_the_vehicle_and_no_negative_zero(
    window: MainWindow, qtbot: object
) -> None:
    assert window.camera == "chase" and window.stage.layers.currentWidget() is window.driver_view
    assert window.driver_view.pose == (0.0, 0.0, 0.0)  # drawn where it stands, before F5
    qtbot.waitUntil(lambda: window.session.ready, timeout=60_000)  # type: ignore[attr-defined]
    window.redraw()
    assert window.status.text() == "stopped - F5 starts"  # (before: "starting the loop...")
    row = np.zeros(len(COLUMN))
    for name in ("vx_m_s", "speed_m_s", "pump_h_cmd", "swashplate", "curvature_req_1_m"):
        row[COLUMN[name]] = -1e-9
    instruments = Instruments()
    qtbot.addWidget(instruments)  # type: ignore[attr-defined]
    instruments.show_row(row)
    texts = [label.text() for label in instruments.values.values()]
    assert not any("-0.0" in t or "-0 " in t for t in texts), texts
    assert signed(-0.004) == "0.00" and signed(0.006) == "+0.01" and plain(-1e-9) == "0.0"
    assert lap_clock(62.346) == "1:02.35" and lap_clock(9.5) == "9.50"


def test_plots_keep_a_minimum_span(qtbot: object) -> None:
    plots = ScrollingPlots()
    qtbot.addWidget(plots)  # type: ignore[attr-defined]
    t = np.arange(0, 5, 0.01)
    noise = 1e-9 * np.sin(t * 50)
    plots.plot_window(t, {name: noise for name, _, _ in ScrollingPlots.SIGNALS})
    for name, _, span in ScrollingPlots.SIGNALS:
        lo, hi = plots.plots[name].viewRange()[1]
        assert hi - lo >= span  # noise stays a flat line
    big = 3.0 * np.sin(t)
    plots.plot_window(t, {name: big for name, _, _ in ScrollingPlots.SIGNALS})
    lo, hi = plots.plots["vy_m_s"].viewRange()[1]
    assert lo <= big.min() and hi >= big.max()


def test_plots_scroll_with_the_last_30_s_and_restart_on_a_reset(qtbot: object) -> None:
    plots = ScrollingPlots()
    qtbot.addWidget(plots)  # type: ignore[attr-defined]
    t = np.arange(0, 75, 0.01)  # 75 s: once stopped at 30 s, blank after 60 s
    plots.plot_window(t, {name: np.sin(t) for name, _, _ in ScrollingPlots.SIGNALS})
    for name, _, _ in ScrollingPlots.SIGNALS:
        assert plots.plots[name].viewRange()[0] == pytest.approx([44.99, 74.99])  # the last tick
        x, _ = plots.curves[name].getData()
        assert x.min() >= 44.99 - 1e-9 and x.max() == pytest.approx(74.99)
    after = np.concatenate([t, np.arange(0, 3, 0.01)])  # a reset: time starts again
    plots.plot_window(after, {name: np.cos(after) for name, _, _ in ScrollingPlots.SIGNALS})
    x, _ = plots.curves["vx_m_s"].getData()
    assert x.max() < 3.0 and plots.plots["vx_m_s"].viewRange()[0] == pytest.approx([0.0, 30.0])


def test_cameras_switch_views_and_the_minimap(window: MainWindow) -> None:
    for camera, view, minimap in (
        ("heading-up", window.driver_view, True),
        ("follow", window.driver_view, True),
        ("fixed", window.view, False),
        ("chase", window.driver_view, True),
    ):
        window.camera_box.setCurrentText(camera)
        assert window.stage.layers.currentWidget() is view and window.hud.minimap is minimap


def test_blind_view_paints_no_required_curvature(qtbot: object, vehicle: VehicleParams) -> None:
    view = DriverView(vehicle)
    qtbot.addWidget(view)  # type: ignore[attr-defined]
    view.resize(800, 500)

    def orange_pixels() -> int:
        view.set_pose(0.0, 0.0, 0.0, 0.0, vx=8.0, k_req=0.05, k_act=-0.02)
        image = view.grab().toImage()
        hits = 0
        for x in range(0, image.width(), 2):
            for y in range(0, image.height(), 2):
                c = QtGui.QColor(image.pixel(x, y))
                hits += abs(c.red() - 0xE6) < 12 and abs(c.green() - 0x7E) < 12 and c.blue() < 60
        return hits

    assert orange_pixels() > 50  # the required path, curving left, is drawn
    view.blind = True
    assert orange_pixels() == 0  # blind: not a pixel of it (the actual path stays)


def test_a_finished_run_says_so(vehicle: VehicleParams, lockstep_window: WindowFactory) -> None:
    scenario = load_scenario("s-manoeuvre-steering")
    w = lockstep_window(
        initial=scenario.initial_state(vehicle),
        script=scenario.driver_timeline(vehicle).truncated(50),
    )
    w.start()
    assert w.session.wait_finished(30.0)
    w.redraw()
    assert w.status.text() == "ended (the script is done)"
    w.start()  # F5 again: said, not an exception
    assert "has ended" in w.hud.flash
    w.close()
