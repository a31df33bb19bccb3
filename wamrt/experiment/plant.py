"""The emulated arm of a lock-step run: the cycle's driver, one control period of physics at a time.

Two kinds, chosen by ``bus``:

- ``inprocess``: the PyBullet ``ArmWorld`` behind ``wamrt.experiment.plant_link.PlantLink`` (the pucks'
  arithmetic, no frames): fast, the experiments' default;
- ``virtual``: the same world behind the five emulated pucks on a python-can ``virtual`` bus, reached by the
  host driver frame by frame (``wamrt.experiment.bus_plant.BusPlant``): the daemon's own path.

A test runs one scenario through both and finds the same trace. Units: q rad, tau N m; ``Truth`` is the
emulator's ground truth (world x-z, m, N), never given to the controllers.
"""

from __future__ import annotations

from typing import Protocol

from sim_backend.drivers import world_config
from sim_backend.world import ArmWorld, Truth
from wamrt.config import ConfigError, Scenario
from wamrt.experiment.plant_link import PlantLink
from wamrt.model.linalg2 import Vec2
from wamrt.rt.cycle import ArmDriver

BUSES = ("inprocess", "virtual")


class LockstepPlant(Protocol):
    """An emulated arm that moves only when told to."""

    @property
    def driver(self) -> ArmDriver:
        """What the cycle reads and commands."""
        ...

    @property
    def frames_per_cycle(self) -> float | None:
        """CAN frames exchanged per control cycle since ``place`` (None when no bus is involved)."""
        ...

    def place(self, q: Vec2) -> None:
        """Put the arm at rest at q (rad), the safety puck active, no torque."""

    def advance(self) -> None:
        """One control period of emulator time."""

    def truth(self) -> Truth:
        """Ground truth now (for metrics and the ``truth`` pseudo-observers only)."""
        ...

    def close(self) -> None: ...


class InprocessPlant:
    """The world in this process behind a ``PlantLink``."""

    frames_per_cycle: float | None = None

    def __init__(self, scenario: Scenario, rate_hz: float) -> None:
        self.world = ArmWorld(world_config(scenario.emulator))
        em = scenario.emulator
        self.link = PlantLink(self.world, rate_hz, em.safety_vl2_m_s, bus_timed=em.bus_timing)

    @property
    def driver(self) -> ArmDriver:
        return self.link

    def place(self, q: Vec2) -> None:
        self.world.reset(q)
        self.world.set_torque((0.0, 0.0))

    def advance(self) -> None:
        self.link.advance()

    def truth(self) -> Truth:
        return self.world.truth()

    def close(self) -> None:
        self.world.close()


def make_plant(scenario: Scenario, rate_hz: float, bus: str = "inprocess") -> LockstepPlant:
    """The plant for ``bus`` (``inprocess`` or ``virtual``)."""
    if bus == "inprocess":
        return InprocessPlant(scenario, rate_hz)
    if bus == "virtual":
        from wamrt.experiment.bus_plant import BusPlant

        return BusPlant(scenario, rate_hz)
    raise ConfigError(f"unknown bus {bus!r} (known: {', '.join(BUSES)})")
