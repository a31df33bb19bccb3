"""The dashboard benchmark's loop-timing budget: 10 % of the browser-less figure, or within cyclictest's
resolution (1 us) when both figures are below it."""

from wamrt.bench.dashboard import loop_unaffected


def test_ratio_budget() -> None:
    assert loop_unaffected(70.0, 76.9)
    assert not loop_unaffected(70.0, 78.0)


def test_sub_microsecond_figures_are_within_the_resolution() -> None:
    assert loop_unaffected(0.1, 0.5)  # a ratio of 5, but 0.4 us apart
    assert loop_unaffected(3.0, 3.9)
    assert not loop_unaffected(3.0, 4.5)
