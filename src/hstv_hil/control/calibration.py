"""The vehicle data the ECU is calibrated with (``configs/calibration/*.toml``).

The controller owns no plant knowledge beyond these numbers: a real ECU carries its own copy of
the transmission data, and a mismatch with the vehicle is a realistic test case. The shipped
calibration is checked against the shipped vehicle by a test.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from hstv_hil.config import ConfigError, load, spec

SLIP_MAP_MAX_POINTS = 8  # per axis; HSTV_SLIP_MAP_MAX_POINTS in the C core

#: A curvature correction's plausible range: a track slips, it does not multiply the turn
#: by 5 or cut it to a fifth (fitted maps: 1.08 .. 1.36 on the shipped vehicles).
SLIP_CORRECTION_RANGE = (0.2, 5.0)


@dataclass(frozen=True)
class GearSlipMap:
    """One gear's curvature correction c(|v|, |k|): the law commands c x k_req so that
    the actual curvature is k_req (``hstv-hil calibrate --fit-slip`` fits it from steady
    turns). Bilinear between the points; beyond its speeds, read at the nearest speed and the
    curvature of the same lateral acceleration; beyond its curvatures, held (docs/control.md,
    "Beyond the map")."""

    gear: str = spec(doc="a forward gear 1 .. n, or R")
    speed_m_s: tuple[float, ...] = spec("m/s", ge=0, doc="increasing")
    curvature_1_m: tuple[float, ...] = spec("1/m", ge=0, doc="increasing, |k_req|")
    correction: tuple[float, ...] = spec(
        "", ge=SLIP_CORRECTION_RANGE[0], le=SLIP_CORRECTION_RANGE[1], doc="speed-major rows"
    )

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "curvature_1_m"):
            axis = getattr(self, name)
            if not 2 <= len(axis) <= SLIP_MAP_MAX_POINTS:
                raise ConfigError(
                    f"slip_map gear {self.gear}: {name} has {len(axis)} points; "
                    f"2 .. {SLIP_MAP_MAX_POINTS} allowed"
                )
            if any(b <= a for a, b in itertools.pairwise(axis)):
                raise ConfigError(f"slip_map gear {self.gear}: {name} must be increasing")
        n = len(self.speed_m_s) * len(self.curvature_1_m)
        if len(self.correction) != n:
            raise ConfigError(
                f"slip_map gear {self.gear}: correction has {len(self.correction)} values, "
                f"need {len(self.speed_m_s)} x {len(self.curvature_1_m)} = {n}"
            )

    def at(self, speed_m_s: float, curvature_1_m: float) -> float:
        i, fi = _segment(self.speed_m_s, speed_m_s)
        j, fj = _segment(
            self.curvature_1_m, _same_lateral(self.speed_m_s, speed_m_s, curvature_1_m)
        )
        nk, c = len(self.curvature_1_m), self.correction
        lo = c[i * nk + j] + fj * (c[i * nk + j + 1] - c[i * nk + j])
        hi = c[(i + 1) * nk + j] + fj * (c[(i + 1) * nk + j + 1] - c[(i + 1) * nk + j])
        return lo + fi * (hi - lo)


def _same_lateral(speeds: tuple[float, ...], v: float, k: float) -> float:
    """Beyond the map's speeds, the curvature with the same lateral acceleration v^2 k at its
    nearest speed: the slip follows the lateral acceleration, so this continues the map
    where holding its edge would assume the edge's (docs/control.md, "Beyond the map")."""
    edge = min(max(v, speeds[0]), speeds[-1])
    r = v / edge if v != edge and edge > 0.0 else 1.0
    return k * (r * r)  # r * r, as the C core: bit-identical


def _segment(axis: tuple[float, ...], x: float) -> tuple[int, float]:
    """(i, f): x lies a fraction f of the way from axis[i] to axis[i + 1], held at the ends
    (a value that is not a number holds at the first point)."""
    if not x > axis[0]:
        return 0, 0.0
    last = len(axis) - 1
    if x >= axis[last]:
        return last - 1, 1.0
    i = 0
    while x > axis[i + 1]:
        i += 1
    return i, (x - axis[i]) / (axis[i + 1] - axis[i])


@dataclass(frozen=True)
class FitQuality:
    """How well ``hstv-hil calibrate --fit-slip`` met its targets (the controller does not
    read it: it says what the map is worth). ``forced``: written past its tolerance."""

    grid_max_rel_dev: float = spec(
        "", ge=0, default=0.0, doc="max |k_act/k_req - 1| at the map's points"
    )
    between_max_rel_dev: float = spec("", ge=0, default=0.0, doc="the same between them")
    steady_fraction: float = spec("", ge=0, le=1, default=1.0, doc="of the fit's turns")
    lateral_fraction: float = spec(
        "", gt=0, le=1, default=0.6, doc="the envelope fitted: k_req up to this x mu_y g / v^2"
    )
    grid_tolerance: float = spec("", ge=0, default=0.0)
    between_tolerance: float = spec("", ge=0, default=0.0)
    forced: bool = spec(default=False, doc="written with --force although a target was missed")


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
        ge=SLIP_CORRECTION_RANGE[0],
        le=SLIP_CORRECTION_RANGE[1],
        default=1.0,
        doc="without a gyro the actual curvature is modelled as (B/L) k_t / this (1 = Eq. 13; "
        "`hstv-hil calibrate` fits it from steady turns in every gear)",
    )
    vehicle: str = spec(default="", doc="the vehicle this calibration was made for")
    slip_map: tuple[GearSlipMap, ...] = spec(
        default=(),
        doc="per gear (forward and R), the curvature correction over speed x curvature; where "
        "there is one it replaces slip_correction (`hstv-hil calibrate --fit-slip`)",
    )
    fit: FitQuality | None = spec(default=None, doc="the slip map fit's quality (calibrate)")

    def __post_init__(self) -> None:
        if not self.forward_ratios:
            raise ConfigError("forward_ratios = []: need at least one forward gear")
        gears = [m.gear for m in self.slip_map]
        for g in gears:
            if g not in (*self.forward_gears, "R"):
                raise ConfigError(
                    f"slip_map gear {g!r}: not a gear that drives "
                    f"({', '.join(self.forward_gears)}, R)"
                )
        if len(set(gears)) != len(gears):
            raise ConfigError("slip_map: a gear is mapped twice")

    def slip_factor(self, gear: str, speed_m_s: float, curvature_1_m: float) -> float:
        """The slip map's correction in this gear at |speed|, |curvature|; 1 (Eq. 13 alone)
        in a gear it does not map (N, or no map at all)."""
        for m in self.slip_map:
            if m.gear == gear:
                return m.at(abs(speed_m_s), abs(curvature_1_m))
        return 1.0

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
