"""Baselines: finite-difference velocity (libbarrett) and the generalized-momentum observer."""

from __future__ import annotations

import math

import pytest

from wamrt.bench.estimation import RAMP_Q0, RAMP_QD, ModelPlant, force_recovery_run
from wamrt.estimation.base import Observer, ObserverOutput
from wamrt.estimation.finite_difference import FiniteDifferenceObserver, TustinLowPass
from wamrt.estimation.momentum_observer import MomentumObserver
from wamrt.estimation.settings import FdSettings, GmoSettings
from wamrt.model import TRUE_PARAMS, PlanarWamModel
from wamrt.model.linalg2 import Vec2

MODEL = PlanarWamModel.from_params(TRUE_PARAMS)


class PlantVelocity:
    """Test probe: the plant's true joint rates as a velocity source."""

    name = "truth"

    def __init__(self, plant: ModelPlant) -> None:
        self.plant = plant

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        pass

    def update(self, q_meas: Vec2, tau: Vec2, dt: float, dtau: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        return ObserverOutput(self.plant.qd, (0.0, 0.0), (0.0, 0.0), q_meas)

    def gains(self) -> dict[str, list[float]]:
        return {}


def test_tustin_lowpass_step_and_dc() -> None:
    """Step response of w/(s+w) at w = 180 rad/s, 1 kHz: y(t) ~ 1 - exp(-w t); DC gain exactly 1."""
    f = TustinLowPass(180.0)
    f.reset((0.0, 0.0))
    h = 1e-3
    y = (0.0, 0.0)
    for k in range(1, 51):
        y = f.update((1.0, 2.0), h)
        if k in (5, 10, 20):
            # Tustin behaves like the continuous filter delayed by h / 2
            assert y[0] == pytest.approx(1.0 - math.exp(-180.0 * (k - 0.5) * h), abs=0.01)
    assert y[0] == pytest.approx(1.0, abs=1e-3)
    assert y[1] == pytest.approx(2.0, abs=2e-3)


def test_fd_velocity_on_a_ramp_and_a_sine() -> None:
    obs: Observer = FiniteDifferenceObserver()
    obs.reset((0.0, 0.0))
    h = 2e-3
    out = obs.update((0.0, 0.0), (0.0, 0.0), h)
    for k in range(1, 501):
        t = k * h
        out = obs.update((0.3 * t, math.sin(5.0 * t)), (0.0, 0.0), h)
    assert out.qd_hat[0] == pytest.approx(0.3, abs=1e-9)
    # sine at 5 rad/s: gain ~1, phase lag atan(5/180) + h/2 * 5 -> error ~ 5 * (1/180 + 1e-3) * 5 rad/s
    assert abs(out.qd_hat[1] - 5.0 * math.cos(5.0 * 1.0)) < 0.2
    assert out.f_ext_hat == (0.0, 0.0)


def test_fd_settings_validated() -> None:
    with pytest.raises(ValueError):
        FiniteDifferenceObserver(FdSettings(cutoff=0.0))


@pytest.mark.parametrize("k_o", [50.0, 20.0])
def test_gmo_first_order_response_to_a_force_step(k_o: float) -> None:
    """With exact joint rates, the GMO's force estimate after a step is F (1 - exp(-K_O t))."""
    plant = ModelPlant(MODEL, RAMP_Q0, RAMP_QD)
    obs = MomentumObserver(MODEL, PlantVelocity(plant), GmoSettings(K_O=(k_o, k_o)))
    f, t_on = (8.0, -6.0), 0.1
    rows = force_recovery_run(obs, f_ext=f, T=t_on + 5.0 / k_o, f_on=t_on, plant=plant)
    worst = 0.0
    t63 = math.inf
    h = 1.0 / 500.0
    t_start = next(r[0] for r in rows if r[1] != (0.0, 0.0)) - h  # the force acts from this sample on
    for t, fe, fh, _, _ in rows:
        if fe == (0.0, 0.0):
            assert math.hypot(*fh) < 0.05
            continue
        k = 1.0 - math.exp(-k_o * (t - t_start))
        worst = max(worst, math.hypot(fh[0] - k * fe[0], fh[1] - k * fe[1]))
        if t63 == math.inf and fh[0] >= (1.0 - math.exp(-1.0)) * fe[0]:
            t63 = t - t_start
    assert worst < 0.03 * 10.0
    assert t63 == pytest.approx(1.0 / k_o, abs=0.003)


def test_gmo_with_fd_velocity_settles_to_the_force() -> None:
    """The practical baseline (FD velocity, quantised encoders) settles to F within 5 %."""
    obs = MomentumObserver(MODEL, FiniteDifferenceObserver())
    rows = force_recovery_run(obs, f_ext=(8.0, -6.0), T=0.5, quantised=True, f_on=0.1)
    tail = [r for r in rows if r[0] > 0.3]
    mean = (sum(r[2][0] for r in tail) / len(tail), sum(r[2][1] for r in tail) / len(tail))
    assert mean == pytest.approx((8.0, -6.0), abs=0.5)


def test_gmo_settings_validated() -> None:
    with pytest.raises(ValueError, match="K_O"):
        MomentumObserver(MODEL, FiniteDifferenceObserver(), GmoSettings(K_O=(0.0, 50.0)))
