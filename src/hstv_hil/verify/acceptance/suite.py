"""An acceptance suite file (TOML): cases of a scenario or an inline driver script, faults to
inject, expectations over named signals. docs/ecu.md describes the format."""

from __future__ import annotations

import fnmatch
import re
from dataclasses import dataclass
from pathlib import Path

from hstv_hil.canbus.inject import InjectRule
from hstv_hil.config import ConfigError, build, read_toml, resolve, spec
from hstv_hil.scenarios.timetable import Scenario, load_scenario
from hstv_hil.verify.acceptance.expect import Expectation

#: What a case may need of the link: ``frames`` (CAN frame faults: skipped in-process).
NEEDS = ("", "frames")
#: An expectation's name with this prefix is a measurement of the ECU's, sampled over XCP
#: (``ecu_k_req_1_m``: the A2L's ``k_req_1_m``).
ECU_PREFIX = "ecu_"


@dataclass(frozen=True)
class Calibrate:
    """A characteristic written over XCP at a simulated time (restored after the case)."""

    name: str = spec(doc="a characteristic of the ECU's A2L, e.g. cfg.k_max_1_m")
    value: float = spec(doc="the value written")
    at_s: float = spec("s", default=0.0, doc="when (0: before the first set)")


@dataclass(frozen=True)
class Case:
    name: str = spec()
    description: str = spec(default="")
    scenario: str = spec(default="", doc="a shipped scenario or a .toml path")
    script: Scenario | None = spec(default=None, doc="or an inline scenario (its tables)")
    faults: tuple[InjectRule, ...] = spec(default=(), doc="what --inject takes, as tables")
    expect: tuple[Expectation, ...] = spec(default=())
    needs: str = spec(default="", doc="frames: CAN frame faults (skipped in-process)")
    gyro: bool = spec(default=True)
    calibrate: tuple[Calibrate, ...] = spec(default=(), doc="XCP writes (sil, can + A2L)")

    def __post_init__(self) -> None:
        if bool(self.scenario) == (self.script is not None):
            raise ConfigError(f"case {self.name!r}: give one of scenario = NAME or [script]")
        if not self.expect:
            raise ConfigError(f"case {self.name!r}: no [[case.expect]]: it could never fail")
        if self.needs not in NEEDS:
            raise ConfigError(f"case {self.name!r}: needs = {self.needs!r}: '' or 'frames'")
        frame_faults = [f.kind for f in self.faults if not f.kind.endswith("_sensor")]
        if frame_faults and self.needs != "frames":
            raise ConfigError(
                f"case {self.name!r}: {frame_faults[0]} acts on CAN frames: set needs = "
                "'frames' (the case is then skipped on the in-process link)"
            )

    def ecu_measurements(self) -> list[str]:
        """The A2L measurements the expectations name (``ecu_<name>``), in order."""
        names: dict[str, None] = {}
        for e in self.expect:
            for word in re.findall(r"\b" + ECU_PREFIX + r"\w+", e.check):
                names[word.removeprefix(ECU_PREFIX)] = None
        return list(names)

    @property
    def needs_xcp(self) -> bool:
        return bool(self.calibrate or self.ecu_measurements())

    def load_scenario(self) -> Scenario:
        return self.script if self.script is not None else load_scenario(self.scenario)


@dataclass(frozen=True)
class SuiteHeader:
    name: str = spec()
    description: str = spec(default="")
    vehicle: str = spec(default="hstv-18t", doc="the default vehicle")
    controller: str = spec(default="paper", doc="the controller config the ECU runs")


@dataclass(frozen=True)
class Suite:
    suite: SuiteHeader = spec()
    case: tuple[Case, ...] = spec(doc="[[case]] tables")

    def __post_init__(self) -> None:
        names = [c.name for c in self.case]
        doubles = sorted({n for n in names if names.count(n) > 1})
        if doubles:
            raise ConfigError(f"case names must be unique: {', '.join(doubles)}")

    def select(self, patterns: list[str]) -> tuple[Case, ...]:
        """The cases whose names match any of the shell patterns (all without patterns)."""
        if not patterns:
            return self.case
        chosen = tuple(c for c in self.case if any(fnmatch.fnmatch(c.name, p) for p in patterns))
        if not chosen:
            raise ConfigError(f"--case {' '.join(patterns)}: matches no case of {self.suite.name}")
        return chosen


def load_suite(name_or_path: str) -> tuple[Suite, Path]:
    path = resolve("tests", name_or_path)
    table = read_toml(path)
    for case in table.get("case", []):  # an inline script takes the case's name
        if isinstance(case, dict) and isinstance(case.get("script"), dict):
            case["script"].setdefault("name", case.get("name", "script"))
    return build(Suite, table, str(path)), path
