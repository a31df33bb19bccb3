"""The first-order impedance ramp (0.2 s default) and its energy tank, on analytic cases."""

from __future__ import annotations

import math

from wamrt.control.impedance import ImpedanceParams
from wamrt.control.impedance_tuning import EnergyTank, ImpedanceRamp

START = ImpedanceParams()
STIFF = ImpedanceParams(K_d=(2000.0, 0.0, 0.0, 2000.0))


def test_the_ramp_follows_a_first_order_lag_and_ends_exactly_on_the_target() -> None:
    ramp = ImpedanceRamp(START, tau_s=0.2)
    ramp.set_target(STIFF)
    dt = 0.002
    for _ in range(100):  # one time constant
        ramp.update(dt)
    k = ramp.effective.K_d[0]
    expected = 2000.0 - 1800.0 * math.exp(-0.2 / 0.2)
    assert abs(k - expected) < 1e-6 * 2000.0
    for _ in range(2000):
        ramp.update(dt)
    assert ramp.effective == STIFF
    assert ramp.effective is STIFF  # at the target the ramp holds the target itself
    assert ramp.update(dt) is STIFF


def test_a_target_equal_to_the_effective_values_is_adopted_at_once() -> None:
    ramp = ImpedanceRamp(START, tau_s=0.2)
    same = ImpedanceParams()
    ramp.set_target(same)
    assert ramp.update(0.002) is same and ramp.effective is same


def test_an_empty_tank_refuses_a_stiffness_increase_and_keeps_the_stiffness() -> None:
    tank = EnergyTank(energy_j=0.0, max_j=1.0)
    ramp = ImpedanceRamp(START, tau_s=0.2, tank=tank)
    ramp.set_target(STIFF)
    for _ in range(50):
        ramp.update(0.002, x_err=(0.02, 0.0), xd_err=(0.0, 0.0))  # no motion: nothing flows into the tank
    assert ramp.effective.K_d == START.K_d
    assert tank.refused == 50 and tank.energy_j == 0.0
