"""Where a vehicle can drive a steady turn, gear by gear: the slip map's fit
(``calibrate --fit-slip``) and ``verify curvature`` share it (docs/control.md, "The fit's
envelope").

Per gear that drives (every forward gear and R):

- speeds: from the launch clutch engaged (half way through its engagement band,
  CLUTCH_FRACTION) to the governed speed at full load (``rated_rpm``), SPEED_POINTS speeds
  evenly in speed squared;
- the curvature a speed allows: ``k_limit(v) = min(HSSM_RESERVE x HSSM reach / (L/B),
  LATERAL_FRACTION x mu_y g / v^2, the law's k_max)``: the HSSM's reach at |h| = 1 (Eq. 4 with
  Eq. 13's L/B) with a reserve for the PI and transients, the soil's side friction with a
  margin (at mu_y g the tracks slide sideways: no steady turn), and what the driver can ask;
- the curvature axis: SMALL_FRACTIONS x the top speed's limit (as many as fit in the C
  core's SLIP_MAP_MAX_POINTS), then every speed's limit, so
  that the boundary of what each speed allows lies on the grid; a point (v, k) is in the
  envelope when k <= k_limit(v); a table cell beyond the boundary whose value shapes the map
  inside it (``GearEnvelope.edges``) is fitted from a point on the boundary.

Beyond the box (docs/control.md, "Beyond the map"): past its speeds the map is read at the
nearest speed and the same lateral acceleration, past its curvatures held; a speed 10 % below
the lowest and one just above the governed speed are checked by ``verify curvature`` (region
"beyond_speed").
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from hstv_hil.control.calibration import SLIP_MAP_MAX_POINTS, Calibration
from hstv_hil.model.params import GRAVITY_M_S2, RPM, VehicleParams

LATERAL_FRACTION = 0.6  # of mu_y g: where the turn is still steerable (docs/control.md)
HSSM_RESERVE = 0.6  # of the HSSM's reach: 40 % left for the PI and the transients
SPEED_POINTS = 6
#: the map's lowest speed: this far into the launch clutch's engagement band (from
#: clutch_engage_start_rpm to clutch_engage_full_rpm); nearer the band's start the clutch
#: sticks and slips by turns and the same turn does not give the same curvature twice
CLUTCH_FRACTION = 0.5
#: the map's smallest curvatures, as fractions of the smallest speed limit: as many as the
#: axis has room for after the speeds' limits
SMALL_FRACTIONS = (0.65, 0.3, 0.1, 0.03)
#: checked beyond the map's speeds: this fraction of the lowest (the clutch slipping more), and
#: this fraction of the governor's droop above rated speed (the engine past full load)
BELOW_LOWEST_SPEED = 0.9
ABOVE_RATED_DROOP_FRACTION = 0.5
AXIS_MIN_RATIO = 1.02  # the curvature axis's points at least 2 % apart
#: an edge cell is fitted only where its boundary point weighs on it this much (bilinear
#: weight along the curvature axis): a lighter one would amplify the point's error
EDGE_MIN_WEIGHT = 0.25


@dataclass(frozen=True)
class Point:
    """One steady turn of the envelope: ``speed_m_s`` signed (R: negative), k_req > 0."""

    gear: str
    speed_m_s: float
    k_req: float
    region: str = "grid"

    def __str__(self) -> str:
        return f"gear {self.gear}, {abs(self.speed_m_s):.2f} m/s, k_req {self.k_req:.4f} 1/m"


def gear_speed(cal: Calibration, gear: str, engine_rpm: float) -> float:
    """The vehicle speed in a gear at this engine speed (rolling, no slip; R negative)."""
    w_carrier = engine_rpm * RPM / cal.gear_ratios[gear]
    return 0.5 * cal.wheel_speed_sum_per_carrier * w_carrier * cal.drive_wheel_radius_m


@dataclass(frozen=True)
class GearEnvelope:
    gear: str
    rpm: tuple[float, ...]  # the map's engine speeds
    speeds_m_s: tuple[float, ...]  # ... as vehicle speeds, signed
    curvatures_1_m: tuple[float, ...]  # the map's curvature axis
    hssm_1_m: float  # the HSSM's reach with its reserve
    lateral_m_s2: float  # LATERAL_FRACTION x mu_y g
    k_max_law_1_m: float

    def k_limit(self, speed_m_s: float) -> float:
        return min(self.hssm_1_m, self.lateral_m_s2 / speed_m_s**2, self.k_max_law_1_m)

    def inside(self, speed_m_s: float, k: float) -> bool:
        return k <= self.k_limit(speed_m_s) * (1.0 + 1e-9)

    def cells(self) -> list[tuple[int, int]]:
        """The table's cells (speed index, curvature index) inside the envelope."""
        return [
            (i, j)
            for i, v in enumerate(self.speeds_m_s)
            for j, k in enumerate(self.curvatures_1_m)
            if self.inside(v, k)
        ]

    def edges(self) -> list[tuple[tuple[int, int], Point]]:
        """The cells just beyond the envelope that shape the map inside it: the high corner
        (i + 1, j + 1) of a table cell whose other three corners are inside, with the point
        on the envelope's boundary at the cell's middle speed that fixes it (the map's value
        there is a fitted condition, like a grid point's)."""
        inside, out = set(self.cells()), []
        ks = self.curvatures_1_m
        for i, j in inside:
            if (i + 1, j) not in inside or (i, j + 1) not in inside or (i + 1, j + 1) in inside:
                continue
            v = 0.5 * (self.speeds_m_s[i] + self.speeds_m_s[i + 1])
            k = min(self.k_limit(v), ks[j + 1])
            if (k - ks[j]) / (ks[j + 1] - ks[j]) >= EDGE_MIN_WEIGHT:
                out.append(((i + 1, j + 1), Point(self.gear, v, k)))
        return sorted(out, key=lambda e: e[0])

    def grid(self) -> list[Point]:
        """The fit's points: every cell inside, then the edges' boundary points."""
        v, k = self.speeds_m_s, self.curvatures_1_m
        return [Point(self.gear, v[i], k[j]) for i, j in self.cells()] + [
            p for _, p in self.edges()
        ]

    def between(self) -> list[Point]:
        """Midway between the map's points (in engine speed and in curvature)."""
        return self._at(_midpoints(self.rpm), _midpoints(self.curvatures_1_m), "between")

    def beyond_speed(self, vehicle: VehicleParams, cal: Calibration) -> list[Point]:
        """Just below the map's lowest speed and just above the governed speed, at the map's
        curvatures and between them."""
        en = vehicle.engine
        rpms = (
            BELOW_LOWEST_SPEED * self.rpm[0],
            en.rated_rpm + ABOVE_RATED_DROOP_FRACTION * en.governor_droop_rpm,
        )
        ks = tuple(sorted({*self.curvatures_1_m, *_midpoints(self.curvatures_1_m)}))
        return [
            Point(self.gear, v, k, "beyond_speed")
            for rpm in rpms
            for v in [gear_speed(cal, self.gear, rpm)]
            for k in ks
            if self.inside(v, k)
        ]

    def _at(self, rpms: tuple[float, ...], ks: tuple[float, ...], region: str) -> list[Point]:
        cal_speeds = np.interp(rpms, self.rpm, self.speeds_m_s)  # speed is linear in rpm
        return [
            Point(self.gear, float(v), k, region)
            for v in cal_speeds
            for k in ks
            if self.inside(float(v), k)
        ]


