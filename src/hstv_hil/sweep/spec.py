"""A sweep's spec (``configs/sweeps/*.toml``) and the cases its design gives.

    description = "..."
    [case]                       # the base case: a kind and its fields (sweep/cases.py)
    kind = "steady-turn"
    vehicle = "hstv-18t"
    ...
    timeout_s = 300              # optional: a case still running after this (wall clock)
                                 # is stopped and recorded failed (TimeoutError)
    [design]
    kind = "sobol"               # grid | random | sobol | lhs
    cases = 400                  # design points: random, sobol, lhs (grid: the product)
    seed = 1
    replicates = 3               # optional: each case N times, seed = the case's seed + r
                                 # (kinds with a seed: lap), the dataset's ``replicate``
    [[vary]]                     # a design factor, by its dotted name (see cases.py)
    name = "engine_rpm"
    low = 1300                   # a range: uniform (grid: steps = n points) ...
    high = 2200
    [[vary]]
    name = "gear"
    values = ["1", "2", "3", "4"]   # ... or a list (choice; weights = [...] optional)
    [[vary]]
    name = "vehicle.body.mass_kg"
    dist = "normal"              # uniform | normal (mean, sd) | log-uniform (low, high > 0)
    mean = 18000.0               # | integer (low .. high, both in) | choice (values)
    sd = 1500.0
    [[cross]]                    # every design point with each value: a paired comparison
    name = "controller"
    values = ["paper", "progressive"]
    [[vary]]
    name = "controller.law.centre_to_lock_ratio"
    low = 1.5
    high = 3.0
    when = "controller == 'progressive'"   # only there (a law's own parameter)
    [[derive]]                   # a field computed from the others, in order
    name = "vehicle.body.yaw_inertia_kg_m2"
    expr = "vehicle.body.mass_kg * 5.4"
    [[constraint]]               # design points that break it are dropped (and counted)
    expr = "soil.mu_y_max <= soil.mu_x_max"
    metrics = ["k_rel_err", ...]     # optional: the kind's metrics to keep (default: all)

A design draws every design factor in [0, 1) (grid: evenly, random: numpy's generator
seeded, sobol / lhs: scipy.stats.qmc, scrambled and seeded), mapped by its distribution.
Each design point then runs once per combination of the crossed values, so crossed cases
share their point (the dataset's ``point``): compare laws on the same points; replicates
share their point and combination too. Expressions
(``when``, ``derive``, ``constraint``) are those of sweep/expr.py over the case's fields; a
name the case does not set reads the case's files. The same spec always gives the same
cases, in order: a resumed sweep (same spec digest) skips the indices its dataset holds;
each row also carries a digest of its case's inputs (``key``), to match rows across
datasets.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hstv_hil.config import ConfigError, read_toml, resolve
from hstv_hil.sweep.cases import FIELDS, KINDS, check_case, check_law_fields, field_value
from hstv_hil.sweep.expr import Expr

DESIGNS = ("grid", "random", "sobol", "lhs")
DISTS = ("uniform", "normal", "log-uniform", "integer", "choice")
MAX_CASES = 1_000_000
_FACTOR_KEYS = {"name", "values", "weights", "low", "high", "steps", "dist", "mean", "sd", "when"}


@dataclass(frozen=True)
class Factor:
    name: str
    dist: str = "uniform"
    values: tuple[Any, ...] = ()  # choice: the values (and their weights) ...
    weights: tuple[float, ...] = ()
    low: float = 0.0  # ... uniform, log-uniform, integer: a range
    high: float = 0.0
    mean: float = 0.0  # normal
    sd: float = 0.0
    steps: int = 0  # grid points of a uniform or log-uniform range
    when: str = ""  # set only in cases where this holds (sweep/expr.py)

    def at(self, u: float) -> Any:
        """The factor's value at u in [0, 1)."""
        if self.dist == "choice":
            cum = np.cumsum(self.weights or [1.0] * len(self.values))
            return self.values[
                min(int(np.searchsorted(cum / cum[-1], u, side="right")), len(self.values) - 1)
            ]
        if self.dist == "integer":
            return int(min(self.low + math.floor(u * (self.high - self.low + 1)), self.high))
        if self.dist == "normal":
            from scipy.stats import norm

            return float(self.mean + self.sd * norm.ppf(min(max(u, 1e-12), 1.0 - 1e-12)))
        if self.dist == "log-uniform":
            return float(
                math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
            )
        return float(self.low + u * (self.high - self.low))

    def grid(self) -> list[Any]:
        if self.dist == "choice":
            return list(self.values)
        if self.dist == "integer":
            return list(range(int(self.low), int(self.high) + 1))
        if self.steps == 1:
            return [float(self.low)]
        space = np.geomspace if self.dist == "log-uniform" else np.linspace
        return [float(v) for v in space(self.low, self.high, self.steps)]


