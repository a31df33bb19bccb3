"""Deterministic lock-step experiment of the paper scenario against the emulator, on the daemon's own cycle.

Each experiment builds the cycle the daemon runs (``wamrt.rt.build.build_cycle``: supervisor, task
sequencer, observer, controller manager with every registered controller, the impedance ramp, the safety
limits) from the scenario's tables, with two options of the task sequencer: the paper's motion from its
start pose at once (no approach) and the scenario's trajectory. Per cycle k (period dt = 1 / rate_hz): the
cycle at t = (k + 1) dt reads the quantised q_k, estimates, controls and sends tau_k; the trace records the
cycle and the ground truth at that read; then one period of physics (``wamrt.experiment.plant``). The arm
starts at rest at the inverse kinematics of the trajectory's start (elbow-positive branch) unless the scenario
gives ``emulator.start_q``.

Shadow observers (the baselines: momentum observer, finite-difference velocity) run on what the cycle's
observer is fed, without affecting the loop. Everything recorded goes into preallocated float lists; numpy is
used only after the loop (metrics, trace, plots).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim_backend.encoders import quantise
from wamrt.config import ConfigError, ProcessConfig, Scenario
from wamrt.control.base import Controller, TorqueCompensator
from wamrt.control.impedance import ImpedanceParams
from wamrt.estimation.base import Observer
from wamrt.experiment import OBSERVER_KINDS, STARTS
from wamrt.experiment.cycle_run import TRACE_FIELDS as TRACE_FIELDS
from wamrt.experiment.cycle_run import TraceRecorder, run_cycle
from wamrt.experiment.metrics import compute_metrics
from wamrt.experiment.plant import LockstepPlant, make_plant
from wamrt.experiment.truth_observer import PartialTruthObserver, TruthObserver
from wamrt.model import linalg2 as la
from wamrt.model.ik import inverse_kinematics
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import DATASHEET_PARAMS
from wamrt.protocol.host_driver import HOME as HOST_HOME
from wamrt.rt.build import build_cycle
from wamrt.settings import Settings, to_table
from wamrt.trajectory import PaperTrajectory

HOME_Q = (HOST_HOME[1], HOST_HOME[3])
"""The emulated WAM's power-on pose (libbarrett's home), planar joints (rad)."""


def make_observer(
    kind: str, model: PlanarWamModel, table: dict[str, Any], rate_hz: float, plant: LockstepPlant
) -> Observer:
    """An observer of ``kind`` (hosm|gmo|fd from ``wamrt.estimation.factory``; truth reads the plant;
    truth-velocity / truth-force: the HOSM observer with that output taken from the plant)."""
    if kind == "truth":
        return TruthObserver(model, plant.truth)
    if kind in ("truth-velocity", "truth-force"):
        inner = make_observer("hosm", model, table, rate_hz, plant)
        return PartialTruthObserver(inner, model, plant.truth, kind.removeprefix("truth-"))
    if kind not in OBSERVER_KINDS:
        raise ConfigError(f"unknown observer {kind!r} (known: {', '.join(OBSERVER_KINDS)})")
    try:
        from wamrt.estimation.factory import make_observer as est_make_observer
    except ImportError as e:
        raise ConfigError(f"observer {kind!r} is not available (wamrt.estimation.factory missing)") from e
    obs: Observer = est_make_observer(kind, model, table, rate_hz)
    return obs


def available_observers() -> tuple[str, ...]:
    """Observer kinds usable now (truth always; the estimators once ``wamrt.estimation.factory`` exists)."""
    try:
        import wamrt.estimation.factory  # noqa: F401
    except ImportError:
        return ("truth",)
    return OBSERVER_KINDS


def default_observer() -> str:
    """``hosm`` once the estimators exist, else ``truth``."""
    return "hosm" if "hosm" in available_observers() else "truth"


def start_pose(scenario: Scenario, model: PlanarWamModel) -> Vec2:
    """Initial joint angles (rad): ``emulator.start_q`` or IK of the trajectory start, elbow-positive."""
    if scenario.emulator.start_q is not None:
        return scenario.emulator.start_q
    ref0 = PaperTrajectory(scenario.trajectory).sample(0.0)
    return inverse_kinematics(model, ref0.x, elbow_positive=True)


def experiment_config(scenario: Scenario, controller: str, rate_hz: float) -> ProcessConfig:
    """The daemon configuration a scenario's run uses: its impedance, controller and observer tables and
    emulator, ``controller`` selected, the default safety limits and loop settings at ``rate_hz``."""
    from wamrt.settings import replace

    base = ProcessConfig()
    return replace(
        base,
        loop=replace(base.loop, rate_hz=rate_hz),
        impedance=scenario.impedance,
        controller=scenario.controller,
        observer=scenario.observer,
        daemon=replace(base.daemon, controller=controller),
        emulator=scenario.emulator,
    )


def start_of(start: str, scenario: Scenario, model: PlanarWamModel) -> tuple[Vec2, bool]:
    """The pose a run starts from (rad) and whether the task begins with the daemon's approach."""
    if start == "task":
        return start_pose(scenario, model), False
    if start == "home":
        return HOME_Q, True
    raise ConfigError(f"unknown start {start!r} (known: {', '.join(STARTS)})")


