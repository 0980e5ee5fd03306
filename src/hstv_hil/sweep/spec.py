"""A sweep's spec (``configs/sweeps/*.toml``) and the cases its design gives.

    description = "..."
    [case]                       # the base case: a kind and its fields (sweep/cases.py)
    kind = "steady-turn"
    vehicle = "hstv-18t"
    ...
    [design]
    kind = "sobol"               # grid | random | sobol | lhs
    cases = 400                  # random, sobol, lhs (grid: the product of the factors)
    seed = 1
    [[vary]]                     # one per factor, by its dotted name (see cases.py)
    name = "engine_rpm"
    low = 1300                   # a range (grid: with steps = n) ...
    high = 2200
    [[vary]]
    name = "gear"
    values = ["1", "2", "3", "4"]   # ... or a list of values
    metrics = ["k_rel_err", ...]     # optional: the kind's metrics to keep (default: all)

A design draws every factor in [0, 1) (grid: evenly, random: numpy's generator seeded,
sobol / lhs: scipy.stats.qmc, scrambled and seeded); a range maps it linearly, a list picks
the value whose slot it falls in. The same spec always gives the same cases, in order: a
resumed sweep (same spec digest) skips the indices its dataset holds; each row also carries
a digest of its case's inputs (``key``), to match rows across datasets.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil.config import ConfigError, read_toml, resolve
from hstv_hil.sweep.cases import KINDS, check_case

DESIGNS = ("grid", "random", "sobol", "lhs")
MAX_CASES = 1_000_000


@dataclass(frozen=True)
class Factor:
    name: str
    values: tuple[Any, ...] = ()  # a list of values, or ...
    low: float = 0.0  # ... a range
    high: float = 0.0
    steps: int = 0  # grid points of a range

    def at(self, u: float) -> Any:
        """The factor's value at u in [0, 1]."""
        if self.values:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        return float(self.low + u * (self.high - self.low))

    def grid(self) -> list[Any]:
        if self.values:
            return list(self.values)
        if self.steps == 1:
            return [float(self.low)]
        return [float(v) for v in np.linspace(self.low, self.high, self.steps)]


@dataclass(frozen=True)
class SweepSpec:
    name: str
    description: str
    base: dict[str, Any]
    factors: tuple[Factor, ...]
    design: str
    n_cases: int
    seed: int
    metrics: tuple[str, ...]
    text: str  # the TOML as read: stored with the results
    source: str = ""  # as the user named it: the report's commands run it again

    @property
    def digest(self) -> str:
        """What a resumed sweep must match: the spec's content (the metrics too: they are the
        dataset's columns), not its file name."""
        body = json.dumps(
            [
                self.base,
                [f.__dict__ for f in self.factors],
                self.design,
                self.n_cases,
                self.seed,
                self.metrics,
            ],
            sort_keys=True,
            default=list,
        )
        return hashlib.sha256(body.encode()).hexdigest()[:16]

    def cases(self) -> list[dict[str, Any]]:
        """Every case: the base with the design's values of the factors, in order."""
        names = [f.name for f in self.factors]
        if self.design == "grid":
            rows = itertools.product(*(f.grid() for f in self.factors))
            return [{**self.base, **dict(zip(names, row, strict=True))} for row in rows]
        u = self._unit_design()
        return [
            {
                **self.base,
                **{f.name: f.at(float(x)) for f, x in zip(self.factors, row, strict=True)},
            }
            for row in u
        ]

    def _unit_design(self) -> np.ndarray:
        d, n = len(self.factors), self.n_cases
        if self.design == "random":
            return np.random.default_rng(self.seed).random((n, d))
        import warnings

        from scipy.stats import qmc

        sampler = (
            qmc.Sobol(d, scramble=True, seed=self.seed)
            if self.design == "sobol"
            else qmc.LatinHypercube(d, seed=self.seed)
        )
        with warnings.catch_warnings():  # Sobol balances best at 2^m points; any n is fine
            warnings.simplefilter("ignore", UserWarning)
            return np.asarray(sampler.random(n))


