"""The vehicle data the ECU is calibrated with (``configs/calibration/*.toml``).

The controller owns no plant knowledge beyond these numbers: a real ECU carries its own copy of
the transmission data, and a mismatch with the vehicle is a realistic test case. The shipped
calibration is checked against the shipped vehicle by a test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hstv_hil.config import ConfigError, load, spec


@dataclass(frozen=True)
class Calibration:
    track_gauge_m: float = spec("m", gt=0, doc="B")
    track_base_m: float = spec("m", gt=0, doc="L: first to last road wheel")
    drive_wheel_radius_m: float = spec("m", gt=0)
    planetary_k: float = spec("", gt=1, doc="k_SPS")
    final_drive_ratio: float = spec("", gt=0, doc="i_FD")
    forward_ratios: tuple[float, ...] = spec("", gt=0, doc="i_GB of gears 1..n")
    reverse_ratio: float = spec("", lt=0, doc="i_GB of R (negative: the carrier turns back)")
    pto_ratio: float = spec("", gt=0, doc="i_PTO: engine speed / pump speed")
    add_ratio: float = spec("", gt=0, doc="i_add: motor speed / sun-wheel speed")
    pump_displacement_cm3: float = spec("cm^3/rev", gt=0, doc="q_p max")
    motor_displacement_cm3: float = spec("cm^3/rev", gt=0, doc="q_M")
    pump_volumetric_efficiency: float = spec("", gt=0, le=1, doc="eta_vol p")
    motor_volumetric_efficiency: float = spec("", gt=0, le=1, doc="eta_vol m")
    slip_correction: float = spec(
        "",
        gt=0,
        default=1.0,
        doc="without a gyro the actual curvature is modelled as (B/L) k_t / this (1 = Eq. 13; "
        "`hstv-hil calibrate` fits it from steady turns in every gear)",
    )
    vehicle: str = spec(default="", doc="the vehicle this calibration was made for")

    def __post_init__(self) -> None:
        if not self.forward_ratios:
            raise ConfigError("forward_ratios = []: need at least one forward gear")

    @property
    def forward_gears(self) -> tuple[str, ...]:
        return tuple(str(i + 1) for i in range(len(self.forward_ratios)))

    @property
    def gear_ratios(self) -> dict[str, float]:
        """i_GB per gear name ('R', 'N' = 0, '1'..'n')."""
        ratios = {"R": self.reverse_ratio, "N": 0.0}
        ratios.update({str(i + 1): r for i, r in enumerate(self.forward_ratios)})
        return ratios

    @property
    def slip_ratio(self) -> float:
        """L/B of Eq. 13: how much the theoretical curvature exceeds the actual one."""
        return self.track_base_m / self.track_gauge_m

    @property
    def wheel_speed_sum_per_carrier(self) -> float:
        """(w_dw1 + w_dw2) / w_carrier = 2 (k+1) / (k i_FD) (Eq. 8)."""
        k = self.planetary_k
        return 2.0 * (k + 1.0) / (k * self.final_drive_ratio)

    @property
    def wheel_speed_difference_per_motor(self) -> float:
        """(w_dw2 - w_dw1) / w_motor = 2 / (k i_add i_FD) (Eq. 8)."""
        return 2.0 / (self.planetary_k * self.add_ratio * self.final_drive_ratio)

    def speed_difference_per_h(self, engine_rad_s: float) -> float:
        """d(w_dw2 - w_dw1)/dh at this engine speed (Eq. 3 into Eq. 8): the loop's gain."""
        eta = self.pump_volumetric_efficiency * self.motor_volumetric_efficiency
        motor_per_h = eta * self.pump_displacement_cm3 / self.motor_displacement_cm3
        return self.wheel_speed_difference_per_motor * motor_per_h * engine_rad_s / self.pto_ratio

    def max_curvature_theoretical(self, gear: str) -> float:
        """Largest theoretical curvature (Eq. 4 at |h| = 1) in a gear; inf in neutral."""
        i_gb = abs(self.gear_ratios[gear])
        if i_gb == 0.0:
            return math.inf
        eta = self.pump_volumetric_efficiency * self.motor_volumetric_efficiency
        q = self.pump_displacement_cm3 / self.motor_displacement_cm3
        radius = ((1.0 + self.planetary_k) * self.pto_ratio * self.add_ratio / (i_gb * eta * q)) * (
            self.track_gauge_m / 2.0
        )
        return 1.0 / radius


def load_calibration(name_or_path: str) -> Calibration:
    return load(Calibration, "calibration", name_or_path)
