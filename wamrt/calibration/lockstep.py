"""The calibration lock-step: the daemon's cycle (``wamrt.rt.build.build_cycle``) against the emulated arm in
this process (``wamrt.experiment.plant``), the operator's pose commands applied between cycles as the live
daemon applies them (``wamrt.rt.commands``); deterministic, several times faster than real time.

Also the check the calibration is for: the force estimate over the daemon's whole task loop in free space
(the surface removed), :func:`free_space_force`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from wamrt.calibration.procedure import POSES, ProcedureSettings, run_procedure
from wamrt.config import ProcessConfig, Scenario
from wamrt.control.base import TorqueCompensator
from wamrt.experiment.cycle_run import TraceRecorder, run_cycle
from wamrt.experiment.plant import LockstepPlant, make_plant
from wamrt.gravity.calfile import GravityCalibration
from wamrt.gravity.fit import CalibrationError
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.protocol.host_driver import HOME
from wamrt.rt import commands as cmd
from wamrt.rt.build import build_cycle
from wamrt.rt.cycle import Cycle
from wamrt.settings import replace

HOME_Q: Vec2 = (HOME[1], HOME[3])
"""The WAM's power-on pose, planar joints (rad): where a lock-step calibration starts."""


class LockstepSession:
    """An ``ArmSession`` on a cycle and a lock-step plant; the arm starts at rest at q0 (rad) and is active
    after the first cycle (the emulated safety puck starts active)."""

    def __init__(self, cfg: ProcessConfig, cycle: Cycle, plant: LockstepPlant, q0: Vec2 = HOME_Q) -> None:
        self.cfg = cfg
        self.cycle = cycle
        self.plant = plant
        self.k = 0
        plant.place(q0)
        cycle.driver = plant.driver
        cycle.supervisor.connected()
        self.wait(0.1)
        if not cycle.active:
            raise CalibrationError(f"the arm did not become active (mode {cycle.supervisor.mode.value})")

    def _step(self) -> None:
        self.k += 1
        self.cycle.step(self.k * self.cycle.dt)
        self.plant.advance()
        if not self.cycle.active:
            sup = self.cycle.supervisor
            raise CalibrationError(f"the arm stopped during the calibration: {sup.reason or sup.mode.value}")

    def move_to(self, q: Vec2, speed: float) -> float:
        c = cmd.move_request(q, speed, self.cfg, self.cycle)
        result = cmd.execute(c, self.cycle, None, False, lambda kind, detail: None)
        return float(result["duration_s"])

    def wait(self, seconds: float) -> None:
        for _ in range(round(seconds / self.cycle.dt)):
            self._step()

    def average(self, seconds: float) -> tuple[Vec2, Vec2]:
        n = max(1, round(seconds / self.cycle.dt))
        s = [0.0, 0.0, 0.0, 0.0]
        for _ in range(n):
            self._step()
            c = self.cycle
            q, tau, dtau = c.q, c.manager.tau, c.manager.dtau
            s[0] += q[0]
            s[1] += q[1]
            s[2] += tau[0] - dtau[0]
            s[3] += tau[1] - dtau[1]
        return (s[0] / n, s[1] / n), (s[2] / n, s[3] / n)


def lockstep_config(scenario: Scenario, rate_hz: float = 500.0, controller: str = "smc") -> ProcessConfig:
    """The daemon configuration of a lock-step run of ``scenario`` (its tables, the default safety and
    loop settings at ``rate_hz``)."""
    from wamrt.experiment.runner import experiment_config

    return experiment_config(scenario, controller, rate_hz)


