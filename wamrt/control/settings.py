"""The controllers' settings types (``[controller.<name>]`` tables), read by :func:`wamrt.settings.load`.

Interpreted, not compiled (``wamrt.native``): mypyc would strip the annotations msgspec reads. The compiled
controllers copy the numbers they use every cycle into their own attributes at construction.
"""

from __future__ import annotations

from typing import Literal

from wamrt.settings import ConfigError, Settings

Switching = Literal["sign", "boundary", "implicit"]


class SmcImpedanceSettings(Settings, frozen=True):
    """Settings of the sliding-mode impedance controller (``[controller.smc]``)."""

    K_g: tuple[float, float] = (10.0, 10.0)
    """Switching gain per world axis (x, z), m/s^2."""
    switching: Switching = "implicit"
    boundary_layer: float = 0.005
    """Half-width phi of the boundary layer (``boundary`` variant), m/s."""
    horizon: float = 5.0
    """Periods in which the implicit variant removes s (>= 1; 1 is the exact implicit Euler step). With
    estimated velocities s carries estimator noise, and removing it in one period (a 500 1/s gain at
    500 Hz) passes that noise to the torque: measured on the paper scenario, horizon 5 gives RMS I_e
    0.75 / 1.17 N and chattering 0.08 / 0.08 N m, against 0.87 / 3.42 N and 0.37 / 0.17 N m at horizon 1."""
    friction: bool = True
    """Include the nominal joint friction in H."""
    s_limit: float = 1.0
    """Anti-windup bound on |s| per axis, m/s."""
    observer_injection: bool = False
    """Also cancel the observer's injection terms, as the paper's Eq. (29) does: s is built on the
    observer's rate estimate, whose derivative carries the observer's own correction (its injection,
    ``ObserverOutput.injection``) beside the model's acceleration; subtracting it from the commanded
    acceleration makes s' = -K_g sw(s) hold along the observer's dynamics. Off by default (the project's
    law drops the terms: see the laws table in the results)."""

    def __post_init__(self) -> None:
        if self.K_g[0] < 0.0 or self.K_g[1] < 0.0:
            raise ConfigError(f"controller.smc.K_g: must be >= 0, got {self.K_g}")
        if self.boundary_layer <= 0.0:
            raise ConfigError(f"controller.smc.boundary_layer: must be > 0, got {self.boundary_layer}")
        if self.horizon < 1.0:
            raise ConfigError(f"controller.smc.horizon: must be >= 1, got {self.horizon}")
        if self.s_limit <= 0.0:
            raise ConfigError(f"controller.smc.s_limit: must be > 0, got {self.s_limit}")


class IdImpedanceSettings(Settings, frozen=True):
    """Settings of the inverse-dynamics impedance controller (``[controller.id]``)."""

    friction: bool = True
    """Include the nominal joint friction."""


class PositionSettings(Settings, frozen=True):
    """Settings of the position controller (``[controller.position]``)."""

    K_p: tuple[float, float] = (900.0, 900.0)
    """Position gain per world axis, 1/s^2."""
    K_D: tuple[float, float] = (60.0, 60.0)
    """Velocity gain per world axis, 1/s."""
    cancel_force: bool = True
    """Cancel the estimated external force (the paper's control group)."""
    friction: bool = True

    def __post_init__(self) -> None:
        if min(self.K_p) < 0.0 or min(self.K_D) < 0.0:
            raise ConfigError(f"controller.position: gains must be >= 0, got K_p={self.K_p}, K_D={self.K_D}")


class GravitySettings(Settings, frozen=True):
    """Settings of the gravity compensator (``[controller.gravity]``)."""

    add_compensator: bool = False
    """Also add the neural compensator's dtau (it includes friction, so off by default)."""


class IdleSettings(Settings, frozen=True):
    """The idle controller has no settings (``[controller.idle]`` must be empty)."""


class JointMoveSettings(Settings, frozen=True):
    """Settings of the joint-space move (``[controller.move]``), per planar joint (q1 = WAM J2, q2 = J4)."""

    K_p: tuple[float, float] = (200.0, 60.0)
    """Stiffness, N m/rad (libbarrett's WAM defaults are 2500 / 500: these are softer, for people nearby)."""
    K_d: tuple[float, float] = (20.0, 3.0)
    """Damping, N m s/rad (damping ratio about 0.5 / 1 with the WAM's inertias)."""
    friction: bool = True
    """Compensate the nominal joint friction."""
    friction_band: float = 0.01
    """Rate of w over which the dry-friction compensation ramps through zero, rad/s."""
    friction_lambda: float = 20.0
    """Weight of the position error in w, 1/s."""

    def __post_init__(self) -> None:
        if min(self.K_p) < 0.0 or min(self.K_d) < 0.0:
            raise ConfigError(f"controller.move: gains must be >= 0, got K_p={self.K_p}, K_d={self.K_d}")
        if not self.friction_band > 0.0:
            raise ConfigError(f"controller.move.friction_band: must be > 0, got {self.friction_band}")
        if self.friction_lambda < 0.0:
            raise ConfigError(f"controller.move.friction_lambda: must be >= 0, got {self.friction_lambda}")
