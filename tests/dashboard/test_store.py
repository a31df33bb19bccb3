"""The dashboard's telemetry buffer: windows by time, truth sample-and-hold, gains, CSV."""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from dashboard.store import COLUMNS, TelemetryStore, column, observer_gain_pair


def _state(t: float, **kw: object) -> dict[str, object]:
    st: dict[str, object] = {
        "t": t,
        "f_hat": [-10.0 * t, 1.0],
        "i_e": [0.1, -0.1],
        "q": [-1.0, 1.5],
        "tau": [2.0, 1.0],
        "loop": {"period_error_us_p99": 30.0, "compute_us": 100.0},
    }
    st.update(kw)
    return st


def test_window_is_the_last_seconds_oldest_first() -> None:
    s = TelemetryStore(capacity=1000)
    for k in range(800):
        s.add_state(_state(k * 0.01))
    w = s.window(5.0)
    t = column(w, "t")
    assert len(w) == 501
    assert t[0] == np.float64(299 * 0.01) or math.isclose(t[0], 2.99)
    assert np.all(np.diff(t) > 0)
    assert math.isclose(t[-1], 7.99)


def test_ring_wraps_and_stays_ordered() -> None:
    s = TelemetryStore(capacity=100)
    for k in range(350):
        s.add_state(_state(k * 0.01))
    w = s.window(60.0)
    assert len(w) == 100
    assert np.all(np.diff(column(w, "t")) > 0)
    assert math.isclose(column(w, "t")[-1], 3.49)


def test_truth_is_held_onto_state_samples_and_missing_values_are_nan() -> None:
    s = TelemetryStore()
    s.add_state(_state(0.0))
    s.add_truth({"t": 5.0, "f_contact": [-3.0, 0.5]})
    s.add_state(_state(0.01, tau="bad"))
    w = s.window()
    assert math.isnan(column(w, "f_true_x")[0])
    assert column(w, "f_true_x")[1] == -3.0
    assert math.isnan(column(w, "tau1")[1])


def test_gains_are_held_between_publications() -> None:
    s = TelemetryStore()
    s.add_state(_state(0.0, observer={"gains": {"k1": 4.0, "k2": [1.0, 2.0]}}))
    s.add_state(_state(0.01, observer={}))
    w = s.window()
    assert list(column(w, "gain1")) == [4.0, 4.0]
    assert list(column(w, "gain2")) == [1.0, 1.0]
    assert s.gain_labels == ("k1", "k2[0]")
    assert observer_gain_pair({"a": [1, 2, 3]})[1] == ("a[0]", "a[1]")


def test_daemon_restart_starts_a_new_buffer() -> None:
    s = TelemetryStore()
    for k in range(100):
        s.add_state(_state(100.0 + k * 0.01))
    s.add_state(_state(0.5))
    assert len(s.window(60.0)) == 1


def test_csv_has_a_header_and_one_row_per_sample() -> None:
    s = TelemetryStore()
    for k in range(10):
        s.add_state(_state(k * 0.01))
    text = TelemetryStore.to_csv(s.window(), ("k1", "k2"))
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0][0] == "t" and "observer_k1" in rows[0] and len(rows[0]) == len(COLUMNS)
    assert len(rows) == 11
    assert float(rows[-1][0]) == 0.09
    assert rows[1][COLUMNS.index("f_true_x")] == ""
