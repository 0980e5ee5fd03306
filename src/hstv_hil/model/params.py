"""Vehicle parameters: frozen dataclasses in SI units, loaded from ``configs/vehicle/*.toml``.

Field names carry their unit. ``to_kernel`` flattens them into the ``KernelParams`` NamedTuple
the numba kernels take, doing every unit conversion once, outside the 10 ms loop.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError, load, spec

GRAVITY_M_S2 = 9.80665
RPM = 2.0 * math.pi / 60.0  # rad/s per rpm
CM3_PER_REV = 1e-6 / (2.0 * math.pi)  # m^3/rad per cm^3/rev
LPM_PER_MPA = 1e-3 / 60.0 / 1e6  # (m^3/s)/Pa per (L/min)/MPa
AUTO_GEAR_MIN_ENGINE_FRACTION = 0.6
MAX_FORWARD_GEARS = 7  # the DBC's SIM_DriverInput.Gear carries -1 (R) .. 7


@dataclass(frozen=True)
class Body:
    mass_kg: float = spec("kg", gt=0)
    yaw_inertia_kg_m2: float = spec("kg m^2", gt=0)
    track_gauge_m: float = spec("m", gt=0, doc="B: distance between the track centre lines")
    track_base_m: float = spec("m", gt=0, doc="L: first to last road wheel")
    road_wheels_per_side: int = spec("", ge=2, le=12)
    track_width_m: float = spec("m", gt=0)
    cg_height_m: float = spec("m", ge=0)
    drag_area_m2: float = spec("m^2", ge=0, doc="C_d * A")
    air_density_kg_m3: float = spec("kg/m^3", gt=0)
    hull_length_m: float = spec("m", gt=0, doc="overall length (drawing, cones hit)")

    def __post_init__(self) -> None:
        if self.track_width_m >= self.track_gauge_m:
            raise ConfigError(
                f"track_width_m = {self.track_width_m}: must be < track_gauge_m "
                f"({self.track_gauge_m})"
            )
        if self.hull_length_m < self.track_base_m:
            raise ConfigError(
                f"hull_length_m = {self.hull_length_m}: must be >= track_base_m "
                f"({self.track_base_m})"
            )

    @property
    def overall_width_m(self) -> float:
        """Width over the tracks' outer edges."""
        return self.track_gauge_m + self.track_width_m


@dataclass(frozen=True)
class RunningGear:
    drive_wheel_radius_m: float = spec("m", gt=0)
    drive_side_inertia_kg_m2: float = spec("kg m^2", gt=0, doc="sprocket + track, per side")
    rolling_resistance: float = spec("", ge=0, lt=1)
    active_section_length_m: float = spec("m", gt=0, doc="track length under one road wheel")
    service_brake_torque_nm: float = spec("N m", ge=0, doc="per drive wheel, at full pedal")


@dataclass(frozen=True)
class Soil:
    mu_x_max: float = spec("", gt=0, le=2)
    mu_y_max: float = spec("", gt=0, le=2)
    slip_constant_s0: float = spec("", gt=0, lt=1)


