"""The one percentile definition of the project's benchmarks and reports.

``percentile(values, q)`` is the sample at rank ``round(q (n - 1))`` of the sorted values (no
interpolation: every figure printed is a value that was measured). An empty input gives NaN.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence


def percentile_sorted(sorted_values: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0 <= q <= 1) of values already sorted ascending."""
    n = len(sorted_values)
    if n == 0:
        return math.nan
    return float(sorted_values[min(n - 1, max(0, int(q * (n - 1) + 0.5)))])


def percentile(values: Iterable[float], q: float) -> float:
    """The ``q`` quantile (0 <= q <= 1) of ``values``."""
    return percentile_sorted(sorted(values), q)


def percentiles(values: Iterable[float], qs: dict[str, float]) -> dict[str, float]:
    """``{name: percentile(values, q)}`` for each ``name, q`` of ``qs``, sorting once."""
    v = sorted(values)
    return {name: percentile_sorted(v, q) for name, q in qs.items()}