@dataclass(frozen=True)
class Derived:
    name: str
    expr: str
    when: str = ""


@dataclass
class Layout:
    """The cases, each one's design point and replicate, and how many the constraints
    dropped (design point x crossed combinations)."""

    cases: list[dict[str, Any]]
    points: list[int]
    replicates: list[int]
    dropped: int


@dataclass(frozen=True)
class SweepSpec:
    name: str
    description: str
    base: dict[str, Any]
    factors: tuple[Factor, ...]
    design: str
    n_cases: int  # design points
    seed: int
    metrics: tuple[str, ...]
    text: str  # the TOML as read: stored with the results
    source: str = ""  # as the user named it: the report's commands run it again
    crossed: tuple[Factor, ...] = ()
    derived: tuple[Derived, ...] = ()
    constraints: tuple[str, ...] = ()
    replicates: int = 1
    timeout_s: float | None = None  # not in the digest: a resume may give more time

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
                [f.__dict__ for f in self.crossed],
                [d.__dict__ for d in self.derived],
                self.constraints,
                *([self.replicates] if self.replicates > 1 else []),  # older digests hold
            ],
            sort_keys=True,
            default=list,
        )
        return hashlib.sha256(body.encode()).hexdigest()[:16]

    @property
    def inputs(self) -> tuple[str, ...]:
        """Every field the spec sets per case, as the dataset's ``in.`` columns."""
        names = [f.name for f in (*self.crossed, *self.factors)] + [d.name for d in self.derived]
        return tuple(dict.fromkeys(names + (["seed"] if self.replicates > 1 else [])))

    def cases(self) -> list[dict[str, Any]]:
        """Every case, in order: each design point with each crossed combination, each
        replicate."""
        return self.layout.cases

    def points(self) -> list[int]:
        """The design point of each case (crossed cases and replicates share theirs)."""
        return self.layout.points

    @functools.cached_property
    def layout(self) -> Layout:
        combos = list(itertools.product(*(f.grid() for f in self.crossed)))
        where = self.name
        when = {f.name: Expr(f.when, f"{where}: {f.name}: when") for f in self.factors if f.when}
        when.update(
            {d.name: Expr(d.when, f"{where}: {d.name}: when") for d in self.derived if d.when}
        )
        derive = {d.name: Expr(d.expr, f"{where}: {d.name}: expr") for d in self.derived}
        keep = [Expr(c, f"{where}: constraint") for c in self.constraints]
        out = Layout([], [], [], 0)
        for p, values in enumerate(self._points()):
            for combo in combos:
                case = {
                    **self.base,
                    **dict(zip((f.name for f in self.crossed), combo, strict=True)),
                }
                fields = [(f.name, v) for f, v in zip(self.factors, values, strict=True)]
                for name, value in fields:
                    if name not in when or when[name](self._lookup(case)):
                        case[name] = value
                for d in self.derived:
                    if d.name not in when or when[d.name](self._lookup(case)):
                        case[d.name] = derive[d.name](self._lookup(case))
                if not all(c(self._lookup(case)) for c in keep):
                    out.dropped += 1
                    continue
                seed = int(field_value(case, "seed", where)) if self.replicates > 1 else 0
                for r in range(self.replicates):
                    out.cases.append({**case, "seed": seed + r} if self.replicates > 1 else case)
                    out.points.append(p)
                    out.replicates.append(r)
        return out

    def _lookup(self, case: dict[str, Any]) -> Callable[[str], Any]:
        return lambda name: field_value(case, name, self.name)

    def _points(self) -> list[list[Any]]:
        """Each design point's values of the design factors."""
        if self.design == "grid":
            return [list(row) for row in itertools.product(*(f.grid() for f in self.factors))]
        return [
            [f.at(float(x)) for f, x in zip(self.factors, row, strict=True)]
            for row in self._unit_design()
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


def _number(table: dict[str, Any], key: str, where: str) -> float:
    try:
        value = float(table[key])
    except (KeyError, TypeError, ValueError):
        raise ConfigError(f"{where}: needs {key} = a number") from None
    if not math.isfinite(value):
        raise ConfigError(f"{where}: {key} = {value}: must be finite")
    return value


def _factor(table: Any, where: str) -> Factor:
    if not isinstance(table, dict) or not isinstance(table.get("name"), str):
        raise ConfigError(f"{where}: must be a table with a name (the field's dotted name)")
    unknown = sorted(set(table) - _FACTOR_KEYS)
    if unknown:
        raise ConfigError(
            f"{where}.{unknown[0]}: unknown key; allowed: {', '.join(sorted(_FACTOR_KEYS))}"
        )
    name = table["name"]
    where = f"{where} ({name})"
    dist = table.get("dist", "choice" if "values" in table else "uniform")
    if dist not in DISTS:
        raise ConfigError(f"{where}: dist = {dist!r}: one of {', '.join(DISTS)}")
    when = table.get("when", "")
    if not isinstance(when, str):
        raise ConfigError(f"{where}: when = {when!r}: must be an expression (a string)")
    if when:
        Expr(when, f"{where}: when")
    if dist == "choice":
        values, weights = table.get("values"), table.get("weights", [])
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where}: values must be a non-empty list")
        if {"low", "high", "mean", "sd"} & set(table):
            raise ConfigError(f"{where}: give values (a choice) or a range, not both")
        if weights and (len(weights) != len(values) or min(weights) < 0 or sum(weights) <= 0):
            raise ConfigError(f"{where}: weights: one number >= 0 per value, not all 0")
        return Factor(name, dist, tuple(values), tuple(float(w) for w in weights), when=when)
    if dist == "normal":
        mean, sd = _number(table, "mean", where), _number(table, "sd", where)
        if sd <= 0:
            raise ConfigError(f"{where}: sd = {sd:g}: must be > 0")
        return Factor(name, dist, mean=mean, sd=sd, when=when)
    low, high = _number(table, "low", where), _number(table, "high", where)
    if high < low:
        raise ConfigError(f"{where}: low = {low:g}, high = {high:g}: need low <= high")
    if dist == "log-uniform" and low <= 0:
        raise ConfigError(f"{where}: log-uniform needs low > 0 (low = {low:g})")
    if dist == "integer" and not (low.is_integer() and high.is_integer()):
        raise ConfigError(f"{where}: integer needs whole low and high ({low:g}, {high:g})")
    steps = table.get("steps", 0)
    if not isinstance(steps, int) or steps < 0:
        raise ConfigError(f"{where}: steps = {steps!r}: must be a whole number >= 1")
    return Factor(name, dist, low=low, high=high, steps=steps, when=when)