def case_key(case: dict[str, Any]) -> str:
    """A case's identity: a digest of its inputs."""
    return hashlib.sha256(json.dumps(case, sort_keys=True).encode()).hexdigest()[:16]


def _factor(table: Any, where: str) -> Factor:
    if not isinstance(table, dict) or not isinstance(table.get("name"), str):
        raise ConfigError(f"{where}: must be a table with a name (the field's dotted name)")
    unknown = sorted(set(table) - {"name", "values", "low", "high", "steps"})
    if unknown:
        raise ConfigError(
            f"{where}.{unknown[0]}: unknown key; allowed: name, values, low, high, steps"
        )
    name = table["name"]
    if "values" in table:
        values = table["values"]
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where} ({name}): values must be a non-empty list")
        if {"low", "high"} & set(table):
            raise ConfigError(f"{where} ({name}): give values or low/high, not both")
        return Factor(name, values=tuple(values))
    try:
        low, high = float(table["low"]), float(table["high"])
    except (KeyError, TypeError, ValueError):
        raise ConfigError(
            f"{where} ({name}): needs values = [...] or low and high numbers"
        ) from None
    if not (math.isfinite(low) and math.isfinite(high)) or high < low:
        raise ConfigError(f"{where} ({name}): low = {low:g}, high = {high:g}: need low <= high")
    steps = table.get("steps", 0)
    if not isinstance(steps, int) or steps < 0:
        raise ConfigError(f"{where} ({name}): steps = {steps!r}: must be a whole number >= 1")
    return Factor(name, low=low, high=high, steps=steps)


def parse_spec(table: dict[str, Any], text: str, name: str, source: str = "") -> SweepSpec:
    unknown = sorted(set(table) - {"description", "case", "design", "vary", "metrics"})
    if unknown:
        raise ConfigError(
            f"{name}: {unknown[0]}: unknown key; allowed: description, case, design, vary, metrics"
        )
    base = table.get("case")
    if not isinstance(base, dict) or base.get("kind") not in KINDS:
        raise ConfigError(f"{name}: [case] needs kind = one of {', '.join(KINDS)}")
    design = table.get("design", {})
    extra = sorted(set(design) - {"kind", "cases", "seed"})
    if extra:
        raise ConfigError(f"{name}: design.{extra[0]}: unknown key; allowed: kind, cases, seed")
    kind = design.get("kind", "grid")
    if kind not in DESIGNS:
        raise ConfigError(f"{name}: design.kind = {kind!r}: one of {', '.join(DESIGNS)}")
    factors = tuple(_factor(t, f"{name}: vary[{i}]") for i, t in enumerate(table.get("vary", [])))
    if not factors:
        raise ConfigError(f"{name}: no [[vary]] factor: a sweep varies at least one field")
    if len({f.name for f in factors}) != len(factors):
        raise ConfigError(f"{name}: a factor is varied twice")
    n = design.get("cases", 0)
    if kind == "grid":
        missing = [f.name for f in factors if not f.values and f.steps < 1]
        if missing:
            raise ConfigError(f"{name}: grid design: give {missing[0]} steps = n (or values)")
        n = math.prod(len(f.grid()) for f in factors)
    elif not isinstance(n, int) or n < 1:
        raise ConfigError(f"{name}: design.cases = {n!r}: the {kind} design needs cases = N >= 1")
    if n > MAX_CASES:
        raise ConfigError(f"{name}: {n} cases: more than {MAX_CASES}")
    seed = design.get("seed", 0)
    if not isinstance(seed, int):
        raise ConfigError(f"{name}: design.seed = {seed!r}: must be a whole number")
    metrics = tuple(table.get("metrics", ()))
    description = str(table.get("description", ""))
    spec = SweepSpec(name, description, base, factors, kind, n, seed, metrics, text, source or name)
    check_case({**base, **{f.name: f.at(0.0) for f in factors}}, metrics, where=name)
    return spec


def load_spec(name_or_path: str) -> SweepSpec:
    """A shipped spec by name (configs/sweeps) or a .toml path."""
    path = resolve("sweeps", name_or_path)
    text = Path(path).read_text(encoding="utf-8")
    return parse_spec(read_toml(path), text, Path(path).stem, name_or_path)
