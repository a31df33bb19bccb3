"""The plant behind a small interface (measure / apply / truth), so the experiment runner can drive the
in-process PyBullet world directly or, later, an emulator reached over a (virtual) CAN bus.

Units: t s, q rad, tau N m; ``Truth`` is the emulator's ground truth (world x-z, m, N).
"""

from __future__ import annotations

from typing import Protocol

from sim_backend.drivers import LockstepDriver, Measurement, world_config
from sim_backend.world import ArmWorld, Truth
from wamrt.config import ConfigError, Scenario
from wamrt.model.linalg2 import Vec2

BUSES = ("inprocess", "virtual")


class Plant(Protocol):
    """A lock-step plant: every ``apply`` advances exactly one control period."""

    @property
    def frames_per_cycle(self) -> float | None:
        """CAN frames exchanged per control cycle (None when no bus is involved)."""
        ...

    def reset(self, q: Vec2) -> Measurement:
        """Place the arm at rest at q (rad) and measure."""
        ...

    def measure(self) -> Measurement:
        """The current (quantised) joint reading."""
        ...

    def apply(self, tau: Vec2) -> Measurement:
        """Hold tau (N m) for one control period, then measure."""
        ...

    def truth(self) -> Truth:
        """Ground truth now (for metrics and the ``truth`` pseudo-observer only)."""
        ...

    def close(self) -> None: ...


class InprocessPlant:
    """The PyBullet ``ArmWorld`` driven by a ``LockstepDriver`` in this process."""

    frames_per_cycle: float | None = None

    def __init__(self, scenario: Scenario, rate_hz: float) -> None:
        self.world = ArmWorld(world_config(scenario.emulator))
        self.driver = LockstepDriver(self.world, 1.0 / rate_hz)

    def reset(self, q: Vec2) -> Measurement:
        self.world.reset(q)
        return self.driver.measure()

    def measure(self) -> Measurement:
        return self.driver.measure()

    def apply(self, tau: Vec2) -> Measurement:
        return self.driver.apply(tau)

    def truth(self) -> Truth:
        return self.world.truth()

    def close(self) -> None:
        self.world.close()


def make_plant(scenario: Scenario, rate_hz: float, bus: str = "inprocess") -> Plant:
    """The plant for ``bus`` (``inprocess``; ``virtual`` once a bus-backed plant is registered)."""
    if bus == "inprocess":
        return InprocessPlant(scenario, rate_hz)
    if bus == "virtual":
        try:
            from wamrt.experiment import bus_plant
        except ImportError as e:
            raise ConfigError("bus 'virtual' is not available yet (no wamrt.experiment.bus_plant)") from e
        plant: Plant = bus_plant.make_bus_plant(scenario, rate_hz)
        return plant
    raise ConfigError(f"unknown bus {bus!r} (known: {', '.join(BUSES)})")
