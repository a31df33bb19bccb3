"""The daemon driven lock-step against the emulated arm over a ``virtual`` bus, in one process.

Used by tests and by ``wamrt experiment``-style checks of the daemon's own logic (switching, ramps, faults):
each ``step()`` is one daemon cycle followed by exactly one control period of emulator time.
"""

from __future__ import annotations

from wamrt.config import ProcessConfig, Scenario
from wamrt.control.base import TorqueCompensator
from wamrt.experiment.bus_plant import BusPlant
from wamrt.model.model import PlanarWamModel
from wamrt.rt.daemon import ControlDaemon
from wamrt.rt.service import daemon_model, load_compensator
from wamrt.wire.modes import Mode


class LockstepDaemon:
    """A ``ControlDaemon`` whose driver is the host driver of a ``BusPlant``.

    ``model`` and ``compensator`` default to the configuration's (``[daemon] model``, ``compensator``);
    ``approach`` False starts the task on the scenario's trajectory at once (as ``wamrt experiment``)."""

    def __init__(
        self,
        config: ProcessConfig | None = None,
        scenario: Scenario | None = None,
        *,
        model: PlanarWamModel | None = None,
        compensator: TorqueCompensator | str | None = "config",
        approach: bool = True,
    ) -> None:
        self.config = cfg = config or ProcessConfig()
        self.scenario = scenario or Scenario(emulator=cfg.emulator)
        self.plant = BusPlant(self.scenario, cfg.loop.rate_hz)
        model = model if model is not None else daemon_model(cfg)
        comp = load_compensator(cfg.daemon.compensator) if isinstance(compensator, str) else compensator
        traj = None if approach else self.scenario.trajectory
        self.daemon = ControlDaemon(
            cfg, lambda: self.plant.host, model, comp, trajectory=traj, approach=approach
        )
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
            self.plant.advance()

    def close(self) -> None:
        self.plant.close()
