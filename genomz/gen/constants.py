"""Constant expressions (``const long n = 1 << 4;``, array sizes, initializers), evaluated
within C's bounds: every value an integer of some IDL type (``-2^63`` to ``2^64 - 1``) or a
finite double. A division by zero, a shift out of 0..64, a value out of range or arithmetic on
a string is an error naming the expression, never a huge number held or an ``inf``.
"""

from __future__ import annotations

import math
from typing import Any

from genomz.excerpt import excerpt
from genomz.gen import tree as t

__all__ = ["INT_MIN", "INT_MAX", "apply", "show"]

INT_MIN = -2**63
"""The smallest value of an IDL integer (``long long``)."""
INT_MAX = 2**64 - 1
"""The largest value of an IDL integer (``unsigned long long``)."""
MAX_SHIFT = 64

_BINARY = {
    "+": lambda a, b: a + b, "-": lambda a, b: a - b, "*": lambda a, b: a * b,
    "/": lambda a, b: a // b if isinstance(a, int) and isinstance(b, int) else a / b,
    "%": lambda a, b: a % b, "|": lambda a, b: a | b, "^": lambda a, b: a ^ b, "&": lambda a, b: a & b,
    ">>": lambda a, b: a >> b, "<<": lambda a, b: a << b,
}
_INTEGER_ONLY = frozenset({"|", "^", "&", ">>", "<<", "%", "~"})


def apply(op: str, args: list, expr: t.Expr) -> Any:
    """``op`` applied to the values ``args`` of ``expr``'s operands; :class:`GenError`
    (status 1, no position: the caller gives it) when C would not have a value for it."""
    if not all(_is_number(a, integer=op in _INTEGER_ONLY) for a in args):
        raise _invalid(expr, "arithmetic on a value that is not a number")
    if op in ("/", "%") and args[1] == 0:
        raise _invalid(expr, "integer division or modulo by zero" if isinstance(args[1], int) else "division by zero")
    if op in ("<<", ">>") and not 0 <= args[1] <= MAX_SHIFT:
        raise _invalid(expr, f"shift by {args[1]}, not 0 to {MAX_SHIFT}")
    if op == "neg":
        result = -args[0]
    elif op == "~":
        result = ~args[0]
    else:
        result = _BINARY[op](*args)
    return _in_range(result, expr)


def _is_number(value: Any, integer: bool) -> bool:
    return isinstance(value, int) or (not integer and isinstance(value, float))


def _in_range(value: Any, expr: t.Expr) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        raise _invalid(expr, "out of the range of a double")
    if isinstance(value, int) and not INT_MIN <= value <= INT_MAX:
        raise _invalid(expr, "out of the range of integers, -2^63 to 2^64-1")
    return value


def _invalid(expr: t.Expr, why: str) -> t.GenError:
    return t.GenError(None, f"invalid constant expression ({why}) in {show(expr)}")


def show(expr: Any) -> str:
    """``expr`` written back as a short C expression (``1<<100000``, ``(n+1)*2``)."""
    return excerpt(_written(expr))


def _written(expr: Any) -> str:
    if isinstance(expr, str):
        return f'"{expr}"'
    kind = expr[0]
    if kind in ("int", "float"):
        return repr(expr[1])
    if kind == "bool":
        return "TRUE" if expr[1] else "FALSE"
    if kind == "char":
        return repr(expr[1])
    if kind == "name":
        return expr[1]
    if kind in ("neg", "~"):
        return ("-" if kind == "neg" else "~") + _operand(expr[1])
    return f"{_operand(expr[1])}{kind}{_operand(expr[2])}"


def _operand(expr: Any) -> str:
    text = _written(expr)
    return f"({text})" if isinstance(expr, tuple) and len(expr) == 3 and expr[0] != "name" else text