def resolve_nominal(spec: str | PlanarWamModel) -> tuple[PlanarWamModel, str]:
    """The controllers' and observers' model: ``datasheet``, ``true``, ``identified`` or a JSON path.
    ``identified`` falls back to ``datasheet`` when no identified set exists (the label says so)."""
    if isinstance(spec, PlanarWamModel):
        return spec, spec.params.name
    from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH, resolve_params

    if spec == "identified" and not DEFAULT_IDENTIFIED_PATH.exists():
        return PlanarWamModel.from_params(DATASHEET_PARAMS), "datasheet (no identified set)"
    try:
        return PlanarWamModel.from_params(resolve_params(spec)), spec
    except (OSError, KeyError, ValueError) as e:
        raise ConfigError(f"nominal model {spec!r}: {e}") from e


def resolve_compensator(spec: str | TorqueCompensator | None) -> tuple[TorqueCompensator | None, str]:
    """``none`` / None, ``default`` (the checked-in network, if present), a JSON path, or an object."""
    if spec is None or spec == "none":
        return None, "none"
    if not isinstance(spec, str):
        return spec, type(spec).__name__
    from wamrt.compensator.artifacts import DEFAULT_NETWORK_PATH
    from wamrt.compensator.network import NeuralCompensator

    if spec == "default":
        if not DEFAULT_NETWORK_PATH.exists():
            return None, "none (no trained network)"
        return NeuralCompensator.from_json(DEFAULT_NETWORK_PATH), str(DEFAULT_NETWORK_PATH.name)
    try:
        return NeuralCompensator.from_json(spec), spec
    except (OSError, KeyError, ValueError) as e:
        raise ConfigError(f"compensator {spec!r}: {e}") from e


def compensator_training_report(spec: str | TorqueCompensator | None) -> dict[str, Any] | None:
    """The held-out residual report ``wamrt train`` stored with a network file (``default`` or a path), or
    None (no file, an object, or weights without a report)."""
    if not isinstance(spec, str) or spec == "none":
        return None
    from wamrt.compensator.artifacts import DEFAULT_NETWORK_PATH

    path = DEFAULT_NETWORK_PATH if spec == "default" else Path(spec)
    try:
        rep = json.loads(path.read_text()).get("training", {}).get("held_out_rms_torque_residual")
    except (OSError, ValueError):
        return None
    return rep if isinstance(rep, dict) else None