@dataclass(frozen=True)
class Engine:
    torque_curve_rpm: tuple[float, ...] = spec("rpm", ge=0)
    torque_curve_nm: tuple[float, ...] = spec("N m", ge=0, doc="full-load (brake) torque")
    idle_rpm: float = spec("rpm", gt=0)
    rated_rpm: float = spec("rpm", gt=0)
    governor_droop_rpm: float = spec("rpm", gt=0)
    friction_torque_nm: float = spec("N m", ge=0, doc="motoring friction at 0 rpm")
    friction_torque_per_krpm_nm: float = spec("N m", ge=0, doc="motoring friction slope")
    inertia_kg_m2: float = spec("kg m^2", gt=0, doc="crankshaft, flywheel, pump drive")
    stall_rpm: float = spec("rpm", gt=0, doc="below this the engine dies (until restarted)")
    starter_torque_nm: float = spec("N m", gt=0, doc="starter motor while cranking")

    def __post_init__(self) -> None:
        rpm, nm = self.torque_curve_rpm, self.torque_curve_nm
        if len(rpm) != len(nm) or len(rpm) < 2:
            raise ConfigError(
                f"torque_curve_rpm / torque_curve_nm: need equal lengths >= 2, got "
                f"{len(rpm)} and {len(nm)}"
            )
        if any(b <= a for a, b in itertools.pairwise(rpm)):
            raise ConfigError(f"torque_curve_rpm = {list(rpm)}: must be strictly increasing")
        if self.stall_rpm >= self.idle_rpm:
            raise ConfigError(f"stall_rpm = {self.stall_rpm}: must be < idle_rpm ({self.idle_rpm})")
        if not rpm[0] <= self.idle_rpm < self.rated_rpm <= rpm[-1]:
            raise ConfigError(
                f"idle_rpm = {self.idle_rpm}, rated_rpm = {self.rated_rpm}: need "
                f"{rpm[0]} <= idle_rpm < rated_rpm <= {rpm[-1]} (the torque curve's range)"
            )


@dataclass(frozen=True)
class Transmission:
    planetary_k: float = spec("", gt=1, doc="k_SPS: ring / sun tooth ratio")
    final_drive_ratio: float = spec("", gt=0)
    forward_ratios: tuple[float, ...] = spec("", gt=0, doc="gears 1..n, strictly decreasing")
    reverse_ratio: float = spec("", lt=0)
    gearbox_efficiency: float = spec("", gt=0, le=1)
    final_drive_efficiency: float = spec("", gt=0, le=1, doc="final drive and planetary")
    carrier_inertia_kg_m2: float = spec("kg m^2", gt=0)
    clutch_capacity_nm: float = spec("N m", gt=0)
    clutch_engage_start_rpm: float = spec("rpm", gt=0)
    clutch_engage_full_rpm: float = spec("rpm", gt=0)
    gearbox_brake_torque_nm: float = spec("N m", gt=0)

    def __post_init__(self) -> None:
        r = self.forward_ratios
        if not 1 <= len(r) <= MAX_FORWARD_GEARS:
            raise ConfigError(
                f"forward_ratios: {len(r)} gears; 1 to {MAX_FORWARD_GEARS} (the CAN Gear signal's "
                "range)"
            )
        if any(b >= a for a, b in itertools.pairwise(r)):
            raise ConfigError(
                f"forward_ratios = {list(r)}: must be strictly decreasing (gear 1 lowest)"
            )
        if self.clutch_engage_full_rpm <= self.clutch_engage_start_rpm:
            raise ConfigError(
                f"clutch_engage_full_rpm = {self.clutch_engage_full_rpm}: must be > "
                f"clutch_engage_start_rpm ({self.clutch_engage_start_rpm})"
            )


@dataclass(frozen=True)
class Hydrostatics:
    pump_displacement_cm3: float = spec("cm^3/rev", gt=0)
    motor_displacement_cm3: float = spec("cm^3/rev", gt=0)
    pto_ratio: float = spec("", gt=0, doc="i_PTO = engine speed / pump speed")
    add_ratio: float = spec("", gt=0, doc="i_add = motor speed / sun-wheel speed")
    pump_volumetric_loss: float = spec("", ge=0, lt=0.5)
    motor_volumetric_loss: float = spec("", ge=0, lt=0.5)
    pump_mechanical_loss: float = spec("", ge=0, lt=0.5)
    motor_mechanical_loss: float = spec("", ge=0, lt=0.5)
    bulk_modulus_pa: float = spec("Pa", gt=0)
    line_volume_m3: float = spec("m^3", gt=0)
    charge_pressure_pa: float = spec("Pa", gt=0)
    relief_pressure_pa: float = spec("Pa", gt=0)
    motor_inertia_kg_m2: float = spec("kg m^2", gt=0)
    laminar_leakage_lpm_per_mpa: float = spec("L/min/MPa", ge=0)
    case_leakage_lpm_per_mpa: float = spec("L/min/MPa", ge=0, doc="each line to the case")
    valve_gain_lpm_per_mpa: float = spec("L/min/MPa", gt=0, doc="make-up check valves")
    relief_override_pa: float = spec(
        "Pa", gt=0, doc="relief valve: pressure above relief_pressure_pa at full pump flow"
    )
    add_gear_efficiency: float = spec(
        "", gt=0, le=1, doc="eta_add: motor -> sun wheels gear train (i_add)"
    )

    def __post_init__(self) -> None:
        if self.relief_pressure_pa <= self.charge_pressure_pa:
            raise ConfigError(
                f"relief_pressure_pa = {self.relief_pressure_pa:g}: must be > "
                f"charge_pressure_pa ({self.charge_pressure_pa:g})"
            )


