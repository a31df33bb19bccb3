"""A pure-Python stand-in for the physics, for tests and the CAN-only emulator node.

Planar 2-link arm on WAM J2 (shoulder) and J4 (elbow): each joint is a damped double integrator
``I qdd = tau - b qd`` (no gravity, no coupling); J1 and J3 are held at their start value by the fixture.
Speeds use point links of length ``l1`` (shoulder -> elbow) and ``l2`` (elbow -> tool).
"""

from __future__ import annotations

import math

Vec4 = tuple[float, float, float, float]

HOME: Vec4 = (0.0, -2.0, 0.0, 3.13)
"""libbarrett's wam4 home pose (rad)."""


class FakePlant:
    """Double-integrator plant implementing :class:`~sim_backend.pucks.plant_port.PlantPort`."""

    def __init__(
        self,
        q0: Vec4 = HOME,
        inertia: tuple[float, float] = (0.3, 0.05),
        damping: tuple[float, float] = (0.5, 0.05),
        l1: float = 0.55,
        l2: float = 0.35,
    ) -> None:
        self.q = list(q0)
        self.qd = [0.0, 0.0, 0.0, 0.0]
        self.tau: Vec4 = (0.0, 0.0, 0.0, 0.0)
        self.inertia = inertia
        self.damping = damping
        self.l1 = l1
        self.l2 = l2
        self.t = 0.0

    def joint_positions(self, ahead: float = 0.0) -> Vec4:
        """True joint angles J1..J4 (rad), moved on by their rates for ``ahead`` s."""
        q, qd = self.q, self.qd
        return (q[0] + qd[0] * ahead, q[1] + qd[1] * ahead, q[2] + qd[2] * ahead, q[3] + qd[3] * ahead)

    def link_positions(self) -> Vec4:
        """The same angles: the fake's drive is rigid."""
        return self.joint_positions()

    def set_joint_torques(self, tau: Vec4, delay: float = 0.0) -> None:
        """Joint torques J1..J4 (N m), held until the next call (at once: the fake has no physics steps to
        weigh a ``delay`` over)."""
        self.tau = tau

    def elbow_and_tool_speed(self) -> tuple[float, float]:
        """Elbow and tool Cartesian speeds (m/s) of the planar J2/J4 chain."""
        w1 = self.qd[1]
        w2 = self.qd[1] + self.qd[3]
        a1 = self.q[1]
        a2 = self.q[1] + self.q[3]
        ve = abs(w1) * self.l1
        vx = self.l1 * math.cos(a1) * w1 + self.l2 * math.cos(a2) * w2
        vz = -self.l1 * math.sin(a1) * w1 - self.l2 * math.sin(a2) * w2
        return ve, math.hypot(vx, vz)

    def time(self) -> float:
        """Emulator time (s)."""
        return self.t

    def step(self, dt: float) -> None:
        """Advance by ``dt`` s (semi-implicit Euler, sub-stepped at <= 1 ms)."""
        n = max(1, math.ceil(dt / 0.001 - 1e-9))
        h = dt / n
        for _ in range(n):
            for j, k in ((1, 0), (3, 1)):
                qdd = (self.tau[j] - self.damping[k] * self.qd[j]) / self.inertia[k]
                self.qd[j] += qdd * h
                self.q[j] += self.qd[j] * h
        self.t += dt
