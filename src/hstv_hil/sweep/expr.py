"""The sweep spec's expressions (``derive``, ``when``, ``constraint``): Python syntax over one
case's fields, nothing else. Names are the case's dotted field names (``soil.mu_y_max``,
``vehicle.body.mass_kg``, ``controller``, ``gear``); a ``vehicle.`` / ``soil.`` /
``controller.`` name the case does not set reads the case's file (its vehicle's mass when
the mass is not varied). Numbers, strings, ``+ - * / ** %``, comparisons, ``and or not``,
``x if c else y``, lists ``[a, b]`` (a scenario's channel), and ``min max abs sqrt exp log
round int float``. Compiled once (one line naming what does not parse), evaluated per
case."""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable
from typing import Any

from hstv_hil.config import ConfigError

FUNCTIONS: dict[str, Callable[..., Any]] = {
    "min": min,
    "max": max,
    "abs": abs,
    "sqrt": math.sqrt,
    "exp": math.exp,
    "log": math.log,
    "round": round,
    "int": int,
    "float": float,
}
_BINARY: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
    ast.Mod: operator.mod,
}
_COMPARE: dict[type, Callable[[Any, Any], bool]] = {
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
}
Lookup = Callable[[str], Any]


def dotted(node: ast.expr) -> str | None:
    """``a.b.c`` as written, or None when the node is not a (dotted) name."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        head = dotted(node.value)
        return None if head is None else f"{head}.{node.attr}"
    return None


class Expr:
    def __init__(self, text: str, where: str) -> None:
        self.text, self.where = text, where
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError as exc:
            raise ConfigError(f"{where}: {text!r}: not an expression ({exc.msg})") from None
        self._tree = tree.body
        self.names = sorted(self._check(self._tree))

    def _check(self, node: ast.expr) -> set[str]:
        """The dotted names it reads; a ConfigError on anything outside the language."""
        if (name := dotted(node)) is not None:
            return {name}
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float | str | bool):
            return set()
        children: list[ast.expr]
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            children = [node.left, node.right]
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd | ast.Not):
            children = [node.operand]
        elif isinstance(node, ast.BoolOp):
            children = list(node.values)
        elif isinstance(node, ast.Compare) and all(type(o) in _COMPARE for o in node.ops):
            children = [node.left, *node.comparators]
        elif isinstance(node, ast.IfExp):
            children = [node.test, node.body, node.orelse]
        elif isinstance(node, ast.List):
            children = list(node.elts)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Name)
            and node.func.id in FUNCTIONS
            and not node.keywords
        ):
            children = list(node.args)
        else:
            shown = ast.unparse(node)
            raise ConfigError(
                f"{self.where}: {self.text!r}: {shown!r} is not allowed (names, numbers, strings, "
                f"+ - * / ** %, comparisons, and / or / not, x if c else y, [lists], "
                f"{' '.join(FUNCTIONS)})"
            )
        return set().union(*(self._check(c) for c in children))

    def __call__(self, lookup: Lookup) -> Any:
        try:
            return self._eval(self._tree, lookup)
        except (ArithmeticError, ValueError, TypeError) as exc:
            raise ConfigError(f"{self.where}: {self.text!r}: {exc}") from None

    def _eval(self, node: ast.expr, get: Lookup) -> Any:
        if (name := dotted(node)) is not None:
            return get(name)
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.BinOp):
            return _BINARY[type(node.op)](self._eval(node.left, get), self._eval(node.right, get))
        if isinstance(node, ast.UnaryOp):
            value = self._eval(node.operand, get)
            return (
                not value
                if isinstance(node.op, ast.Not)
                else -value
                if isinstance(node.op, ast.USub)
                else +value
            )
        if isinstance(node, ast.BoolOp):
            values = (self._eval(v, get) for v in node.values)
            return all(values) if isinstance(node.op, ast.And) else any(values)
        if isinstance(node, ast.Compare):
            left = self._eval(node.left, get)
            for op, right_node in zip(node.ops, node.comparators, strict=True):
                right = self._eval(right_node, get)
                if not _COMPARE[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.IfExp):
            branch = node.body if self._eval(node.test, get) else node.orelse
            return self._eval(branch, get)
        if isinstance(node, ast.List):
            return [self._eval(e, get) for e in node.elts]
        assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
        return FUNCTIONS[node.func.id](*(self._eval(a, get) for a in node.args))
