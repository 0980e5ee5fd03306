"""Expectations over named signals: a restricted expression language evaluated on whole runs.

An expression is Python syntax over the run's channels (``hstv_hil.realtime.telemetry``), a
few aliases and named constants, e.g. ``mode == trn_emergency``, ``abs(h) <= 1e-9``,
``line_pressure_pa <= relief_pa + relief_override_pa``. Allowed: numbers, names, ``+ - * /``,
comparisons (chained too), ``and or not``, ``abs(x)``, ``min(a, b)``, ``max(a, b)``. Nothing
else parses: no attribute access, no other calls. Each expression is evaluated once over
every tick (numpy), then judged in its time window:

- ``always``: true at every tick of [from_s, to_s];
- ``never``: false at every tick of [from_s, to_s];
- ``within``: true at some tick of [from_s, from_s + within_s], and (``hold_s``) then true
  for that long.

Time is the record's ``t_s``: the end of each 10 ms tick.
"""

from __future__ import annotations

import ast
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from hstv_hil.config import ConfigError, spec
from hstv_hil.signals import Fault, Mode

Array = npt.NDArray[np.float64]
KINDS = ("always", "never", "within")
EPS_S = 1e-6  # window bounds on the 10 ms grid: float times compared with this slack

#: Derived signals, from the record's channels.
ALIASES: dict[str, Callable[[Mapping[str, Array]], Array]] = {
    "t": lambda c: c["t_s"],
    "h": lambda c: c["pump_h_cmd"],
    "dw_rad_s": lambda c: c["drive_wheel_right_rad_s"] - c["drive_wheel_left_rad_s"],
    "k_req": lambda c: c["curvature_req_1_m"],
    "k_actual": lambda c: c["curvature_actual_1_m"],
    "k_theoretical": lambda c: c["curvature_theoretical_1_m"],
    "line_pressure_pa": lambda c: np.maximum(c["pressure_pr_pa"], c["pressure_ret_pa"]),
    "speed_kmh": lambda c: c["speed_m_s"] * 3.6,
    "steering_deg": lambda c: c["steering_angle_deg"],
    "h_rate_per_s": lambda c: _h_rate_per_s(c),
}


def _h_rate_per_s(c: Mapping[str, Array]) -> Array:
    """The change of h per second of the ECU's own steps (0 at the first row): over the sets
    the applied commands answer (tick - command age), so that where a late answer was held a
    tick, the next command, two of the ECU's steps on, is not read as one too fast. Every
    step on the simulated-clock links, where each command answers its own tick's set."""
    h = c["pump_h_cmd"]
    answered = c["tick"] - np.nan_to_num(c["command_age_ticks"], nan=0.0)
    steps = np.diff(answered, prepend=answered[0])
    dh = np.diff(h, prepend=h[0])
    return np.asarray(dh / (np.maximum(steps, 1.0) * 0.01))


#: Names of modes and faults: ``mode == trn_b2``, ``fault == wheel_left_stuck``.
LABELS: dict[str, float] = {
    **{m.label: float(m) for m in Mode},
    **{f.label: float(f) for f in Fault if f is not Fault.NONE},
}
AnyArray = npt.NDArray[Any]  # numbers or conditions, while an expression is evaluated
_FUNCTIONS: dict[str, Callable[..., AnyArray]] = {
    "abs": np.abs,
    "min": np.minimum,
    "max": np.maximum,
}
_COMPARE: dict[type, Callable[[AnyArray, AnyArray], AnyArray]] = {
    ast.Eq: np.equal,
    ast.NotEq: np.not_equal,
    ast.Lt: np.less,
    ast.LtE: np.less_equal,
    ast.Gt: np.greater,
    ast.GtE: np.greater_equal,
}
_ARITH: dict[type, Callable[[AnyArray, AnyArray], AnyArray]] = {
    ast.Add: np.add,
    ast.Sub: np.subtract,
    ast.Mult: np.multiply,
    ast.Div: np.divide,
}


