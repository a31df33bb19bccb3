"""The force-estimate error's honest yardsticks: against each axis's own contact force and the steady normal
force over the settled contact, not the first impact's peak."""

from __future__ import annotations

import numpy as np
import pytest

from wamrt.experiment.metrics import FORCE_SETTLE_S, force_yardsticks


def test_the_error_is_measured_against_each_axis_own_force_and_the_steady_normal_force() -> None:
    t = np.arange(0.0, 6.0, 0.002)
    f = np.zeros((t.size, 2))
    on = t >= 1.0
    f[on, 0] = -4.0  # a steady push along the normal (x)
    f[on, 1] = 0.5 * np.sin(2.0 * np.pi * t[on])  # sliding friction along z, RMS 0.354 N
    f[(t >= 1.0) & (t < 1.1), 0] = -12.0  # the impact: inside the settle window, not in the yardsticks
    y = force_yardsticks(f, [0.4, 0.2], t, 1.0)
    assert y["force_normal_steady"] == pytest.approx(4.0)
    assert y["force_rms_settled"][0] == pytest.approx(4.0, rel=1e-9)
    assert y["force_rms_settled"][1] == pytest.approx(0.5 / np.sqrt(2.0), rel=1e-2)
    assert y["force_estimate_rms_error_pct_of_axis_force"] == pytest.approx([10.0, 56.6], rel=1e-2)
    assert y["force_estimate_rms_error_pct_of_normal_force"] == pytest.approx([10.0, 5.0])
    assert FORCE_SETTLE_S > 0.1  # the impact lies inside the window the yardsticks leave out
    assert all(v is None for v in force_yardsticks(f, [0.4, 0.2], t, None).values())
