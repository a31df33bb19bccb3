"""The daemon driven lock-step against the emulated arm over a ``virtual`` bus, in one process.

Used by tests and by ``wamrt experiment``-style checks of the daemon's own logic (switching, ramps, faults):
each ``step()`` is one daemon cycle followed by exactly one control period of emulator time.
"""

from __future__ import annotations

from wamrt.config import ProcessConfig, Scenario
from wamrt.experiment.bus_plant import BusPlant
from wamrt.rt.daemon import ControlDaemon
from wamrt.rt.service import load_compensator, nominal_model
from wamrt.wire.modes import Mode


class LockstepDaemon:
    """A ``ControlDaemon`` whose link is the host driver of a ``BusPlant``."""

    def __init__(self, config: ProcessConfig | None = None, scenario: Scenario | None = None) -> None:
        self.config = cfg = config or ProcessConfig()
        self.scenario = scenario or Scenario(emulator=cfg.emulator)
        self.plant = BusPlant(self.scenario, cfg.loop.rate_hz)
        model = nominal_model(cfg.daemon.model)
        compensator = load_compensator(cfg.daemon.compensator)
        self.daemon = ControlDaemon(cfg, lambda: self.plant.host, model, compensator)
        self.daemon.driver = self.plant.host

    def bring_up(self, q0: tuple[float, float]) -> None:
        """Start-up, zeroing and the pendant's activate; the arm then rests at q0 (rad)."""
        self.plant.place(q0)
        self.daemon.attach(self.plant.host)

    def step(self, n: int = 1) -> None:
        """n daemon cycles, each followed by one control period of emulator time; while disconnected (a
        reset of a lost link) the start-up runs first, as the daemon's own loop does."""
        for _ in range(n):
            if self.daemon.mode is Mode.DISCONNECTED:
                self.daemon.try_startup()
            self.daemon.step()
            self.plant.clock.sleep(self.plant.period)

    def close(self) -> None:
        self.plant.close()
