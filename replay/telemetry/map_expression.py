"""The arithmetic a channel map's ``scale`` and ``offset`` may be: numbers, ``pi`` and the map's named
``constants`` joined by ``+ - * /`` and brackets, evaluated from the parsed tree and nothing else (no calls, no
attributes, no powers), so that a map file can state a derived quantity without running code.
"""

from __future__ import annotations

import ast
import math
import operator

from replay.sheets.tables import real_number
from replay.telemetry.log_formats import TelemetryError

_OPERATORS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
MAX_EXPRESSION = 200
"""The longest ``scale``/``offset`` expression read, in characters."""


def map_number(where: str, value, constants: dict[str, float]) -> float:
    """``value``: a finite number, or an expression of numbers, ``pi`` and the map's ``[constants]`` joined by
    ``+ - * /`` and brackets (e.g. ``"2 * pi * wheel_radius_m / 60 / gear_ratio"``). Nothing else is evaluated:
    no names but those, no calls, no attributes, no powers."""
    if real_number(value) is not None:
        return float(value)
    names = {"pi": math.pi, **constants}
    expected = f"expected a number or an expression of numbers, + - * / and {', '.join(names)}"
    if not isinstance(value, str) or len(value) > MAX_EXPRESSION:
        raise TelemetryError(f"{where}: {expected}, got {value!r:.60}")

    def evaluate(node: ast.AST) -> float:
        if isinstance(node, ast.Constant) and real_number(node.value) is not None:
            return float(node.value)
        if isinstance(node, ast.Name) and node.id in names:
            return names[node.id]
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            return -evaluate(node.operand) if isinstance(node.op, ast.USub) else evaluate(node.operand)
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            return _OPERATORS[type(node.op)](evaluate(node.left), evaluate(node.right))
        raise TelemetryError(f"{where}: {expected}, got {ast.unparse(node)!r:.60} in {value!r:.60}")

    try:
        number = evaluate(ast.parse(value, mode="eval").body)
    except (SyntaxError, RecursionError, ZeroDivisionError, OverflowError) as err:
        raise TelemetryError(f"{where}: {expected}, got {value!r:.60} ({type(err).__name__})") from None
    if not math.isfinite(number):
        raise TelemetryError(f"{where}: {expected}, got {value!r:.60} = {number}")
    return number
