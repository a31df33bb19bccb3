"""The daemon driven lock-step against the emulated arm over a ``virtual`` bus, in one process.

Used by tests and by ``wamrt experiment``-style checks of the daemon's own logic (switching, ramps, faults):
each ``step()`` is one daemon cycle followed by exactly one control period of emulator time.
"""

from __future__ import annotations

from wamrt.config import ProcessConfig, Scenario
from wamrt.experiment.bus_plant import BusPlant
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import PARAMETER_SETS
from wamrt.rt.daemon import ControlDaemon


class LockstepDaemon:
    """A ``ControlDaemon`` whose link is the host driver of a ``BusPlant``."""

    def __init__(self, config: ProcessConfig | None = None, scenario: Scenario | None = None) -> None:
        self.config = cfg = config or ProcessConfig()
        self.scenario = scenario or Scenario(emulator=cfg.emulator)
        self.plant = BusPlant(self.scenario, cfg.loop.rate_hz)
        model = PlanarWamModel.from_params(PARAMETER_SETS.get(cfg.daemon.model, PARAMETER_SETS["datasheet"]))
        self.daemon = ControlDaemon(cfg, lambda: self.plant.host, model)
        self.daemon.link = self.plant.host

    def bring_up(self, q0: tuple[float, float]) -> None:
        """Start-up, zeroing and the pendant's activate; the arm then rests at q0 (rad)."""
        self.plant.place(q0)
        self.daemon.mode = "idle"
        self.daemon.pipeline.reset(q0)
        self.daemon._seed_observer = False  # seeded here, at the true pose

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.daemon.step()
            self.plant.clock.sleep(self.plant.period)

    def close(self) -> None:
        self.plant.close()