@dataclass(frozen=True)
class Actuator:
    rate_limit_per_s: float = spec("1/s", gt=0)
    lag_s: float = spec("s", gt=0)


@dataclass(frozen=True)
class Smoothing:
    """Regularisation of sign() and 0/0 at standstill (see docs/model.md)."""

    speed_m_s: float = spec("m/s", gt=0)
    shaft_speed_rad_s: float = spec("rad/s", gt=0)
    clutch_slip_rad_s: float = spec("rad/s", gt=0)
    yaw_rate_rad_s: float = spec("rad/s", gt=0)
    pressure_pa: float = spec("Pa", gt=0)


@dataclass(frozen=True)
class VehicleParams:
    name: str = spec()
    body: Body = spec()
    running_gear: RunningGear = spec()
    soil: Soil = spec()
    engine: Engine = spec()
    transmission: Transmission = spec()
    hydrostatics: Hydrostatics = spec()
    actuator: Actuator = spec()
    smoothing: Smoothing = spec()
    calibration: str = spec(
        default="",
        doc="the ECU calibration made for it (configs/calibration/<name>.toml or a path); "
        '"derived": from this file alone (Eq. 13); empty: one fitted on first use',
    )

    def __post_init__(self) -> None:
        if self.transmission.clutch_engage_full_rpm >= self.engine.rated_rpm:
            raise ConfigError(
                f"transmission.clutch_engage_full_rpm = "
                f"{self.transmission.clutch_engage_full_rpm}: must be < engine.rated_rpm "
                f"({self.engine.rated_rpm})"
            )

    def gear_ratio(self, gear: str) -> float:
        """Gearbox ratio for a gear name: 'R', 'N' (0.0) or '1'..'n'."""
        if gear == "N":
            return 0.0
        if gear == "R":
            return self.transmission.reverse_ratio
        names = self.gear_names()
        if gear not in names:
            raise ConfigError(f"gear {gear!r}: unknown; allowed: {', '.join(names)}")
        return self.transmission.forward_ratios[int(gear) - 1]

    def gear_names(self) -> tuple[str, ...]:
        return ("R", "N", *(str(i + 1) for i in range(len(self.transmission.forward_ratios))))

    @property
    def forward_gears(self) -> tuple[str, ...]:
        return self.gear_names()[2:]

    def engine_speed_at(self, speed_m_s: float, gear: str) -> float:
        """Engine speed (rad/s) with the clutch closed and the tracks rolling without slip."""
        tr = self.transmission
        carrier = (
            speed_m_s
            * tr.planetary_k
            * tr.final_drive_ratio
            / ((tr.planetary_k + 1.0) * self.running_gear.drive_wheel_radius_m)
        )
        return abs(self.gear_ratio(gear) * carrier)

    def gear_for_speed(self, speed_m_s: float) -> str:
        """The gear a driver picks for a speed ('auto' in scenarios): reverse backwards, else
        the highest forward gear that keeps the engine at >= 60 % of rated speed."""
        if speed_m_s < 0.0:
            return "R"
        floor = AUTO_GEAR_MIN_ENGINE_FRACTION * self.engine.rated_rpm * RPM
        ok = [g for g in self.forward_gears if self.engine_speed_at(speed_m_s, g) >= floor]
        return ok[-1] if ok else "1"