def calibrate_lockstep(
    scenario: Scenario,
    model: PlanarWamModel,
    compensator: TorqueCompensator | None,
    poses: Sequence[Vec2] = POSES,
    settings: ProcedureSettings | None = None,
    rate_hz: float = 500.0,
    progress: Callable[[str], None] = lambda line: None,
    passes: int = 2,
) -> GravityCalibration:
    """The calibration procedure lock-step against ``scenario``'s emulated arm (its ``[emulator]``: a
    ``payload_kg`` the controllers do not know), the daemon's cycle on ``model``.

    ``passes``: each pass after the first holds the arm with the previous pass's gravity (as a live daemon
    does once the file is loaded): a heavy unknown tool leaves the first pass's holds far from their poses
    (the move's PD error is the gravity error over its gain, 0.1 rad on the elbow for 2 kg), where the
    approaches from below and above are no longer symmetric."""
    from wamrt.gravity.calfile import calibrated_model

    held = model
    cal: GravityCalibration | None = None
    for _ in range(passes):
        cfg = lockstep_config(scenario, rate_hz)
        plant = make_plant(scenario, rate_hz)
        try:
            cycle = build_cycle(cfg, held, None, compensator)
            session = LockstepSession(cfg, cycle, plant)
            name = model.params.name
            cal = run_procedure(
                session, poses, settings, arm="lockstep", mode="lockstep", model=name, progress=progress
            )
        finally:
            plant.close()
        held = calibrated_model(model, cal.moments)
    if cal is None:
        raise CalibrationError(f"passes must be >= 1, got {passes}")
    return cal


def free_space_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` without its surface: the daemon's whole task loop is free space."""
    return replace(scenario, emulator=replace(scenario.emulator, surface=False))


def rms_by_phase(
    t: Sequence[float], fx: Sequence[float], fz: Sequence[float], events: list[dict[str, Any]]
) -> dict[str, list[float]]:
    """{phase: [RMS x, RMS z]} of a run's samples (``t``: s), each sample in the phase of the last event at
    or before it."""
    marks = sorted((float(e["t"]), str(e["phase"])) for e in events)
    sums: dict[str, list[float]] = {}
    k, phase = 0, ""
    for ti, x, z in zip(t, fx, fz, strict=True):
        while k < len(marks) and marks[k][0] <= ti + 1e-9:
            phase = marks[k][1]
            k += 1
        acc = sums.setdefault(phase, [0.0, 0.0, 0.0])
        acc[0] += 1.0
        acc[1] += x * x
        acc[2] += z * z
    return {ph: [math.sqrt(a[1] / a[0]), math.sqrt(a[2] / a[0])] for ph, a in sums.items()}


def free_space_force(
    scenario: Scenario,
    model: PlanarWamModel,
    compensator: TorqueCompensator | None,
    duration: float = 40.0,
    rate_hz: float = 500.0,
) -> dict[str, Any]:
    """The daemon's task (the paper-loop from the power-on pose: approach, paper, stop, return, ...) for
    ``duration`` s lock-step without the surface, the cycle on ``model``: the force estimate's RMS and
    peak per world axis (N) over every active cycle, the RMS per phase of the task (``rms_by_phase_n``:
    the joint-space moves, where the observer treats the arm as in free motion, against the paper's
    motion, where it expects contact), and the phases covered."""
    sc = free_space_scenario(scenario)
    cfg = lockstep_config(sc, rate_hz)
    plant = make_plant(sc, rate_hz)
    try:
        cycle = build_cycle(cfg, model, None, compensator)
        n = round(duration * rate_hz)
        rec = TraceRecorder(n, [])
        _, fault, _ = run_cycle(cycle, plant, HOME_Q, n, rec)
    finally:
        plant.close()
    fx, fz = rec.cols["f_hat_1"], rec.cols["f_hat_2"]
    contact = max(max(map(abs, rec.cols["f_1"])), max(map(abs, rec.cols["f_2"])))
    return {
        "rms_n": [math.sqrt(sum(v * v for v in f) / n) for f in (fx, fz)],
        "rms_by_phase_n": rms_by_phase(rec.cols["t"], fx, fz, rec.events),
        "mean_n": [sum(f) / n for f in (fx, fz)],
        "peak_n": [max(map(abs, f)) for f in (fx, fz)],
        "phases": sorted({e["phase"] for e in rec.events}),
        "fault": fault,
        "contact_peak_n": contact,
        "duration_s": duration,
    }
