"""Live impedance tuning: a request's new target, first-order ramping of M_d, B_d, K_d toward their targets,
and an optional energy tank (Ferraguti et al. 2013) that refuses stiffness increases it cannot pay for.

Units: M_d kg, B_d N s/m, K_d N/m (2x2 row-major over world x-z), energies J, times s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from wamrt.control.impedance import ImpedanceParams
from wamrt.impedance_rules import NAMES, ImpedanceBounds, ImpedanceRuleError, parse_matrix
from wamrt.model.linalg2 import Mat2, Vec2


def validate_request(
    request: Mapping[str, Any], current: ImpedanceParams, bounds: ImpedanceBounds
) -> ImpedanceParams:
    """The new target impedance for a request holding any subset of M_d, B_d, K_d (``wamrt.impedance_rules``
    forms and rules, within ``bounds``); raises ImpedanceRuleError with a reason (and changes nothing)
    otherwise."""
    unknown = set(request) - set(NAMES)
    if unknown:
        raise ImpedanceRuleError(f"unknown field(s): {', '.join(sorted(map(str, unknown)))}")
    if not request:
        raise ImpedanceRuleError("nothing to set: give at least one of M_d, B_d, K_d")
    new = {name: getattr(current, name) for name in NAMES}
    for name in sorted(request):
        new[name] = parse_matrix(name, request[name], bounds)
    return ImpedanceParams(new["M_d"], new["B_d"], new["K_d"])


@dataclass
class EnergyTank:
    """Energy budget for stiffness increases. Damping dissipation fills it (up to ``max_j``); raising K_d by
    dK while the tool is displaced by e from the reference costs 0.5 e^T dK e. Lowering K_d returns energy."""

    energy_j: float = 2.0
    max_j: float = 5.0
    min_j: float = 0.0
    refused: int = 0

    def fill(self, xd_err: Vec2, B_d: Mat2, dt: float) -> None:
        """Add the power dissipated by B_d at velocity error xd_err (m/s) over dt (s)."""
        bx = (B_d[0] * xd_err[0] + B_d[1] * xd_err[1], B_d[2] * xd_err[0] + B_d[3] * xd_err[1])
        p = max(0.0, xd_err[0] * bx[0] + xd_err[1] * bx[1])
        self.energy_j = min(self.max_j, self.energy_j + p * dt)

    def pay(self, x_err: Vec2, dK: Mat2) -> bool:
        """Try to pay for stiffness change dK at position error x_err (m); False (and nothing taken) when
        the tank cannot afford it."""
        e0, e1 = x_err
        cost = 0.5 * (e0 * (dK[0] * e0 + dK[1] * e1) + e1 * (dK[2] * e0 + dK[3] * e1))
        if cost > 0.0 and self.energy_j - cost < self.min_j:
            self.refused += 1
            return False
        self.energy_j = min(self.max_j, self.energy_j - cost)
        return True


class ImpedanceRamp:
    """First-order ramp of the effective impedance toward the target (time constant ``tau_s``)."""

    def __init__(self, initial: ImpedanceParams, tau_s: float = 0.2, tank: EnergyTank | None = None) -> None:
        if not (tau_s >= 0.0 and math.isfinite(tau_s)):
            raise ValueError(f"ramp time constant must be >= 0, got {tau_s}")
        self.target = initial
        self.effective = initial
        self.tau_s = tau_s
        self.tank = tank

    def set_target(self, target: ImpedanceParams) -> None:
        self.target = target

    def snap(self) -> None:
        """Jump to the target (e.g. while the arm is idle)."""
        self.effective = self.target

    def update(self, dt: float, x_err: Vec2 = (0.0, 0.0), xd_err: Vec2 = (0.0, 0.0)) -> ImpedanceParams:
        """Advance the ramp by dt (s); x_err, xd_err (m, m/s) feed the energy tank."""
        eff, tgt = self.effective, self.target
        if eff is not tgt and eff == tgt:
            # Arrived (or set to what it already was): share the target object, so that every later cycle
            # compares identities and not the dataclass fields (whose generated __eq__ is interpreted).
            self.effective = eff = tgt
        if eff is tgt:
            if self.tank is not None:
                self.tank.fill(xd_err, eff.B_d, dt)
            return eff
        a = 1.0 if self.tau_s == 0.0 else 1.0 - math.exp(-dt / self.tau_s)

        def step(e: Mat2, t: Mat2) -> Mat2:
            out = (
                e[0] + a * (t[0] - e[0]),
                e[1] + a * (t[1] - e[1]),
                e[2] + a * (t[2] - e[2]),
                e[3] + a * (t[3] - e[3]),
            )
            # Snap when within a part per million, so the ramp ends exactly on the target.
            if all(abs(o - x) <= 1e-6 * max(1.0, abs(x)) for o, x in zip(out, t, strict=True)):
                return t
            return out

        k_new = step(eff.K_d, tgt.K_d)
        if self.tank is not None:
            self.tank.fill(xd_err, eff.B_d, dt)
            dK = (k_new[0] - eff.K_d[0], k_new[1] - eff.K_d[1], k_new[2] - eff.K_d[2], k_new[3] - eff.K_d[3])
            if not self.tank.pay(x_err, dK):
                k_new = eff.K_d
        self.effective = ImpedanceParams(step(eff.M_d, tgt.M_d), step(eff.B_d, tgt.B_d), k_new)
        return self.effective
