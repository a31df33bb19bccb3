"""How the pages print a figure: one formatting for every renderer of stored results (the README's tables,
the laws table, the fidelity table, the plant ablation), so that a page and its check agree to the digit."""

from __future__ import annotations

from collections.abc import Sequence


def pair(v: Sequence[float] | float, fmt: str = ".2f") -> str:
    """'a / b' for a pair (x / z, q1 / q2), 'a' for a scalar, each in ``fmt``."""
    if isinstance(v, int | float):
        return format(v, fmt)
    return " / ".join(format(x, fmt) for x in v)
