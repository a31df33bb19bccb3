"""Idle: zero joint torque (N m); the brakes or the fixture hold the arm."""

from __future__ import annotations

from wamrt.control.base import ControlInput
from wamrt.control.settings import IdleSettings
from wamrt.model.linalg2 import Vec2


class IdleController:
    """tau = 0."""

    name = "idle"
    s: Vec2 = (0.0, 0.0)
    """No sliding variable (``Controller.s``)."""

    def __init__(self, settings: IdleSettings | None = None) -> None:
        self.settings = settings or IdleSettings()

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Stateless."""

    def update(self, inp: ControlInput) -> Vec2:
        return (0.0, 0.0)

    def deactivate(self) -> None:
        """Stateless."""