def load_vehicle(
    name_or_path: str = "hstv-18t", overrides: Mapping[str, Any] | None = None
) -> VehicleParams:
    """A shipped vehicle by name or a path; ``overrides``: fields set by dotted name."""
    return load(VehicleParams, "vehicle", name_or_path, overrides)


class KernelParams(NamedTuple):
    """Flat SI parameters for the numba kernels (see _kernels.py for their use)."""

    wheel_x: npt.NDArray[np.float64]  # road wheel x positions, front to rear, one side
    eng_w: npt.NDArray[np.float64]  # torque curve abscissa, rad/s
    eng_t: npt.NDArray[np.float64]  # full-load torque, N m
    m: float
    jz: float
    half_gauge: float
    h_cg: float
    drag_coef: float  # 0.5 * rho * CdA
    r_dw: float
    j_dw: float
    f_roll: float
    sqrt_s_act: float
    track_width: float
    brake_torque: float
    mu_x: float
    mu_y: float
    s0: float
    w_idle: float
    w_gov_span: float  # governor set speed span above idle at full pedal
    w_droop: float
    fric0: float
    fric1: float  # N m per rad/s
    j_e: float
    k_sps: float
    i_fd: float
    dw_per_car: float  # drive-wheel speed per carrier speed, (k + 1) / (k i_FD)
    dw_per_motor: float  # drive-wheel speed difference / 2 per motor speed, 1 / (k i_add i_FD)
    eta_gb: float
    eta_fd: float
    j_c: float
    clutch_cap: float
    w_clutch0: float
    w_clutch1: float
    gb_brake_torque: float
    d_p: float  # m^3/rad
    d_m: float
    i_pto: float
    i_add: float
    nv_p: float
    nv_m: float
    nm_p: float
    nm_m: float
    e_over_v: float  # bulk modulus / line volume
    line_capacitance: float  # V / E
    p_charge: float
    p_relief: float
    j_m: float
    c_leak: float  # laminar leakage (m^3/s)/Pa
    c_case: float  # case-drain leakage of each line (m^3/s)/Pa
    k_valve: float  # valve gain (m^3/s)/Pa
    act_rate: float
    act_tau: float
    eps_v: float
    eps_w: float
    eps_clutch: float
    eps_wz: float
    eps_p: float
    k_relief: float  # relief valve gain (m^3/s)/Pa: full pump flow / override
    eta_add: float
    w_stall: float
    starter_torque: float
    c_hold: float  # N m s: a stalled engine's crank held (compression), 0.02 ms time constant
    w_full_pump: float  # rad/s: pump speed at rated engine speed


