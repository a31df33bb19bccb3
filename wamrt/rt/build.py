"""The cycle's parts, built from the configuration: what the live daemon, the lock-step daemon and every
experiment assemble the same way."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from wamrt.config import ConfigError, ProcessConfig
from wamrt.control.base import TorqueCompensator
from wamrt.control.factory import CONTROLLER_NAMES, TRACKING_NAMES, make_controller, make_mover
from wamrt.control.impedance import ImpedanceParams
from wamrt.control.impedance_tuning import EnergyTank, ImpedanceRamp
from wamrt.estimation.base import Observer
from wamrt.model.model import PlanarWamModel
from wamrt.rt.cycle import ArmDriver, Cycle
from wamrt.rt.estimator import Estimator
from wamrt.rt.manager import ControllerManager
from wamrt.rt.sequencer import TaskSequencer
from wamrt.rt.supervisor import Limits, Supervisor
from wamrt.trajectory_settings import TrajectorySettings

Report = Callable[[str, dict[str, Any]], None]


def configured_observer(cfg: ProcessConfig, model: PlanarWamModel) -> Observer:
    """The observer ``[daemon] observer`` names, with its ``[observer]`` settings."""
    from wamrt.estimation.factory import make_observer

    obs: Observer = make_observer(cfg.daemon.observer, model, dict(cfg.observer), cfg.loop.rate_hz)
    return obs


def build_cycle(
    cfg: ProcessConfig,
    model: PlanarWamModel,
    driver: ArmDriver | None,
    compensator: TorqueCompensator | None,
    observer: Observer | None = None,
    report: Report = lambda kind, detail: None,
    trajectory: TrajectorySettings | None = None,
    approach: bool = True,
) -> Cycle:
    """A cycle on ``model`` (the controllers' and the observer's nominal model) for ``cfg``.

    ``observer``: None builds the configured one; ``trajectory``: the task's paper trajectory (None: the
    paper's); ``approach``: False starts the task on the paper's motion (the arm placed at its start)."""
    if cfg.daemon.controller not in CONTROLLER_NAMES:
        raise ConfigError(
            f"daemon.controller: unknown controller {cfg.daemon.controller!r} "
            f"(known: {', '.join(CONTROLLER_NAMES)})"
        )
    sl = cfg.safety
    limits = Limits(
        (sl.torque_limit[0], sl.torque_limit[1]),
        (sl.velocity_limit[0], sl.velocity_limit[1]),
        (sl.workspace_x[0], sl.workspace_x[1]),
        (sl.workspace_z[0], sl.workspace_z[1]),
        cfg.loop.hold_cycles,
    )
    supervisor = Supervisor(limits, report)
    table = dict(cfg.controller)
    manager = ControllerManager(
        model,
        {name: make_controller(name, model, table) for name in CONTROLLER_NAMES},
        frozenset(TRACKING_NAMES),
        make_mover(model, table),
        cfg.daemon.controller,
        supervisor.torque,
        compensator,
        cfg.daemon.switch_blend_s,
        report=report,
    )
    lim = cfg.impedance_limits
    tank = EnergyTank(lim.tank_initial_j, lim.tank_max_j) if lim.energy_tank else None
    ramp = ImpedanceRamp(ImpedanceParams(*cfg.impedance.matrices()), lim.ramp_time_s, tank)
    estimator = Estimator(model, observer if observer is not None else configured_observer(cfg, model))
    sequencer = TaskSequencer(model, cfg.daemon.reference, trajectory, approach, sl.task_speed_fraction)
    return Cycle(
        model,
        driver,
        supervisor,
        estimator,
        sequencer,
        manager,
        ramp,
        cfg.loop.rate_hz,
        cfg.loop.hold_cycles,
        report,
    )
