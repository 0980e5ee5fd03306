"""Headless stints: the automatic driver drives a course's laps with one steering law
(lock-step closed loop, plant + in-process controller, 10 ms ticks).

An open course (slalom, lane change) is driven once per lap from its start, at the course's
speed; a closed one (circuit, figure-eight) from a flying start, lap after lap.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from hstv_hil.closedloop import ClosedLoop, batch_controller
from hstv_hil.config import ConfigError
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import CHECK_EVERY, InitialState
from hstv_hil.model.state import A, S
from hstv_hil.race.campaign import Campaign
from hstv_hil.race.driver import AutoDriver, AutoDriverConfig
from hstv_hil.race.timing import Footprint, LapResult, LapTimer
from hstv_hil.scenarios.course import Course
from hstv_hil.scenarios.timetable import CONTROL_TICK_S, DriverTimeline
from hstv_hil.signals import CommandSource


def course_start(course: Course) -> InitialState:
    x, y, heading = course.start_pose()
    return InitialState(
        speed_m_s=course.config.speed_kmh / 3.6,
        gear=course.config.gear,
        x_m=x,
        y_m=y,
        heading_rad=heading,
    )


def run_stint(
    vehicle: VehicleParams,
    controller: ControllerConfig,
    calibration: Calibration,
    law: SteeringLaw,
    course: Course,
    laps: int,
    driver: AutoDriverConfig,
    *,
    gyro: bool = True,
    seed: int = 0,
    first_lap: int = 1,
    on_lap: Callable[[LapResult], None] | None = None,
    check: Callable[[float], None] | None = None,
    core: str = "python",
    source: CommandSource | None = None,
) -> list[LapResult]:
    """Drive laps ``first_lap`` .. ``laps`` (a stint resumed after a crash starts further
    on); each finished (or DNF) lap goes to ``on_lap`` as it ends. The driver's imprecision
    is seeded by ``seed`` and the lap number, so a stint replays exactly. ``check(t)`` every
    CHECK_EVERY ticks may raise to stop the stint (a sweep's timeout). ``core``: which
    controller (``closedloop.batch_controller``: the C core gives the same laps); ``source``:
    another controller instead (an FMU's: its own law, ``law`` unused)."""
    if course.config.gear not in vehicle.gear_names():
        raise ConfigError(f"course {course.name}: gear {course.config.gear!r} not in this vehicle")
    if source is None:
        source = batch_controller(controller.with_law(law), calibration, core)
    loop = ClosedLoop(vehicle, source, gyro=gyro)
    auto = AutoDriver(course, driver)
    footprint = Footprint.of(vehicle)
    results: list[LapResult] = []
    todo = laps - first_lap + 1
    runs = [1] * todo if not course.closed else [todo]
    for run, laps_this_run in enumerate(runs):
        loop.reset(course_start(course))
        auto.reset(seed * 1000 + first_lap + run)
        timer = LapTimer(course, footprint)
        # time to reach the first gate at a crawl, then the limit of every lap
        budget_s = course.length_m / 1.0 + laps_this_run * course.config.time_limit_s
        st = loop.plant.state
        while len(timer.laps) < laps_this_run and loop.t_s < budget_s:
            controls = auto.step(st[S.X], st[S.Y], st[S.THETA], st[S.VX], st[S.WZ])
            loop.tick(controls)
            if check is not None and round(loop.t_s / CONTROL_TICK_S) % CHECK_EVERY == 0:
                check(loop.t_s)
            st, ay = loop.plant.state, loop.plant.aux[A.AY]
            pose = (st[S.X], st[S.Y], st[S.THETA])
            for event in timer.feed(loop.t_s, *pose, controls.steering_angle_deg, ay, st[S.VX]):
                if event.lap is not None:
                    lap = dataclasses.replace(event.lap, lap=first_lap + len(results))
                    results.append(lap)
                    if on_lap is not None:
                        on_lap(lap)
        while len(timer.laps) < laps_this_run:  # never reached the finish: DNF
            lap = dataclasses.replace(timer.abandon(loop.t_s), lap=first_lap + len(results))
            results.append(lap)
            if on_lap is not None:
                on_lap(lap)
    return results


def auto_timeline(
    vehicle: VehicleParams,
    controller: ControllerConfig,
    calibration: Calibration,
    course: Course,
    driver: AutoDriverConfig,
    seconds: float,
    *,
    seed: int = 0,
) -> DriverTimeline:
    """What the automatic driver does on the course from its start for ``seconds``, as a
    script (``hstv-hil gui --course C --drive auto``: a lock-step replay drives the same
    path, since the plant and the controller are deterministic)."""
    loop = ClosedLoop(vehicle, Controller(controller, calibration))
    loop.reset(course_start(course))
    auto = AutoDriver(course, driver)
    auto.reset(seed)
    n = round(seconds / CONTROL_TICK_S)
    steering, accelerator, brake = np.zeros(n), np.zeros(n), np.zeros(n)
    for i in range(n):
        st = loop.plant.state
        controls = auto.step(st[S.X], st[S.Y], st[S.THETA], st[S.VX], st[S.WZ])
        loop.tick(controls)
        steering[i], accelerator[i], brake[i] = (
            controls.steering_angle_deg,
            controls.accelerator,
            controls.brake,
        )
    return DriverTimeline(
        t_s=np.arange(n, dtype=np.float64) * CONTROL_TICK_S,
        accelerator=accelerator,
        brake=brake,
        steering_deg=steering,
        turn_in_place=np.zeros(n, dtype=bool),
        gear=(course.config.gear,) * n,
        target_speed_m_s=np.full(n, np.nan),
    )


def drive_campaign(
    campaign: Campaign,
    driver: AutoDriverConfig,
    *,
    gyro: bool = True,
    on_lap: Callable[[str, LapResult], None] | None = None,
) -> None:
    """The automatic driver's stints of a campaign (its vehicle, controller and course), in
    its order, resuming where a killed run stopped; every lap is committed as it ends."""
    vehicle, (controller, calibration), course = (
        campaign.vehicle(),
        campaign.controller(),
        campaign.course(),
    )
    name = campaign.add_driver(driver.name, automatic=True)
    campaign.keep_auto_driver(name, dataclasses.asdict(driver))
    while (todo := campaign.next_stint(name)) is not None:
        letter, first = todo
        stint = campaign.stint_id(name, letter)

        def record(lap: LapResult, stint: int = stint, letter: str = letter) -> None:
            campaign.record_lap(stint, lap)
            if on_lap is not None:
                on_lap(letter, lap)

        run_stint(
            vehicle,
            controller,
            calibration,
            campaign.laws[letter],
            course,
            campaign.settings.laps,
            driver,
            gyro=gyro,
            seed=campaign.settings.seed % 1_000_000,
            first_lap=first,
            on_lap=record,
        )