class Check:
    """One compiled expression; ``names`` are the signals and constants it reads."""

    def __init__(self, text: str, known: Callable[[str], bool]) -> None:
        self.text = text
        try:
            tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as exc:
            raise ConfigError(f"check = {text!r}: not an expression ({exc.msg})") from None
        self.names: list[str] = []
        self._tree = tree.body
        self._validate(self._tree, known)

    def _validate(self, node: ast.AST, known: Callable[[str], bool]) -> None:
        if isinstance(node, ast.Name):
            if not known(node.id):
                raise ConfigError(f"check = {self.text!r}: {node.id!r} is no signal or constant")
            if node.id not in self.names:
                self.names.append(node.id)
            return
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in _FUNCTIONS:
                raise ConfigError(f"check = {self.text!r}: only abs, min and max can be called")
            if node.keywords or len(node.args) != (1 if node.func.id == "abs" else 2):
                raise ConfigError(f"check = {self.text!r}: abs(x), min(a, b), max(a, b)")
            for arg in node.args:
                self._validate(arg, known)
            return
        allowed = (
            ast.BoolOp,
            ast.And,
            ast.Or,
            ast.UnaryOp,
            ast.Not,
            ast.USub,
            ast.UAdd,
            ast.BinOp,
            ast.Compare,
            ast.Constant,
            *_COMPARE,
            *_ARITH,
        )
        if not isinstance(node, allowed) or (
            isinstance(node, ast.Constant) and not isinstance(node.value, int | float)
        ):
            what = type(node).__name__
            raise ConfigError(f"check = {self.text!r}: {what} is not allowed in an expectation")
        for child in ast.iter_child_nodes(node):
            self._validate(child, known)

    def evaluate(self, values: Mapping[str, Array]) -> npt.NDArray[np.bool_]:
        return self.evaluate_defined(values)[0]

    def evaluate_defined(
        self, values: Mapping[str, Array]
    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
        """The condition at every tick, and where it is undefined: some arithmetic in it gave
        no finite number there (a division by zero, an overflow). Undefined ticks are neither
        true nor false: ``judge`` fails an expectation that meets one in its window."""
        undefined: list[AnyArray] = []
        with np.errstate(all="ignore"):
            out = np.asarray(self._eval(self._tree, values, undefined))
        if out.dtype != np.bool_:
            raise ConfigError(f"check = {self.text!r}: is a number, not a condition (compare it)")
        n = next(iter(values.values())).shape[0]
        bad = np.zeros(n, dtype=bool)
        for mask in undefined:
            bad |= np.broadcast_to(mask, (n,))
        return np.broadcast_to(out, (n,)), bad

    def explain(self, values: Mapping[str, Array], i: int) -> list[str]:
        """What the first comparison of the check that is false at tick i compared: both
        sides' values, and inside ``abs(a - b)`` the two that differ (expected and seen)."""

        def at(node: ast.AST) -> float:
            with np.errstate(all="ignore"):
                out = np.asarray(self._eval(node, values, []))
            return float(out if out.ndim == 0 else out[i])

        for node in _conjuncts(self._tree):
            if not isinstance(node, ast.Compare) or len(node.ops) != 1 or at(node):
                continue
            left, right = node.left, node.comparators[0]
            sides = [left, right]
            inner = left.args[0] if isinstance(left, ast.Call) else None
            if isinstance(inner, ast.BinOp) and isinstance(inner.op, ast.Sub):
                sides = [inner.left, inner.right, right]
            return [
                f"{ast.unparse(n)} = {at(n):.6g}" for n in sides if not isinstance(n, ast.Constant)
            ]
        return []

    def _eval(self, node: ast.AST, v: Mapping[str, Array], undefined: list[AnyArray]) -> AnyArray:
        out = np.asarray(self._eval_node(node, v, undefined))
        if isinstance(node, ast.BinOp | ast.Call | ast.UnaryOp) and out.dtype != np.bool_:
            undefined.append(~np.isfinite(out))
        return out

    def _eval_node(
        self, node: ast.AST, v: Mapping[str, Array], undefined: list[AnyArray]
    ) -> AnyArray:
        if isinstance(node, ast.Name):
            return v[node.id]
        if isinstance(node, ast.Constant):
            return np.asarray(float(node.value))  # type: ignore[arg-type]  # checked: a number
        if isinstance(node, ast.Call):
            assert isinstance(node.func, ast.Name)
            return _FUNCTIONS[node.func.id](*(self._eval(a, v, undefined) for a in node.args))
        if isinstance(node, ast.UnaryOp):
            x = self._eval(node.operand, v, undefined)
            if isinstance(node.op, ast.Not):
                return np.logical_not(x)
            return -x if isinstance(node.op, ast.USub) else x
        if isinstance(node, ast.BinOp):
            return _ARITH[type(node.op)](
                self._eval(node.left, v, undefined), self._eval(node.right, v, undefined)
            )
        if isinstance(node, ast.BoolOp):
            parts = [self._eval(x, v, undefined) for x in node.values]
            join = np.logical_and if isinstance(node.op, ast.And) else np.logical_or
            out = parts[0]
            for p in parts[1:]:
                out = join(out, p)
            return out
        assert isinstance(node, ast.Compare)
        left = self._eval(node.left, v, undefined)
        result: AnyArray = np.asarray(True)
        for op, comparator in zip(node.ops, node.comparators, strict=True):
            right = self._eval(comparator, v, undefined)
            result = np.logical_and(result, _COMPARE[type(op)](left, right))
            left = right
        return result


def _conjuncts(node: ast.AST) -> Iterator[ast.AST]:
    """The parts of a check joined by ``and`` (the check itself if there are none)."""
    if isinstance(node, ast.BoolOp) and isinstance(node.op, ast.And):
        for part in node.values:
            yield from _conjuncts(part)
    else:
        yield node


@dataclass(frozen=True)
class Expectation:
    check: str = spec(doc="a condition over signals, e.g. mode == trn_emergency")
    kind: str = spec(default="always", doc="always | never | within")
    from_s: float = spec("s", ge=0, default=0.0)
    to_s: float | None = spec("s", gt=0, default=None, doc="always / never: the end (the run's)")
    within_s: float = spec("s", gt=0, default=0.05, doc="within: how soon after from_s")
    hold_s: float = spec("s", ge=0, default=0.0, doc="within: and true this long after")
    why: str = spec(default="", doc="where the requirement comes from")

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigError(f"kind = {self.kind!r}: must be one of {', '.join(KINDS)}")
        if self.to_s is not None and self.to_s <= self.from_s:
            raise ConfigError(f"to_s = {self.to_s}: must be > from_s ({self.from_s})")

    def describe(self) -> str:
        if self.kind == "within":
            hold = f", then for {self.hold_s:g} s" if self.hold_s else ""
            return f"{self.check} within {_ms(self.within_s)} of {self.from_s:g} s{hold}"
        end = f"{self.to_s:g} s" if self.to_s is not None else "the end"
        return f"{self.kind}: {self.check} from {self.from_s:g} s to {end}"


def _ms(seconds: float) -> str:
    return f"{seconds * 1000:.0f} ms" if seconds < 1 else f"{seconds:g} s"


def _value_text(name: str, value: float) -> str:
    if name == "mode" and value in Mode._value2member_map_:
        return f"mode = {Mode(int(value)).label}"
    if name == "fault" and math.isfinite(value) and Fault.from_code(int(value)) is not None:
        return f"fault = {Fault(int(value)).label}"
    return f"{name} = {value:.6g}"


def judge(exp: Expectation, check: Check, values: Mapping[str, Array], t: Array) -> str | None:
    """None if the expectation holds on this run, else what failed: the expectation, the
    value seen and when."""
    ok, undefined = check.evaluate_defined(values)

    def seen(i: int) -> str:
        """The values the check read at tick i, the mode and fault there, and what a false
        comparison compared (the expected value beside the seen one)."""
        shown = [n for n in check.names if n != "t" and np.ndim(values[n]) == 1]
        shown += [n for n in ("mode", "fault") if n in values and n not in shown]
        text = ", ".join(_value_text(n, float(values[n][i])) for n in shown)
        compared = check.explain(values, i)
        return text + (f" (compared: {'; '.join(compared)})" if compared else "")

    end = exp.from_s + exp.within_s + exp.hold_s if exp.kind == "within" else math.inf
    if exp.kind != "within" and exp.to_s is not None:
        end = exp.to_s
    span = _ticks(t, exp.from_s, end)
    if span.size and undefined[span].any():
        i = span[undefined[span]][0]
        return (
            f"{exp.describe()}: undefined at {t[i]:.2f} s (the check's arithmetic gives no "
            f"finite number there: a division by zero?): {seen(i)}"
        )

    if exp.kind == "within":
        window = _ticks(t, exp.from_s, exp.from_s + exp.within_s)
        if window.size == 0:
            return f"{exp.describe()}: the run ended at {t[-1]:.2f} s, before the window"
        hits = window[ok[window]]
        if hits.size == 0:
            last = window[-1]
            return f"{exp.describe()}: never true; at {t[last]:.2f} s {seen(last)}"
        first = t[hits[0]]
        if exp.hold_s:
            held = _ticks(t, first, first + exp.hold_s)
            bad = held[~ok[held]]
            if bad.size:
                i = bad[0]
                again = f"false again at {t[i]:.2f} s: {seen(i)}"
                return f"{exp.describe()}: true at {first:.2f} s, {again}"
            if first + exp.hold_s > t[-1] + EPS_S:
                return f"{exp.describe()}: true at {first:.2f} s, but the run ends first"
        return None
    window = _ticks(t, exp.from_s, exp.to_s if exp.to_s is not None else math.inf)
    if window.size == 0:
        return f"{exp.describe()}: no tick in the window (the run ends at {t[-1]:.2f} s)"
    if exp.to_s is not None and t[-1] < exp.to_s - EPS_S:
        return f"{exp.describe()}: the run ends at {t[-1]:.2f} s, before the window does"
    wrong = window[ok[window]] if exp.kind == "never" else window[~ok[window]]
    if wrong.size == 0:
        return None
    i = wrong[0]
    what = "true" if exp.kind == "never" else "false"
    return (
        f"{exp.describe()}: {what} at {t[i]:.2f} s ({wrong.size} of {window.size} ticks): {seen(i)}"
    )


def _ticks(t: Array, start: float, end: float) -> npt.NDArray[np.intp]:
    """The indices of the ticks in [start, end] (times on the 10 ms grid, with slack)."""
    return np.flatnonzero((t >= start - EPS_S) & (t <= end + EPS_S))