def _derived(table: Any, where: str) -> Derived:
    if not isinstance(table, dict) or not isinstance(table.get("name"), str):
        raise ConfigError(f"{where}: must be a table with a name and an expr")
    unknown = sorted(set(table) - {"name", "expr", "when"})
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}: unknown key; allowed: name, expr, when")
    expr, when = table.get("expr"), table.get("when", "")
    if not isinstance(expr, str) or not isinstance(when, str):
        raise ConfigError(f"{where} ({table['name']}): expr (and when) must be strings")
    Expr(expr, f"{where} ({table['name']}): expr")
    if when:
        Expr(when, f"{where} ({table['name']}): when")
    return Derived(table["name"], expr, when)


def _constraint(table: Any, where: str) -> str:
    if not isinstance(table, dict) or set(table) != {"expr"} or not isinstance(table["expr"], str):
        raise ConfigError(f'{where}: must be a table with expr = "..." (and nothing else)')
    Expr(table["expr"], where)
    return str(table["expr"])


def parse_spec(table: dict[str, Any], text: str, name: str, source: str = "") -> SweepSpec:
    allowed = (
        "description",
        "case",
        "design",
        "vary",
        "cross",
        "derive",
        "constraint",
        "metrics",
        "timeout_s",
    )
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise ConfigError(f"{name}: {unknown[0]}: unknown key; allowed: {', '.join(allowed)}")
    base = table.get("case")
    if not isinstance(base, dict) or base.get("kind") not in KINDS:
        raise ConfigError(f"{name}: [case] needs kind = one of {', '.join(KINDS)}")
    design = table.get("design", {})
    extra = sorted(set(design) - {"kind", "cases", "seed", "replicates"})
    if extra:
        raise ConfigError(
            f"{name}: design.{extra[0]}: unknown key; allowed: kind, cases, seed, replicates"
        )
    kind = design.get("kind", "grid")
    if kind not in DESIGNS:
        raise ConfigError(f"{name}: design.kind = {kind!r}: one of {', '.join(DESIGNS)}")
    factors = tuple(_factor(t, f"{name}: vary[{i}]") for i, t in enumerate(table.get("vary", [])))
    crossed = tuple(_factor(t, f"{name}: cross[{i}]") for i, t in enumerate(table.get("cross", [])))
    derived = tuple(
        _derived(t, f"{name}: derive[{i}]") for i, t in enumerate(table.get("derive", []))
    )
    constraints = tuple(
        _constraint(t, f"{name}: constraint[{i}]")
        for i, t in enumerate(table.get("constraint", []))
    )
    if not factors and not crossed:
        raise ConfigError(f"{name}: no [[vary]] or [[cross]] factor: a sweep varies a field")
    names = [f.name for f in (*factors, *crossed)] + [d.name for d in derived]
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise ConfigError(f"{name}: {twice} is set twice (vary, cross or derive)")
    for f in crossed:
        if f.dist not in ("choice", "integer") or f.when:
            raise ConfigError(
                f"{name}: cross {f.name}: values = [...] or an integer range, no when"
            )
    n = design.get("cases", 0)
    if kind == "grid" or not factors:
        bad = [
            f.name
            for f in factors
            if f.dist == "normal" or (f.dist in ("uniform", "log-uniform") and f.steps < 1)
        ]
        if bad:
            raise ConfigError(
                f"{name}: grid design: give {bad[0]} steps = n (a normal has no grid)"
            )
        n = math.prod(len(f.grid()) for f in factors)
        kind = "grid"
    elif not isinstance(n, int) or n < 1:
        raise ConfigError(f"{name}: design.cases = {n!r}: the {kind} design needs cases = N >= 1")
    replicates = design.get("replicates", 1)
    if not isinstance(replicates, int) or isinstance(replicates, bool) or replicates < 1:
        raise ConfigError(f"{name}: design.replicates = {replicates!r}: a whole number >= 1")
    if replicates > 1 and "seed" not in FIELDS[base["kind"]]:
        raise ConfigError(
            f"{name}: design.replicates: a {base['kind']} case is deterministic (no seed): "
            "its replicates would be the same row again"
        )
    if replicates > 1 and "seed" in names:
        raise ConfigError(f"{name}: design.replicates sets seed: do not vary, cross or derive it")
    total = n * math.prod(len(f.grid()) for f in crossed) * replicates
    if total > MAX_CASES:
        raise ConfigError(f"{name}: {total} cases: more than {MAX_CASES}")
    seed = design.get("seed", 0)
    if not isinstance(seed, int):
        raise ConfigError(f"{name}: design.seed = {seed!r}: must be a whole number")
    timeout = table.get("timeout_s")
    if timeout is not None and (
        isinstance(timeout, bool) or not isinstance(timeout, int | float) or not timeout > 0
    ):
        raise ConfigError(f"{name}: timeout_s = {timeout!r}: seconds > 0")
    metrics = tuple(table.get("metrics", ()))
    description = str(table.get("description", ""))
    spec = SweepSpec(
        name, description, base, factors, kind, n, seed, metrics, text, source or name,
        crossed, derived, constraints, replicates,
        None if timeout is None else float(timeout),
    )  # fmt: skip
    cases = spec.cases()
    if not cases:
        raise ConfigError(f"{name}: the constraints drop every one of the {total} cases")
    for case in (c for c, p in zip(cases, spec.points(), strict=True) if p == spec.points()[0]):
        check_case(case, metrics, where=name)  # every crossed combination's files build
    for case in cases:
        check_law_fields(case, name)
    return spec


def load_spec(name_or_path: str) -> SweepSpec:
    """A shipped spec by name (configs/sweeps) or a .toml path."""
    path = resolve("sweeps", name_or_path)
    text = Path(path).read_text(encoding="utf-8")
    return parse_spec(read_toml(path), text, Path(path).stem, name_or_path)
