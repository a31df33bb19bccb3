"""The dashboard's telemetry buffer: fixed-size ring buffers of the plotted signals, filled from
``wam/<arm>/state`` (and the latest ``wam/<arm>/sim/truth``), read as a sliding time window.

Pure (numpy only, no Zenoh, no viser) so that it is unit-tested on its own. Thread-safe: Zenoh callbacks
append from their threads, the GUI thread reads windows.
"""

from __future__ import annotations

import io
import math
import threading
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from wamrt.wire.state import LAYOUT

# Plotted columns, in CSV order: flat names of the state's numbers (``wamrt.wire.state.LAYOUT.flatten``),
# the emulator's true force and the observer gains. ``t`` is the daemon's clock (s).
COLUMNS: tuple[str, ...] = (
    "t",
    "f_hat_x",
    "f_hat_z",
    "f_true_x",
    "f_true_z",
    "i_e_x",
    "i_e_z",
    "q1",
    "q2",
    "tau1",
    "tau2",
    "gain1",
    "gain2",
    "period_error_us_p99",
    "compute_us",
)
_IDX = {name: i for i, name in enumerate(COLUMNS)}


def _pair(v: Any) -> tuple[float, float]:
    """A 2-list from a payload as floats (NaN when missing or malformed)."""
    if isinstance(v, Sequence) and not isinstance(v, str) and len(v) >= 2:
        try:
            return float(v[0]), float(v[1])
        except (TypeError, ValueError):
            pass
    return math.nan, math.nan


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def observer_gain_pair(gains: Any) -> tuple[tuple[float, float], tuple[str, str]]:
    """Two scalar observer gains from the ``observer`` field (a dict of name -> number or list), with
    their labels: the first two scalars in key order (list entries are labelled ``name[i]``)."""
    values: list[float] = []
    labels: list[str] = []
    if isinstance(gains, Mapping):
        for k in gains:
            v = gains[k]
            if isinstance(v, list | tuple):
                for i, e in enumerate(v):
                    values.append(_num(e))
                    labels.append(f"{k}[{i}]")
            else:
                values.append(_num(v))
                labels.append(str(k))
            if len(values) >= 2:
                break
    while len(values) < 2:
        values.append(math.nan)
        labels.append("-")
    return (values[0], values[1]), (labels[0], labels[1])


class TelemetryStore:
    """Ring buffers of the plotted signals.

    ``capacity`` samples (default 60 s at 100 Hz); windows are taken by time (the last ``window_s``
    seconds before the newest sample).
    """

    def __init__(self, capacity: int = 6000) -> None:
        self.capacity = capacity
        self._buf = np.full((capacity, len(COLUMNS)), np.nan)
        self._n = 0  # samples ever written
        self._lock = threading.Lock()
        self.latest_state: dict[str, Any] | None = None
        self.latest_truth: dict[str, Any] | None = None
        self.gain_labels: tuple[str, str] = ("-", "-")
        self._last_gains: tuple[float, float] = (math.nan, math.nan)
        self.states_received = 0
        self.truth_received = 0
        self.last_state_wall = 0.0

    def __len__(self) -> int:
        return min(self._n, self.capacity)

    @property
    def total(self) -> int:
        """Samples ever appended."""
        return self._n

    def add_truth(self, truth: Mapping[str, Any]) -> None:
        """Keep the emulator's latest ground truth (sample-and-hold onto the next state sample)."""
        self.latest_truth = dict(truth)
        self.truth_received += 1

    def add_state(self, state: Mapping[str, Any], wall: float = 0.0) -> None:
        """Append one ``state`` sample (with the latest truth force)."""
        st = dict(state)
        flat = LAYOUT.flatten(st)  # every number of the message by its flat name (the declaration's)
        row = np.array([flat.get(name, math.nan) for name in COLUMNS])
        truth = self.latest_truth
        if truth is not None:
            row[3], row[4] = _pair(truth.get("f_contact"))
        obs = st.get("observer")
        if isinstance(obs, Mapping) and obs:
            (g1, g2), labels = observer_gain_pair(obs.get("gains", obs))
            self._last_gains = (g1, g2)
            self.gain_labels = labels
        row[11], row[12] = self._last_gains  # gains are published every few samples: hold them
        with self._lock:
            if not math.isnan(row[0]) and self._n > 0:
                last_t = self._buf[(self._n - 1) % self.capacity, 0]
                if row[0] < last_t - 1.0:  # the daemon restarted (new clock): start over
                    self._n = 0
                    self._buf[:] = np.nan
            self._buf[self._n % self.capacity] = row
            self._n += 1
            self.latest_state = st
            self.states_received += 1
            self.last_state_wall = wall

    def window(self, window_s: float = 5.0) -> np.ndarray:
        """The samples of the last ``window_s`` seconds, oldest first, shape (n, len(COLUMNS)) (a copy)."""
        with self._lock:
            n = min(self._n, self.capacity)
            if n == 0:
                return np.empty((0, len(COLUMNS)))
            end = self._n % self.capacity
            if self._n <= self.capacity:
                data = self._buf[:n].copy()
            else:
                data = np.concatenate((self._buf[end:], self._buf[:end]))
        t = data[:, 0]
        t_end = t[-1]
        if math.isnan(t_end):
            return data
        return data[t >= t_end - window_s]

    @staticmethod
    def to_csv(data: np.ndarray, gain_labels: tuple[str, str] = ("gain1", "gain2")) -> str:
        """A window as CSV text (header row, one sample a row, empty cells for missing values)."""
        header = [*COLUMNS]
        header[_IDX["gain1"]] = f"observer_{gain_labels[0]}"
        header[_IDX["gain2"]] = f"observer_{gain_labels[1]}"
        out = io.StringIO()
        out.write(",".join(header) + "\n")
        for row in data:
            out.write(",".join("" if math.isnan(v) else repr(float(v)) for v in row) + "\n")
        return out.getvalue()


def column(data: np.ndarray, name: str) -> np.ndarray:
    """One column of a window."""
    return np.ascontiguousarray(data[:, _IDX[name]])
