"""The mapping between an FMU's variables and our signals (``--fmu-map MAP.toml``,
docs/fmu.md): which FMU variable takes which Measurements field, which gives which Command
field, with a scale (and the unit the FMU must declare, if it declares one), and the tunable
parameters to set. Without a map, the FMU's variables named like our signals are bound."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hstv_hil.config import ConfigError, read_toml

#: Measurements fields an FMU may take (gear as its number: -1 R, 0 N, 1..n; 99 unknown)
INPUT_FIELDS = (
    "steering_angle_deg", "turn_in_place", "gear", "accelerator", "wheel_left_rad_s",
    "wheel_right_rad_s", "engine_rad_s", "yaw_rate_rad_s", "sensor_ok",
)  # fmt: skip
#: Command fields it may give; pump_h is the one it must
OUTPUT_FIELDS = ("pump_h", "gearbox_brake", "mode", "fault", "curvature_req_1_m")
REQUIRED_OUTPUTS = ("pump_h",)


@dataclass(frozen=True)
class Binding:
    ours: str
    variable: str
    scale: float = 1.0
    unit: str | None = None  # the unit the FMU must declare for it (when it declares one)


@dataclass(frozen=True)
class FmuMap:
    inputs: tuple[Binding, ...] = ()
    outputs: tuple[Binding, ...] = ()
    parameters: dict[str, float | int | bool] = field(default_factory=dict)
    source: str = "the default map (our signal names)"
    default: bool = True


def _binding(ours: str, spec: Any, where: str) -> Binding:
    if isinstance(spec, str):
        return Binding(ours, spec)
    if not isinstance(spec, dict) or not isinstance(spec.get("variable"), str):
        raise ConfigError(f"{where}: {ours}: give the FMU variable's name, or a table with "
                          "variable = NAME [, scale = S, unit = U]")  # fmt: skip
    unknown = set(spec) - {"variable", "scale", "unit"}
    if unknown:
        raise ConfigError(f"{where}: {ours}: unknown key(s) {', '.join(sorted(unknown))}")
    scale = spec.get("scale", 1.0)
    if not isinstance(scale, int | float) or not math.isfinite(scale) or scale == 0:
        raise ConfigError(f"{where}: {ours}: scale = {scale!r}: a finite number, not 0")
    unit = spec.get("unit")
    if unit is not None and not isinstance(unit, str):
        raise ConfigError(f"{where}: {ours}: unit = {unit!r}: a string")
    return Binding(ours, spec["variable"], float(scale), unit)


def load_map(path: Path) -> FmuMap:
    table = read_toml(path)
    where = str(path)
    unknown = set(table) - {"inputs", "outputs", "parameters"}
    if unknown:
        raise ConfigError(f"{where}: unknown table(s) {', '.join(sorted(unknown))}: "
                          "inputs, outputs, parameters")  # fmt: skip
    groups = []
    for group, allowed in (("inputs", INPUT_FIELDS), ("outputs", OUTPUT_FIELDS)):
        entries = table.get(group, {})
        if not isinstance(entries, dict):
            raise ConfigError(f"{where}: [{group}] must be a table")
        bad = [k for k in entries if k not in allowed]
        if bad:
            raise ConfigError(
                f"{where}: [{group}] {bad[0]!r} is not one of ours: {', '.join(allowed)}"
            )
        groups.append(tuple(_binding(k, v, f"{where} [{group}]") for k, v in entries.items()))
    params = table.get("parameters", {})
    if not isinstance(params, dict) or not all(
        isinstance(v, int | float | bool) for v in params.values()
    ):
        raise ConfigError(f"{where}: [parameters]: NAME = number (or true / false)")
    missing = [o for o in REQUIRED_OUTPUTS if o not in {b.ours for b in groups[1]}]
    if missing:
        raise ConfigError(f"{where}: [outputs] has no {missing[0]}: the FMU must give it")
    return FmuMap(groups[0], groups[1], dict(params), where, default=False)


def default_map(names: set[str]) -> FmuMap:
    """Our signals bound to the FMU variables of the same name."""
    return FmuMap(
        tuple(Binding(n, n) for n in INPUT_FIELDS if n in names),
        tuple(Binding(n, n) for n in OUTPUT_FIELDS if n in names),
    )
