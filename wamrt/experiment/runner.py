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
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim_backend.encoders import quantise
from sim_backend.world import Truth
from wamrt.config import ConfigError, ProcessConfig, Scenario
from wamrt.control.base import Controller, TorqueCompensator
from wamrt.control.impedance import ImpedanceParams
from wamrt.estimation.base import Observer
from wamrt.experiment import OBSERVER_KINDS, STARTS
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
from wamrt.rt.cycle import Cycle
from wamrt.settings import Settings, to_table
from wamrt.trajectory import PaperTrajectory

TRACE_FIELDS = (
    "t",
    "q_meas_1",
    "q_meas_2",
    "q_1",
    "q_2",
    "qd_1",
    "qd_2",
    "qd_hat_1",
    "qd_hat_2",
    "x_1",
    "x_2",
    "xm_1",
    "xm_2",
    "xd_1",
    "xd_2",
    "xhat_d_1",
    "xhat_d_2",
    "ref_x_1",
    "ref_x_2",
    "ref_xd_1",
    "ref_xd_2",
    "ref_xdd_1",
    "ref_xdd_2",
    "f_1",
    "f_2",
    "f_hat_1",
    "f_hat_2",
    "tau_1",
    "tau_2",
    "dtau_1",
    "dtau_2",
    "s_1",
    "s_2",
    "penetration",
    "i_e_hat_1",
    "i_e_hat_2",
    "compute_us",
)
"""Columns of the trace (suffix _1/_2: world x/z or joints q1/q2). x, xd, f, q, qd are ground truth; xm is
the nominal forward kinematics of the measured (quantised) q, the position the controllers see; i_e_hat the
daemon's own impedance error from its estimates (what its telemetry publishes)."""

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


class TraceRecorder:
    """Every cycle of a lock-step run into preallocated float columns (``TRACE_FIELDS``), with the shadow
    observers' estimates: each shadow is fed what the cycle's observer was (the measured q, the torque
    applied over the last period, the period)."""

    def __init__(self, n: int, shadows: Sequence[Observer]) -> None:
        self.n = n
        self.cols: dict[str, list[float]] = {k: [0.0] * n for k in TRACE_FIELDS}
        self.impedance: list[ImpedanceParams] = []
        """The effective (ramped) impedance of each cycle."""
        self.events: list[dict[str, Any]] = []
        """Every change of mode, fault or phase (t: s since activation)."""
        self._last: tuple[str, str, str] | None = None
        self.shadows = list(shadows)
        self.shadow_cols = {
            sh.name: {k: [0.0] * n for k in ("qd_hat_1", "qd_hat_2", "f_hat_1", "f_hat_2")} for sh in shadows
        }

    def record(self, k: int, cycle: Cycle, truth: Truth, compute_s: float) -> None:
        """Cycle k: the cycle's measurement, estimates, reference and torque; ground truth at its read."""
        c = self.cols
        terms = cycle.terms
        est = cycle.est
        q = cycle.q
        if cycle.active and terms is not None:
            for sh in self.shadows:
                so = sh.update(q, cycle.tau_in, cycle.dt_used, cycle.dtau_in)
                col = self.shadow_cols[sh.name]
                col["qd_hat_1"][k], col["qd_hat_2"][k] = so.qd_hat
                col["f_hat_1"][k], col["f_hat_2"][k] = so.f_ext_hat
            c["xm_1"][k], c["xm_2"][k] = terms.x
            c["xhat_d_1"][k], c["xhat_d_2"][k] = la.matvec(terms.J, est.qd_hat)
        ref = cycle.task.ref
        c["t"][k] = cycle.t - cycle.t_active
        c["q_meas_1"][k], c["q_meas_2"][k] = q
        c["q_1"][k], c["q_2"][k] = truth.q
        c["qd_1"][k], c["qd_2"][k] = truth.qd
        c["qd_hat_1"][k], c["qd_hat_2"][k] = est.qd_hat
        c["x_1"][k], c["x_2"][k] = truth.x
        c["xd_1"][k], c["xd_2"][k] = truth.xd
        c["ref_x_1"][k], c["ref_x_2"][k] = ref.x
        c["ref_xd_1"][k], c["ref_xd_2"][k] = ref.xd
        c["ref_xdd_1"][k], c["ref_xdd_2"][k] = ref.xdd
        c["f_1"][k], c["f_2"][k] = truth.f_contact
        c["f_hat_1"][k], c["f_hat_2"][k] = est.f_ext_hat
        c["tau_1"][k], c["tau_2"][k] = cycle.tau
        c["dtau_1"][k], c["dtau_2"][k] = cycle.manager.dtau
        c["s_1"][k], c["s_2"][k] = cycle.s
        c["penetration"][k] = truth.penetration
        c["i_e_hat_1"][k], c["i_e_hat_2"][k] = cycle.i_e
        c["compute_us"][k] = compute_s * 1e6
        self.impedance.append(cycle.imp)
        sup = cycle.supervisor
        key = (sup.mode.value, sup.reason, cycle.task.phase.value if cycle.active else "none")
        if key != self._last:
            self._last = key
            self.events.append({"t": round(c["t"][k], 3), "mode": key[0], "fault": key[1], "phase": key[2]})


def run_cycle(
    cycle: Cycle, plant: LockstepPlant, q0: Vec2, n: int, recorder: TraceRecorder
) -> tuple[float, str, float]:
    """The cycle against ``plant`` for n periods from rest at q0 (rad): each cycle at t = k x period (the
    daemon's lock-step clock), recorded, then one period of physics. Returns (wall time s, the fault's
    reason or "", when it came, s of task time or NaN)."""
    plant.place(q0)
    cycle.driver = plant.driver
    cycle.supervisor.connected()
    dt = cycle.dt
    perf = time.perf_counter
    t_start = perf()
    for k in range(n):
        c0 = perf()
        cycle.step((k + 1) * dt)
        compute = perf() - c0
        recorder.record(k, cycle, plant.truth(), compute)
        plant.advance()
    wall = perf() - t_start
    fault = cycle.supervisor.fault
    if fault is None:
        return wall, "", math.nan
    return wall, fault.reason, fault.t - cycle.t_active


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
) -> dict[str, Any]:
    """Run one deterministic lock-step experiment; return its metrics and, if ``out_dir`` is given, write
    ``metrics.json``, ``trace.npz`` and the plots there.

    ``controller``: smc|id|position|gravity|idle (settings from ``scenario.controller``) or an object.
    ``observer``: hosm|gmo|fd|truth (settings from ``scenario.observer``); None: ``default_observer()``.
    ``nominal``: the model the controller and observers use; ``compensator``: the torque compensator.
    ``shadow_observers``: baselines run on the same data (default: gmo and fd when available, minus the
    main one). ``seed`` seeds the emulator's noise. ``start``: ``STARTS``; ``start_offset`` (rad) moves the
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
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=True) + "\n")
        save_trace(out / "trace.npz", cols, sh_cols)
        if plots:
            from wamrt.experiment.plots import plot_run

            metrics["plots"] = plot_run(out, cols, sh_cols, imp, rate_hz, model, metrics)
            (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=True) + "\n")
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
