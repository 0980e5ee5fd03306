"""Generated inputs: random vehicles from a documented parameter box and random drives.

One module for ``verify stage1 --random``, the hypothesis tests and sweeps alike. Every draw
is a function of its seed alone (numpy's PCG64), so a failing case is reproduced from its
seed, and every draw can be written out as a vehicle TOML and a scenario TOML that
``--vehicle`` / ``--scenario`` load (``write_case``).

The vehicle box (``VEHICLE_BOX``, docs/model.md "Generated inputs"): mass 10-60 t, L/B
1.2-1.8, 4-8 road wheels a side, 3-7 forward gears, relief 30-50 MPa, soil from soft
(mu 0.5 / 0.4, S0 0.15) to dense (mu 0.9 / 0.8, S0 0.06). Everything else is scaled from
the shipped 18 t vehicle so that the draw is a plausible vehicle, not an arbitrary one:
gauge and track from the mass, yaw inertia as the shipped vehicles' ratio to
m (L^2 + B^2) / 12, engine power 15-25 kW/t, clutch 2.5x the peak torque, brakes ~0.6 g,
gears spread from ~10 km/h to 60-75 km/h at rated speed, the HSSM sized with the mass.

A drive is a closed-loop scenario (the steering wheel, the controller in the loop) made
of segments, each one thing a driver does: pedal steps and ramps, the wheel stepped or
ramped, a gear change up or down, a clutch dump (N at full pedal, then a gear), braking to
rest in gear with the wheel turned, reversing, and a pivot turn (N, the turn-in-place
button, the wheel turned).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from hstv_hil.config import build, read_toml, resolve
from hstv_hil.model.params import GRAVITY_M_S2, VehicleParams
from hstv_hil.scenarios.timetable import Channel, Channels, GearChannel, Initial, Scenario

#: The documented box of random vehicles: (low, high) of each drawn quantity.
VEHICLE_BOX: dict[str, tuple[float, float]] = {
    "mass_t": (10.0, 60.0),
    "length_to_gauge": (1.2, 1.8),
    "road_wheels_per_side": (4, 8),
    "forward_gears": (3, 7),
    "relief_mpa": (30.0, 50.0),
    "soil_firmness": (0.0, 1.0),  # 0 soft (mu 0.5 / 0.4, S0 0.15) .. 1 dense (0.9 / 0.8, 0.06)
    "power_kw_per_t": (15.0, 25.0),
    "top_speed_kmh": (60.0, 75.0),
}
BASE_VEHICLE = "hstv-18t"
#: Drives: segment lengths (s) and the share of each kind of segment.
SEGMENT_S = (1.0, 3.0)
SEGMENT_KINDS = (
    "pedal",
    "steer",
    "shift",
    "clutch_dump",
    "brake_to_rest",
    "reverse",
    "pivot",
)


def _lerp(box: tuple[float, float], f: float) -> float:
    return box[0] + f * (box[1] - box[0])


def random_vehicle_name(seed: int) -> str:
    return f"random-{seed}"


def random_vehicle(seed: int) -> VehicleParams:
    """A vehicle drawn from VEHICLE_BOX (named ``random-<seed>``, its own calibration derived
    from its file: ``calibration = "derived"``)."""
    rng = np.random.default_rng([seed, 1])
    data = read_toml(resolve("vehicle", BASE_VEHICLE))
    b, rg, so, en, tr, hy = (
        data[k] for k in ("body", "running_gear", "soil", "engine", "transmission", "hydrostatics")
    )
    mass = _lerp(VEHICLE_BOX["mass_t"], rng.random()) * 1000.0
    scale = mass / b["mass_kg"]
    gauge = b["track_gauge_m"] * scale ** (1.0 / 6.0)  # 2.3 m at 10 t .. 3.4 m at 60 t
    base = gauge * _lerp(VEHICLE_BOX["length_to_gauge"], rng.random())
    lo, hi = VEHICLE_BOX["road_wheels_per_side"]
    wheels = int(rng.integers(int(lo), int(hi) + 1))
    b.update(
        mass_kg=mass,
        yaw_inertia_kg_m2=2.07 * mass * (base**2 + gauge**2) / 12.0,
        track_gauge_m=gauge,
        track_base_m=base,
        road_wheels_per_side=wheels,
        track_width_m=b["track_width_m"] * scale ** (1.0 / 3.0),
        cg_height_m=b["cg_height_m"] * scale ** (1.0 / 6.0),
        drag_area_m2=b["drag_area_m2"] * scale ** (1.0 / 3.0),
        hull_length_m=base + 2.2,
    )
    radius = rg["drive_wheel_radius_m"] * scale ** (1.0 / 6.0)
    rg.update(
        drive_wheel_radius_m=radius,
        drive_side_inertia_kg_m2=rg["drive_side_inertia_kg_m2"] * scale,
        active_section_length_m=base / (wheels - 1) * 0.4,
        service_brake_torque_nm=0.6 * mass * GRAVITY_M_S2 * radius / 2.0,
    )
    firm = rng.random()
    so.update(
        mu_x_max=0.5 + 0.4 * firm,
        mu_y_max=0.4 + 0.4 * firm,
        slip_constant_s0=0.15 - 0.09 * firm,
    )
    power_w = _lerp(VEHICLE_BOX["power_kw_per_t"], rng.random()) * mass
    torque = power_w / (en["rated_rpm"] * 2.0 * math.pi / 60.0)  # at rated speed
    shape = np.array(en["torque_curve_nm"]) / en["torque_curve_nm"][5]  # 1 at rated (2600)
    en.update(
        torque_curve_nm=[float(t) for t in shape * torque],
        inertia_kg_m2=en["inertia_kg_m2"] * power_w / 368e3,
        friction_torque_nm=en["friction_torque_nm"] * power_w / 368e3,
        starter_torque_nm=en["starter_torque_nm"] * power_w / 368e3,
    )
    lo, hi = VEHICLE_BOX["forward_gears"]
    n_gears = int(rng.integers(int(lo), int(hi) + 1))
    top = _lerp(VEHICLE_BOX["top_speed_kmh"], rng.random()) / 3.6
    carrier_per_speed = (
        tr["planetary_k"] * tr["final_drive_ratio"] / ((tr["planetary_k"] + 1.0) * radius)
    )
    w_rated = en["rated_rpm"] * 2.0 * math.pi / 60.0
    top_ratio = w_rated / (top * carrier_per_speed)
    first_ratio = w_rated / (10.0 / 3.6 * carrier_per_speed)
    ratios = np.geomspace(first_ratio, top_ratio, n_gears)
    tr.update(
        forward_ratios=[float(r) for r in ratios],
        reverse_ratio=-float(ratios[0]),
        carrier_inertia_kg_m2=tr["carrier_inertia_kg_m2"] * scale,
        clutch_capacity_nm=2.5 * float(max(shape)) * torque,
        gearbox_brake_torque_nm=tr["gearbox_brake_torque_nm"] * scale,
    )
    relief = _lerp(VEHICLE_BOX["relief_mpa"], rng.random()) * 1e6
    hssm = scale * 42e6 / relief  # the same steering torque at relief, whatever the setting
    hy.update(
        pump_displacement_cm3=hy["pump_displacement_cm3"] * hssm,
        motor_displacement_cm3=hy["motor_displacement_cm3"] * hssm,
        relief_pressure_pa=relief,
        relief_override_pa=relief / 21.0,
        motor_inertia_kg_m2=hy["motor_inertia_kg_m2"] * hssm,
        line_volume_m3=hy["line_volume_m3"] * hssm,
    )
    data["name"] = random_vehicle_name(seed)
    data["calibration"] = "derived"  # its own, from its file: on purpose (closedloop.DERIVED)
    return build(VehicleParams, data, f"random vehicle {seed}")


@dataclass
class _Track:
    """Breakpoints of one channel as a drive is composed (a step: two points at one time)."""

    t: list[float]
    v: list[float]

    def to(self, t: float, value: float, step: bool) -> None:
        if step:
            self.t.append(t)
            self.v.append(self.v[-1])
        self.t.append(t)
        self.v.append(value)

    def channel(self) -> Channel:
        return Channel(t_s=tuple(self.t), value=tuple(self.v))


def random_drive(seed: int, vehicle: VehicleParams, duration_s: float = 15.0) -> Scenario:
    """A closed-loop drive of segments (module docstring) for this vehicle's gears."""
    rng = np.random.default_rng([seed, 2])
    gears = vehicle.forward_gears
    gear = str(rng.choice(gears[: max(1, len(gears) // 2)]))
    speed = float(vehicle.engine_speed_at(1.0, gear))  # rad/s per m/s in this gear
    start_kmh = float(
        rng.uniform(0.3, 0.8) * vehicle.engine.rated_rpm * 2 * math.pi / 60 / speed * 3.6
    )
    pedal = _Track([0.0], [float(rng.uniform(0.3, 0.8))])
    brake = _Track([0.0], [0.0])
    wheel = _Track([0.0], [0.0])
    button = _Track([0.0], [0.0])
    gear_t, gear_v = [0.0], [gear]
    t = 0.5
    while t < duration_s - 0.5:
        seg = float(rng.uniform(*SEGMENT_S))
        end = min(t + seg, duration_s)
        kind = str(rng.choice(SEGMENT_KINDS))
        step = bool(rng.random() < 0.5)
        angle = float(rng.uniform(-120.0, 120.0))
        if kind == "pedal":
            pedal.to(t, float(rng.uniform(0.0, 1.0)), step)
        elif kind == "steer":
            wheel.to(t, angle, step)
        elif kind == "shift":
            i = gears.index(gear) if gear in gears else 0
            gear = gears[int(np.clip(i + rng.choice((-1, 1)), 0, len(gears) - 1))]
            gear_t.append(t)
            gear_v.append(gear)
        elif kind == "clutch_dump":
            gear_t.append(t)
            gear_v.append("N")
            pedal.to(t, 1.0, True)
            gear = str(rng.choice(gears[:2]))
            gear_t.append(min(t + 0.5 * seg, end))
            gear_v.append(gear)
        elif kind == "brake_to_rest":
            pedal.to(t, 0.0, True)
            wheel.to(t, angle, step)
            brake.to(t, 1.0, step)
            brake.to(end, 0.0, True)
        elif kind in ("reverse", "pivot"):
            pedal.to(t, 0.0, True)
            brake.to(t, 1.0, True)
            mid = min(t + 0.5 * seg, end)
            brake.to(mid, 0.0, True)
            gear_t.append(mid)
            gear_v.append("R" if kind == "reverse" else "N")
            gear = "R" if kind == "reverse" else "N"
            wheel.to(mid, angle, step)
            if kind == "pivot":
                button.to(mid, 1.0, True)
                button.to(end, 0.0, True)
                pedal.to(mid, float(rng.uniform(0.2, 0.6)), True)
            else:
                pedal.to(mid, float(rng.uniform(0.2, 0.6)), step)
            if end < duration_s - 0.5:  # back into a forward gear for what follows
                gear = gears[0]
                gear_t.append(end)
                gear_v.append(gear)
                button.to(end, 0.0, True)
        t = end
    return Scenario(
        name=f"random-drive-{seed}",
        duration_s=duration_s,
        description=f"random drive {seed} on {vehicle.name} (hstv_hil.verify.generate)",
        initial=Initial(speed_kmh=min(start_kmh, 60.0), gear=gear_v[0]),
        channels=Channels(
            accelerator=pedal.channel(),
            brake=brake.channel(),
            steering_deg=wheel.channel(),
            turn_in_place=button.channel(),
            gear=GearChannel(t_s=tuple(gear_t), value=tuple(gear_v)),
        ),
    )


def _plain(value: Any) -> Any:
    """A dataclass tree as TOML-ready tables (tuples as lists, None left out)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: _plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if getattr(value, f.name) is not None
        }
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


def write_case(directory: Path, vehicle: VehicleParams, scenario: Scenario) -> tuple[Path, Path]:
    """The vehicle and the scenario as TOML files that ``--vehicle`` / ``--scenario`` load."""
    directory.mkdir(parents=True, exist_ok=True)
    v_path = directory / f"{vehicle.name}.toml"
    s_path = directory / f"{scenario.name}.toml"
    header = "# written by hstv-hil verify stage1 --random: a generated case that failed\n"
    v_path.write_text(header + tomli_w.dumps(_plain(vehicle)))
    s_path.write_text(header + tomli_w.dumps(_plain(scenario)))
    return v_path, s_path