def run_experiment(
    scenario: Scenario,
    controller: str | Controller = "smc",
    observer: str | None = None,
    duration: float = 10.0,
    out_dir: str | Path | None = None,
    seed: int = 0,
    rate_hz: float = 500.0,
    bus: str = "inprocess",
    *,
    nominal: str | PlanarWamModel = "identified",
    compensator: str | TorqueCompensator | None = "default",
    shadow_observers: Sequence[str] | None = None,
    plots: bool = True,
    label: str | None = None,
    start_offset: Vec2 = (0.0, 0.0),
    start: str = "task",
    gravity_calibration: str = "",
) -> dict[str, Any]:
    """Run one deterministic lock-step experiment; return its metrics and, if ``out_dir`` is given, write
    ``metrics.json``, ``trace.npz`` and the plots there.

    ``controller``: smc|id|position|gravity|idle (settings from ``scenario.controller``) or an object.
    ``observer``: hosm|gmo|fd|truth (settings from ``scenario.observer``); None: ``default_observer()``.
    ``nominal``: the model the controller and observers use; ``compensator``: the torque compensator.
    ``shadow_observers``: baselines run on the same data (default: gmo and fd when available, minus the
    main one). ``gravity_calibration``: a calibration file (``wamrt calibrate``) whose gravity replaces the
    nominal model's, as ``[daemon] gravity_calibration`` does for the daemon. ``seed`` seeds the emulator's
    noise. ``start``: ``STARTS``; ``start_offset`` (rad) moves the
    start pose on both joints (the members of an ensemble).
    """
    from wamrt.settings import replace

    if duration <= 0.0 or not math.isfinite(duration):
        raise ConfigError(f"duration must be a positive number of seconds, got {duration}")
    if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
        raise ConfigError(f"rate_hz must be positive, got {rate_hz}")
    scenario = replace(scenario, emulator=replace(scenario.emulator, seed=seed))
    imp = ImpedanceParams(*scenario.impedance.matrices())
    model, model_label = resolve_nominal(nominal)
    if gravity_calibration:
        from wamrt.gravity.calfile import calibrated_model, load_calibration

        model = calibrated_model(model, load_calibration(gravity_calibration).moments)
        model_label = f"{model_label} + gravity calibration {gravity_calibration}"
    comp, comp_label = resolve_compensator(compensator)
    name = controller if isinstance(controller, str) else controller.name
    obs_kind = observer or default_observer()
    plant = make_plant(scenario, rate_hz, bus)
    try:
        obs = make_observer(obs_kind, model, scenario.observer, rate_hz, plant)
        if shadow_observers is None:
            shadow_observers = [k for k in ("gmo", "fd") if k in available_observers() and k != obs_kind]
        shadows = [make_observer(k, model, scenario.observer, rate_hz, plant) for k in shadow_observers]
        q_start, approach = start_of(start, scenario, model)
        cfg = experiment_config(scenario, name, rate_hz)
        traj = scenario.trajectory
        cycle = build_cycle(cfg, model, None, comp, obs, trajectory=traj, approach=approach)
        if not isinstance(controller, str):
            cycle.manager.controllers[name] = controller
        ctrl = cycle.manager.controllers[name]
        n = round(duration * rate_hz)
        q0 = la.add(q_start, start_offset)
        for sh in shadows:
            sh.reset(quantise(q0))
        rec = TraceRecorder(n, shadows)
        wall, fault, fault_t = run_cycle(cycle, plant, q0, n, rec)
        cols, sh_cols = rec.cols, rec.shadow_cols
    finally:
        plant.close()
    metrics: dict[str, Any] = {
        "controller": ctrl.name,
        "observer": obs_kind,
        "scenario": scenario.to_table(),
        "rate_hz": rate_hz,
        "duration_s": duration,
        "cycles": len(cols["t"]),
        "wall_time_s": wall,
        "realtime_factor": duration / wall if wall > 0 else float("inf"),
        "frames_per_cycle": plant.frames_per_cycle,
        "bus": bus,
        "seed": seed,
        "start": start,
        "events": rec.events,
        "start_offset_rad": list(start_offset),
        "nominal_model": model_label,
        "compensator": comp_label,
        "label": label or ctrl.name,
        "fault": fault,
        "fault_t": fault_t,
        "clamped_cycles": cycle.supervisor.torque.clamped_cycles,
    }
    settings = getattr(ctrl, "settings", None)
    if isinstance(settings, Settings):
        metrics["controller_settings"] = to_table(settings)
    metrics.update(compute_metrics(cols, sh_cols, imp, rate_hz, scenario.trajectory.t_switch))
    if out_dir is not None:
        from wamrt.experiment.provenance import provenance

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        made = provenance()  # in the stored file only: the returned metrics are the run's own figures

        def store() -> None:
            stored = {**metrics, "provenance": made}
            (out / "metrics.json").write_text(json.dumps(stored, indent=2, allow_nan=True) + "\n")

        store()
        save_trace(out / "trace.npz", cols, sh_cols)
        if plots:
            from wamrt.experiment.plots import plot_run

            metrics["plots"] = plot_run(out, cols, sh_cols, imp, rate_hz, model, metrics)
            store()
    return metrics


def save_trace(
    path: Path, cols: dict[str, list[float]], shadow_cols: dict[str, dict[str, list[float]]]
) -> None:
    """The trace as ``.npz``: one array per column; shadow observers' columns as ``<name>.<column>``."""
    data = {k: np.asarray(v) for k, v in cols.items()}
    for name, sc in shadow_cols.items():
        for k, v in sc.items():
            data[f"{name}.{k}"] = np.asarray(v)
    np.savez_compressed(path, **data)  # type: ignore[arg-type]


def load_trace(path: str | Path) -> tuple[dict[str, list[float]], dict[str, dict[str, list[float]]]]:
    """Inverse of ``save_trace``."""
    cols: dict[str, list[float]] = {}
    sh: dict[str, dict[str, list[float]]] = {}
    with np.load(path) as z:
        for k in z.files:
            if "." in k:
                name, col = k.split(".", 1)
                sh.setdefault(name, {})[col] = z[k].tolist()
            else:
                cols[k] = z[k].tolist()
    return cols, sh
