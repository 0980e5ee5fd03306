"""Headless stints: the automatic driver drives a course's laps with one steering law
(lock-step closed loop, plant + in-process controller, 10 ms ticks).

An open course (slalom, lane change) is driven once per lap from its start, at the course's
speed; a closed one (circuit, figure-eight) from a flying start, lap after lap.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from hstv_hil.closedloop import ClosedLoop
from hstv_hil.config import ConfigError, build
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import Controller, ControllerConfig
from hstv_hil.control.laws import SteeringLaw
from hstv_hil.model.params import VehicleParams
from hstv_hil.model.plant import InitialState
from hstv_hil.model.state import A, S
from hstv_hil.race.campaign import Campaign
from hstv_hil.race.driver import AutoDriver, AutoDriverConfig
from hstv_hil.race.timing import Footprint, LapResult, LapTimer
from hstv_hil.scenarios.course import Course


def parse_laws(text: str, base: SteeringLaw) -> list[SteeringLaw]:
    """``linear,progressive:centre_to_lock_ratio=3,hard-link`` -> laws: each the controller's
    law (``base``, with its k_max, dead zone ...) renamed, with the parameters given."""
    laws = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, *params = item.split(":")
        table = dataclasses.asdict(base) | {"name": name}
        for param in params:
            key, sep, value = param.partition("=")
            if not sep:
                raise ConfigError(f"--laws {item!r}: parameters are key=value, got {param!r}")
            try:
                table[key] = float(value)
            except ValueError:
                raise ConfigError(f"--laws {item!r}: {key} = {value!r} is not a number") from None
        laws.append(build(SteeringLaw, table, f"--laws {item}"))
    if not laws:
        raise ConfigError("--laws: give at least one law, e.g. linear,progressive,hard-link")
    return laws


def law_label(law: SteeringLaw, base: SteeringLaw) -> str:
    """The law's name, with the parameters that differ from the controller's own law."""
    changed = [
        f"{f.name}={getattr(law, f.name):g}"
        for f in dataclasses.fields(law)
        if f.name != "name" and getattr(law, f.name) != getattr(base, f.name)
    ]
    return ":".join([law.name, *changed])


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
) -> list[LapResult]:
    """Drive laps ``first_lap`` .. ``laps`` (a stint resumed after a crash starts further
    on); each finished (or DNF) lap goes to ``on_lap`` as it ends. The driver's imprecision
    is seeded by ``seed`` and the lap number, so a stint replays exactly."""
    if course.config.gear not in vehicle.gear_names():
        raise ConfigError(f"course {course.name}: gear {course.config.gear!r} not in this vehicle")
    config = dataclasses.replace(controller, law=law)
    loop = ClosedLoop(vehicle, Controller(config, calibration), gyro=gyro)
    auto = AutoDriver(course, driver, course.config.gear)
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
            controls = auto.step(st[S.X], st[S.Y], st[S.THETA], st[S.VX])
            loop.tick(controls)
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


def drive_campaign(
    campaign: Campaign,
    vehicle: VehicleParams,
    controller: ControllerConfig,
    calibration: Calibration,
    course: Course,
    driver: AutoDriverConfig,
    *,
    gyro: bool = True,
    on_lap: Callable[[str, LapResult], None] | None = None,
) -> None:
    """The automatic driver's stints of a campaign, in its order, resuming where a killed
    run stopped; every lap is committed as it ends."""
    campaign.add_driver(driver.name, automatic=True)
    while (todo := campaign.next_stint(driver.name)) is not None:
        letter, first = todo
        stint = campaign.stint_id(driver.name, letter)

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
