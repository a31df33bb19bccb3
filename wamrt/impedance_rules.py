"""The rules an impedance matrix obeys wherever it is typed: a configuration or scenario file's
``[impedance]``, an operator's ``set_impedance`` request (RPC, dashboard), a test.

A matrix is given as ``[x, z]`` (diagonal), ``[a, b, c, d]`` (row-major 2x2) or ``[[a, b], [c, d]]``, every
entry a finite number, and is world x-z. It must be symmetric; M_d (kg) positive definite with its smallest
eigenvalue at least ``M_D_FLOOR``; B_d (N s/m) and K_d (N/m) positive semi-definite. An operator's request is
held to ``ImpedanceBounds`` too (``[impedance_limits]``): every eigenvalue within ``bounds.range(name)``.

This module is the one place these rules are written: ``wamrt.config`` (the files), ``wamrt.api.payloads``
(the request's shape), ``wamrt.control.impedance_tuning`` (the request against the bounds) and the
dashboard's input ranges all call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

Matrix = tuple[float, float, float, float]
"""A 2x2 matrix, row-major."""

NAMES = ("M_d", "B_d", "K_d")
UNITS = {"M_d": "kg", "B_d": "N s/m", "K_d": "N/m"}
M_D_FLOOR = 0.05
"""The smallest eigenvalue any M_d may have, kg (the controllers invert it)."""


class ImpedanceRuleError(ValueError):
    """A matrix that breaks a rule; the message names the matrix and the rule."""


@dataclass(frozen=True, slots=True)
class ImpedanceBounds:
    """The eigenvalue ranges an operator's request must stay within (``[impedance_limits]``)."""

    M_d_min: float = 0.1
    M_d_max: float = 50.0
    B_d_max: float = 2000.0
    K_d_max: float = 5000.0

    def range(self, name: str) -> tuple[float, float]:
        """(lowest, highest) eigenvalue allowed for ``name`` (M_d kg, B_d N s/m, K_d N/m)."""
        if name == "M_d":
            return (self.M_d_min, self.M_d_max)
        return (0.0, self.B_d_max if name == "B_d" else self.K_d_max)


def json_type(v: Any) -> str:
    """What kind of JSON value ``v`` is, as an error message says it ('a number', 'an array', ...)."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int | float):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list | tuple):
        return "an array"
    return "an object"


def _number(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ImpedanceRuleError(f"{name}: entries must be numbers, got {json_type(v)}")
    try:
        f = float(v)
    except OverflowError:
        raise ImpedanceRuleError(f"{name}: entries must be finite numbers, got a huge integer") from None
    if not math.isfinite(f):
        raise ImpedanceRuleError(f"{name}: entries must be finite numbers")
    return f


def as_matrix(name: str, value: Any) -> Matrix:
    """``value`` in one of the three accepted forms as a row-major matrix of finite floats."""
    pair = isinstance(value, list | tuple) and len(value) == 2
    if pair and all(isinstance(r, list | tuple) for r in value):
        if not all(len(r) == 2 for r in value):
            raise ImpedanceRuleError(f"{name}: a 2x2 matrix needs two rows of two numbers")
        flat = [value[0][0], value[0][1], value[1][0], value[1][1]]
    elif pair:
        flat = [value[0], 0.0, 0.0, value[1]]
    elif isinstance(value, list | tuple) and len(value) == 4:
        flat = list(value)
    else:
        raise ImpedanceRuleError(
            f"{name}: expected [x, z], [[a, b], [c, d]] or 4 numbers, got {json_type(value)}"
        )
    a, b, c, d = (_number(name, v) for v in flat)
    return (a, b, c, d)


def eigenvalues(m: Matrix) -> tuple[float, float]:
    """(smallest, largest) eigenvalue of a symmetric matrix."""
    tr = m[0] + m[3]
    det = m[0] * m[3] - m[1] * m[2]
    disc = math.sqrt(max(0.0, tr * tr / 4.0 - det))
    return tr / 2.0 - disc, tr / 2.0 + disc


def check_matrix(name: str, m: Matrix, bounds: ImpedanceBounds | None = None) -> Matrix:
    """``m`` if it obeys the rules for ``name`` (and ``bounds`` when given), else ImpedanceRuleError."""
    if name not in NAMES:
        raise ImpedanceRuleError(f"unknown impedance matrix {name!r} (known: {', '.join(NAMES)})")
    if abs(m[1] - m[2]) > 1e-9 * max(1.0, abs(m[1]), abs(m[2])):
        raise ImpedanceRuleError(f"{name}: must be symmetric")
    lo, hi = eigenvalues(m)
    unit = UNITS[name]
    floor = M_D_FLOOR if name == "M_d" else 0.0
    if lo < floor:
        raise ImpedanceRuleError(f"{name}: smallest eigenvalue must be >= {floor:g} {unit}, got {lo:.6g}")
    if bounds is not None:
        b_lo, b_hi = bounds.range(name)
        if lo < b_lo:
            raise ImpedanceRuleError(f"{name}: must be at least {b_lo:g} {unit}, got {lo:.6g}")
        if hi > b_hi:
            raise ImpedanceRuleError(f"{name}: must be at most {b_hi:g} {unit}, got {hi:.6g}")
    return m


def parse_matrix(name: str, value: Any, bounds: ImpedanceBounds | None = None) -> Matrix:
    """``as_matrix`` then ``check_matrix``."""
    return check_matrix(name, as_matrix(name, value), bounds)