def to_kernel(p: VehicleParams) -> KernelParams:
    b, rg, so, en, tr, hy = (
        p.body,
        p.running_gear,
        p.soil,
        p.engine,
        p.transmission,
        p.hydrostatics,
    )
    n = b.road_wheels_per_side
    wheel_x = np.linspace(b.track_base_m / 2, -b.track_base_m / 2, n)
    w_rated = en.rated_rpm * RPM
    w_droop = en.governor_droop_rpm * RPM
    return KernelParams(
        m=b.mass_kg,
        jz=b.yaw_inertia_kg_m2,
        half_gauge=b.track_gauge_m / 2,
        wheel_x=wheel_x,
        h_cg=b.cg_height_m,
        drag_coef=0.5 * b.air_density_kg_m3 * b.drag_area_m2,
        r_dw=rg.drive_wheel_radius_m,
        j_dw=rg.drive_side_inertia_kg_m2,
        f_roll=rg.rolling_resistance,
        sqrt_s_act=math.sqrt(rg.active_section_length_m * b.track_width_m),
        track_width=b.track_width_m,
        brake_torque=rg.service_brake_torque_nm,
        mu_x=so.mu_x_max,
        mu_y=so.mu_y_max,
        s0=so.slip_constant_s0,
        eng_w=np.array(en.torque_curve_rpm) * RPM,
        eng_t=np.array(en.torque_curve_nm, dtype=np.float64),
        w_idle=en.idle_rpm * RPM,
        w_gov_span=w_rated + w_droop - en.idle_rpm * RPM,
        w_droop=w_droop,
        fric0=en.friction_torque_nm,
        fric1=en.friction_torque_per_krpm_nm / (1000 * RPM),
        j_e=en.inertia_kg_m2,
        k_sps=tr.planetary_k,
        i_fd=tr.final_drive_ratio,
        dw_per_car=(tr.planetary_k + 1.0) / (tr.planetary_k * tr.final_drive_ratio),
        dw_per_motor=1.0 / (tr.planetary_k * p.hydrostatics.add_ratio * tr.final_drive_ratio),
        eta_gb=tr.gearbox_efficiency,
        eta_fd=tr.final_drive_efficiency,
        j_c=tr.carrier_inertia_kg_m2,
        clutch_cap=tr.clutch_capacity_nm,
        w_clutch0=tr.clutch_engage_start_rpm * RPM,
        w_clutch1=tr.clutch_engage_full_rpm * RPM,
        gb_brake_torque=tr.gearbox_brake_torque_nm,
        d_p=hy.pump_displacement_cm3 * CM3_PER_REV,
        d_m=hy.motor_displacement_cm3 * CM3_PER_REV,
        i_pto=hy.pto_ratio,
        i_add=hy.add_ratio,
        nv_p=hy.pump_volumetric_loss,
        nv_m=hy.motor_volumetric_loss,
        nm_p=hy.pump_mechanical_loss,
        nm_m=hy.motor_mechanical_loss,
        e_over_v=hy.bulk_modulus_pa / hy.line_volume_m3,
        line_capacitance=hy.line_volume_m3 / hy.bulk_modulus_pa,
        p_charge=hy.charge_pressure_pa,
        p_relief=hy.relief_pressure_pa,
        j_m=hy.motor_inertia_kg_m2,
        c_leak=hy.laminar_leakage_lpm_per_mpa * LPM_PER_MPA,
        c_case=hy.case_leakage_lpm_per_mpa * LPM_PER_MPA,
        k_valve=hy.valve_gain_lpm_per_mpa * LPM_PER_MPA,
        act_rate=p.actuator.rate_limit_per_s,
        act_tau=p.actuator.lag_s,
        eps_v=p.smoothing.speed_m_s,
        eps_w=p.smoothing.shaft_speed_rad_s,
        eps_clutch=p.smoothing.clutch_slip_rad_s,
        eps_wz=p.smoothing.yaw_rate_rad_s,
        eps_p=p.smoothing.pressure_pa,
        k_relief=hy.pump_displacement_cm3
        * CM3_PER_REV
        * w_rated
        / hy.pto_ratio
        / hy.relief_override_pa,
        eta_add=hy.add_gear_efficiency,
        w_stall=en.stall_rpm * RPM,
        starter_torque=en.starter_torque_nm,
        c_hold=en.inertia_kg_m2 / 2e-5,
        w_full_pump=w_rated / hy.pto_ratio,
    )


N_ARRAY_FIELDS = 3  # wheel_x, eng_w, eng_t lead KernelParams; every other field is a float


def pack(kp: KernelParams) -> npt.NDArray[np.float64]:
    """KernelParams as one float64 array: [n_wheels, n_curve, wheel_x, eng_w, eng_t, scalars].

    One array crosses into numba far faster than a NamedTuple (unboxing ~0.1 us, not ~5 us);
    ``_kernels.unpack`` rebuilds the NamedTuple inside compiled code.
    """
    scalars = [float(v) for v in kp[N_ARRAY_FIELDS:]]
    return np.concatenate(
        (
            [kp.wheel_x.shape[0], kp.eng_w.shape[0]],
            kp.wheel_x,
            kp.eng_w,
            kp.eng_t,
            scalars,
        )
    ).astype(np.float64)
