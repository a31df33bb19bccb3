"""The interface between the emulated pucks and the physics (PyBullet world or a test fake).

The pucks read true (unquantised) joint positions and Cartesian speeds and write joint torques; they never
see anything else of the plant. Joint order is the WAM's J1..J4 (the planar arm uses J2 and J4; J1 and J3
are held by the emulated fixture but their pucks exist and are driven).
"""

from __future__ import annotations

from typing import Protocol


class PlantPort(Protocol):
    """What the pucks need from the physics."""

    def joint_positions(self, ahead: float = 0.0) -> tuple[float, float, float, float]:
        """True joint angles J1..J4 (rad) as the motor encoders see them (the motor side of a cable drive),
        ``ahead`` s past the present instant."""
        ...

    def link_positions(self) -> tuple[float, float, float, float]:
        """True link angles J1..J4 (rad), as joint encoders see them."""
        ...

    def set_joint_torques(self, tau: tuple[float, float, float, float], delay: float = 0.0) -> None:
        """Joint torques J1..J4 (N m) from ``delay`` s past the present instant, held until the next call."""
        ...

    def elbow_and_tool_speed(self) -> tuple[float, float]:
        """Cartesian speeds of the elbow and of the 4-DOF end point (m/s)."""
        ...

    def time(self) -> float:
        """Emulator time (s)."""
        ...
