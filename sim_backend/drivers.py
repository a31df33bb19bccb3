"""Two ways to drive the emulated arm.

- ``LockstepDriver``: each ``apply(tau)`` advances exactly one control period (physics substeps
  included); deterministic, used by experiments and tests.
- ``RealtimeDriver``: a thread steps physics against the wall clock with absolute deadlines; torques
  arrive through a latest-value slot, readings are taken at any time.

Readings are quantised as the encoders would give them; ground truth is separate (``truth()``).
"""

from __future__ import annotations

import threading
import time
from typing import NamedTuple

from sim_backend.drive_train import DriveTrain
from sim_backend.encoders import quantise
from sim_backend.plant_errors import PlantErrors
from sim_backend.world import ArmWorld, JointFriction, SurfaceConfig, Truth, WorldConfig
from wamrt.config import EmulatorSettings
from wamrt.model.linalg2 import Vec2
from wamrt.model.params import PARAMETER_SETS
from wamrt.model.params import PlanarWamParams as PlanarWamParams  # re-export for type users
from wamrt.protocol import bus_timing


def world_config(settings: EmulatorSettings) -> WorldConfig:
    """The PyBullet world of a scenario's ``[emulator]`` table."""
    if settings.parameter_set not in PARAMETER_SETS:
        raise ValueError(
            f"emulator.parameter_set: unknown set {settings.parameter_set!r} "
            f"(known: {', '.join(PARAMETER_SETS)})"
        )
    return WorldConfig(
        params=PARAMETER_SETS[settings.parameter_set],
        physics_hz=settings.physics_hz,
        surface=SurfaceConfig(
            x=settings.surface_x,
            stiffness=settings.stiffness,
            damping=settings.damping,
            friction=settings.friction,
            enabled=settings.surface,
        ),
        friction=JointFriction(),
        torque_noise=settings.noise,
        seed=settings.seed,
        q1_lower=settings.q1_lower,
        errors=PlantErrors(
            mass_scale=settings.mass_scale,
            inertia_scale=settings.inertia_scale,
            friction_scale=settings.friction_scale,
            payload_kg=settings.payload_kg,
            upper_arm_moment_scale=settings.upper_arm_moment_scale,
            forearm_moment_scale=settings.forearm_moment_scale,
            forearm_moment_rotation_deg=settings.forearm_moment_rotation_deg,
        ),
        drive=DriveTrain(
            cable=settings.cable,
            rotor_inertia=settings.rotor_inertia,
            cable_stiffness=settings.cable_stiffness,
            cable_damping=settings.cable_damping,
            kt_error=settings.kt_error,
            cogging_nm=settings.cogging_nm,
            load_friction=settings.load_friction,
        ),
    )


class Measurement(NamedTuple):
    t: float
    """Emulator time, s."""
    q: Vec2
    """Quantised joint angles, rad."""


class LockstepDriver:
    """Advance the world exactly one control period per command; ``bus_timed``: with a CAN bus's own timing
    (:mod:`wamrt.protocol.bus_timing`: the encoders latched a request frame into the cycle, the torque
    acting a cycle's bus time into it)."""

    def __init__(self, world: ArmWorld, period: float, bus_timed: bool = False) -> None:
        if period < world.dt * 0.999:
            raise ValueError(f"control period {period} s is shorter than the physics step {world.dt} s")
        self.world = world
        self.period = period
        self.substeps = max(1, round(period / world.dt))
        """Physics steps per control period."""
        self.latch_s = bus_timing.LATCH_S if bus_timed else 0.0
        self.torque_delay_s = bus_timing.CYCLE_S if bus_timed else 0.0

    def measure(self) -> Measurement:
        w = self.world
        return Measurement(w.time(), quantise(w.motor_q_now(self.latch_s)))

    def apply(self, tau: Vec2) -> Measurement:
        """Hold tau (N m) for one control period, then measure."""
        w = self.world
        w.set_torque(tau, self.torque_delay_s)
        for _ in range(self.substeps):
            w.substep()
        return Measurement(w.time(), quantise(w.motor_q_now(self.latch_s)))

    def truth(self) -> Truth:
        return self.world.truth()


class RealtimeDriver:
    """Step the world in a background thread at wall-clock rate (absolute deadlines, no drift)."""

    def __init__(self, world: ArmWorld) -> None:
        self.world = world
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.overruns = 0

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="emulator-physics", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def set_torque(self, tau: Vec2) -> None:
        with self._lock:
            self.world.set_torque(tau)

    def measure(self) -> Measurement:
        with self._lock:
            return Measurement(self.world.time(), quantise(self.world.q_motor))

    def truth(self) -> Truth:
        with self._lock:
            return self.world.truth()

    def _run(self) -> None:
        dt = self.world.dt
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                self.world.substep()
            next_t += dt
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -10 * dt:
                skipped = int(-delay / dt)
                self.overruns += skipped
                next_t += skipped * dt
