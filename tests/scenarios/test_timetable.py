from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hstv_hil.config import ConfigError, shipped
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.state import U
from hstv_hil.scenarios.timetable import load_scenario

SHIPPED = shipped("scenarios")
STIFF = {"bang-bang-steer", "pivot-breakaway", "reverse-at-speed", "brake-full-pump"}


def test_required_scenarios_are_shipped() -> None:
    assert {"s-manoeuvre", "step-steer", "pivot-turn", "straight-accel"} | STIFF <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenarios_load_and_sample(vehicle: VehicleParams, name: str) -> None:
    sc = load_scenario(name)
    n = round(sc.duration_s / 0.01)
    timeline = sc.driver_timeline(vehicle)
    assert timeline.t_s.shape == (n,)
    if sc.holds_speed:
        assert np.isfinite(timeline.target_speed_m_s).all()
    if sc.needs_controller:
        timeline = sc.driver_timeline(vehicle)
        assert timeline.steering_deg.shape == (n,) and len(timeline.gear) == n
        assert np.isfinite(timeline.steering_deg).all()
        with pytest.raises(ConfigError, match="run it with a controller"):
            sc.tick_inputs(vehicle)
    elif not sc.holds_speed:
        ticks = sc.tick_inputs(vehicle)
        assert ticks.shape[0] == n
        assert np.isfinite(ticks).all()


def test_driver_timeline_of_a_steering_scenario(vehicle: VehicleParams) -> None:
    tl = load_scenario("pivot-turn-steering").driver_timeline(vehicle)
    assert not tl.turn_in_place[49] and tl.turn_in_place[50] and not tl.turn_in_place[1200]
    assert tl.steering_deg[150] == pytest.approx(15.0) and tl.steering_deg[500] == 30.0
    assert set(tl.gear) == {"N"}
    gears = load_scenario("gear-change-steering").driver_timeline(vehicle).gear
    assert (gears[999], gears[1000], gears[2000]) == ("2", "3", "4")


def test_inputs_are_sampled_once_per_tick(vehicle: VehicleParams) -> None:
    ticks = load_scenario("pivot-turn").tick_inputs(vehicle)
    # the pump ramp of the pivot turn: 0 at 1 s, 0.5 from 2 s, back to 0 at 11 s
    assert ticks.shape[0] == 1400
    assert ticks[100, U.PUMP_H] == 0.0
    assert ticks[150, U.PUMP_H] == pytest.approx(0.25)
    assert ticks[400, U.PUMP_H] == 0.5 and ticks[1150, U.PUMP_H] == 0.0
    assert (ticks[:, U.ENGINE_ON] == 1.0).all()


def test_speed_scenarios_choose_the_vehicles_gear_and_hold_the_speed(
    vehicle: VehicleParams, vehicle32: VehicleParams
) -> None:
    """'30 km/h' means 30 km/h on both vehicles: the speed keeper works the pedal and 'auto'
    picks each vehicle's gear for the speed."""
    from tests.conftest import run

    sc = load_scenario("s-manoeuvre")
    assert sc.initial_gear(vehicle) == "3" and sc.initial_gear(vehicle32) == "3"
    with pytest.raises(ConfigError, match="tick by tick"):
        sc.tick_inputs(vehicle)
    for v in (vehicle, vehicle32):
        speed = np.hypot(*run(v, sc).states[:, :2].T) * 3.6
        assert abs(speed[200] - 30.0) < 0.5, v.name  # straight, before the turns
        assert speed.min() > 27.0 and speed.max() < 31.0, v.name
    assert vehicle.gear_for_speed(40 / 3.6) == "3" and vehicle32.gear_for_speed(60 / 3.6) == "5"
    assert vehicle.gear_for_speed(-2.0) == "R"


def test_gear_schedule_steps(vehicle: VehicleParams) -> None:
    ticks = load_scenario("straight-accel").tick_inputs(vehicle)
    assert ticks[0, U.GEAR_RATIO] == 4.8
    assert ticks[299, U.GEAR_RATIO] == 4.8 and ticks[300, U.GEAR_RATIO] == 2.9


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[channels.pump_h]\nt_s = [0.0, 1.0]\nvalue = [0.0, 2.0]", "each must be in [-1.0, 1.0]"),
        ("[channels.pump_h]\nt_s = [1.0, 0.0]\nvalue = [0.0, 0.1]", "must be non-decreasing"),
        ("[channels.pump_h]\nt_s = [0.0]\nvalue = [0.0, 0.1]", "same, non-zero length"),
        ("[channels.steer]\nt_s = [0.0]\nvalue = [0.0]", "channels.steer: unknown key"),
        ("[channels.steering_deg]\nt_s = [0.0]\nvalue = [800.0]", "in [-720.0, 720.0]"),
        (
            "[channels.steering_deg]\nt_s = [0.0]\nvalue = [5.0]\n"
            "[channels.pump_h]\nt_s = [0.0]\nvalue = [0.1]",
            "cannot be mixed",
        ),
    ],
)
def test_bad_scenarios_are_rejected(tmp_path: Path, body: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(f'name = "bad"\nduration_s = 5.0\n{body}\n')
    with pytest.raises(ConfigError) as exc:
        load_scenario(str(path))
    assert message in str(exc.value)


def test_unknown_gear(vehicle: VehicleParams, tmp_path: Path) -> None:
    path = tmp_path / "gear.toml"
    path.write_text('name = "g"\nduration_s = 1.0\n[initial]\ngear = "5"\n')
    with pytest.raises(ConfigError, match="gear '5' unknown"):
        load_scenario(str(path)).tick_inputs(vehicle)