def _midpoints(axis: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(0.5 * (a + b) for a, b in itertools.pairwise(axis))


def gear_envelope(
    vehicle: VehicleParams,
    cal: Calibration,
    gear: str,
    k_max_law_1_m: float,
    lateral_fraction: float = LATERAL_FRACTION,
) -> GearEnvelope:
    en, tr = vehicle.engine, vehicle.transmission
    # evenly in speed squared: the slip follows the lateral acceleration, v^2 k, so the map
    # needs its speeds closer at the top
    start, full = tr.clutch_engage_start_rpm, tr.clutch_engage_full_rpm
    lo, hi = start + CLUTCH_FRACTION * (full - start), en.rated_rpm
    rpm = tuple(np.sqrt(np.linspace(lo**2, hi**2, SPEED_POINTS)).tolist())
    speeds = tuple(gear_speed(cal, gear, r) for r in rpm)
    hssm = HSSM_RESERVE * cal.max_curvature_theoretical(gear) / cal.slip_ratio
    lateral = lateral_fraction * vehicle.soil.mu_y_max * GRAVITY_M_S2
    env = GearEnvelope(gear, rpm, speeds, (), hssm, lateral, k_max_law_1_m)
    limits = _apart(sorted(env.k_limit(v) for v in speeds))
    room = SLIP_MAP_MAX_POINTS - len(limits)
    axis = tuple(_apart(sorted({*(f * limits[0] for f in SMALL_FRACTIONS[:room]), *limits})))
    return GearEnvelope(gear, rpm, speeds, axis, hssm, lateral, k_max_law_1_m)


def _apart(axis: list[float]) -> list[float]:
    """Points within AXIS_MIN_RATIO of the one before merged into it (two limits that nearly
    agree, the HSSM's and the law's, would make a sliver of a cell whose 6-digit axis values
    in the file no longer say where in it a point lies)."""
    out = axis[:1]
    for x in axis[1:]:
        if x > out[-1] * AXIS_MIN_RATIO:
            out.append(x)
    return out


def envelope(
    vehicle: VehicleParams,
    cal: Calibration,
    k_max_law_1_m: float,
    lateral_fraction: float = LATERAL_FRACTION,
    gears: tuple[str, ...] | None = None,
) -> tuple[GearEnvelope, ...]:
    """These gears' (None: every gear that drives, the forward gears then R)."""
    return tuple(
        gear_envelope(vehicle, cal, g, k_max_law_1_m, lateral_fraction)
        for g in gears or (*cal.forward_gears, "R")
    )
