"""An ECU calibration from a vehicle file (``hstv-hil calibrate``).

Geometry, the ratios of every gear and the hydrostatics are copied from the vehicle file. The
no-gyro slip correction is fitted: the paper's law (no feedback) drives steady turns in every
gear at the three curvatures of ``verify curvature``; each turn gives the factor by which
Eq. 13's model (B/L) k_theoretical overstates the actual curvature, and the calibration takes
their median. The spread over gears and curvatures is reported: one constant cannot follow it.
"""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hstv_hil.closedloop import calibration_from_vehicle
from hstv_hil.control.calibration import Calibration
from hstv_hil.control.controller import ControllerConfig
from hstv_hil.model.params import VehicleParams
from hstv_hil.verify.curvature import run_curvature


@dataclass(frozen=True)
class SlipFit:
    calibration: Calibration
    factors: tuple[float, ...]  # (B/L) k_theoretical / k_actual of every steady turn
    all_steady: bool

    def to_json(self) -> dict[str, object]:
        return {
            "vehicle": self.calibration.vehicle,
            "slip_correction": round(self.calibration.slip_correction, 5),
            "slip_factor_min": round(min(self.factors), 5),
            "slip_factor_max": round(max(self.factors), 5),
            "turns": len(self.factors),
            "all_steady": self.all_steady,
        }


def fit_calibration(
    vehicle: VehicleParams,
    config: ControllerConfig,
    progress: Callable[[int, int], None] | None = None,
) -> SlipFit:
    base = calibration_from_vehicle(vehicle)
    result = run_curvature(vehicle, config, base, progress=progress, laws=("paper",))
    b_over_l = 1.0 / base.slip_ratio
    factors = tuple(b_over_l * r.k_theoretical / r.k_actual for r in result.rows)
    cal = dataclasses.replace(base, slip_correction=statistics.median(factors))
    return SlipFit(cal, factors, all(r.steady for r in result.rows))


def calibration_toml(fit: SlipFit) -> str:
    """The calibration file, commented like the shipped ones."""
    c = fit.calibration
    lines = [
        f"# The ECU's calibration for the {c.vehicle} vehicle, written by `hstv-hil calibrate`",
        "# from its vehicle file: geometry, every gear's ratio, the hydrostatics, and the no-gyro",
        f"# slip correction fitted from {len(fit.factors)} steady turns (factors "
        f"{min(fit.factors):.3f} .. {max(fit.factors):.3f}, median taken).",
        f'vehicle = "{c.vehicle}"',
    ]
    for f in dataclasses.fields(Calibration):
        if f.name == "vehicle":
            continue
        value = getattr(c, f.name)
        text = (
            "[" + ", ".join(f"{v:g}" for v in value) + "]"
            if isinstance(value, tuple)
            else (f"{value:.6g}")
        )
        doc = f.metadata.get("doc", "")
        lines.append(f"{f.name} = {text}" + (f"  # {doc}" if doc else ""))
    return "\n".join(lines) + "\n"


def write_calibration(fit: SlipFit, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(calibration_toml(fit), encoding="utf-8")
    tmp.replace(path)  # never a half-written calibration
