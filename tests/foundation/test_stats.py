"""The project's one percentile: a measured sample, nearest rank on the (n - 1) scale, NaN when empty."""

from __future__ import annotations

import math

from wamrt.stats import percentile, percentile_sorted, percentiles


def test_percentile_is_a_measured_sample_at_the_nearest_rank() -> None:
    values = [float(v) for v in range(101)]  # 0 .. 100
    assert percentile(values, 0.5) == 50.0
    assert percentile(values, 0.99) == 99.0
    assert percentile(values, 1.0) == 100.0
    assert percentile(values, 0.0) == 0.0
    # four samples: rank round(0.5 * 3) = 2 (no interpolation between 2 and 3)
    assert percentile([4.0, 1.0, 3.0, 2.0], 0.5) == 3.0
    assert percentile([7.0], 0.99) == 7.0


def test_empty_is_nan_and_the_dict_form_sorts_once() -> None:
    assert math.isnan(percentile([], 0.5))
    assert math.isnan(percentile_sorted([], 0.99))
    out = percentiles([3.0, 1.0, 2.0], {"p50": 0.5, "max": 1.0})
    assert out == {"p50": 2.0, "max": 3.0}
