"""Gravity compensation: tau = G(q) of the nominal model (N m); the arm floats and can be moved by hand."""

from __future__ import annotations

from wamrt.control.base import ControlInput
from wamrt.control.settings import GravitySettings
from wamrt.model.linalg2 import Vec2


class GravityController:
    """tau = G(q) (+ dtau if enabled)."""

    name = "gravity"
    s: Vec2 = (0.0, 0.0)
    """No sliding variable (``Controller.s``)."""

    def __init__(self, settings: GravitySettings | None = None) -> None:
        self.settings = settings or GravitySettings()

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Stateless."""

    def update(self, inp: ControlInput) -> Vec2:
        g = inp.terms.G
        if self.settings.add_compensator:
            return (g[0] + inp.dtau[0], g[1] + inp.dtau[1])
        return g

    def deactivate(self) -> None:
        """Stateless."""
