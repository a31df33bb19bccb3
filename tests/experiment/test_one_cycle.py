"""One wiring: ``wamrt experiment``, ``wamrt fidelity``'s lock-step and the daemon itself run the same
cycle (``wamrt.rt.cycle``), so the paper's figures come from the code the operator runs. Each equality here
is exact (bit for bit): the paths call the same code in the same order."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wamrt.config import ProcessConfig, Scenario
from wamrt.experiment.fidelity import lockstep_trace, trace_of_run
from wamrt.experiment.fidelity_metrics import fidelity_metrics
from wamrt.experiment.lockstep import LockstepDaemon
from wamrt.experiment.runner import (
    experiment_config,
    load_trace,
    resolve_compensator,
    resolve_nominal,
    run_experiment,
    start_pose,
)
from wamrt.rt.service import nominal_model

DURATION_S = 3.0
"""Long enough to reach the surface (first contact near 2.3 s)."""
COMPARED = ("q_1", "q_2", "qd_1", "qd_2", "f_1", "f_2", "f_hat_1", "f_hat_2", "tau_1", "tau_2")


def _experiment(tmp_path: Path, bus: str, **kw: object) -> dict[str, list[float]]:
    m = run_experiment(Scenario(), "smc", "hosm", DURATION_S, tmp_path / bus, plots=False, bus=bus, **kw)  # type: ignore[arg-type]
    assert m["fault"] == "" and max(m["force_peak"]) > 1.0  # it reached the surface, no fault
    return load_trace(tmp_path / bus / "trace.npz")[0]


def test_the_experiment_runs_what_the_lockstep_daemon_runs(tmp_path: Path) -> None:
    """``wamrt experiment``'s path (in-process plant) against a ``ControlDaemon`` stepped lock-step over the
    CAN puck protocol on a virtual bus, same configuration and task: the same trace."""
    exp = _experiment(tmp_path, "inprocess", shadow_observers=())
    scen = Scenario()
    model, _ = resolve_nominal("identified")
    comp, _ = resolve_compensator("default")
    ld = LockstepDaemon(
        experiment_config(scen, "smc", 500.0), scen, model=model, compensator=comp, approach=False
    )
    got: dict[str, list[float]] = {k: [] for k in COMPARED}
    try:
        ld.bring_up(start_pose(scen, model))
        d = ld.daemon
        for _ in range(round(DURATION_S * 500.0)):
            d.step()
            tr = ld.plant.truth()
            est = d.cycle.est
            for name, v in (("q", tr.q), ("qd", tr.qd), ("f", tr.f_contact), ("f_hat", est.f_ext_hat)):
                got[f"{name}_1"].append(v[0])
                got[f"{name}_2"].append(v[1])
            got["tau_1"].append(d.cycle.tau[0])
            got["tau_2"].append(d.cycle.tau[1])
            ld.plant.advance()
    finally:
        ld.close()
    for k in COMPARED:
        np.testing.assert_array_equal(np.asarray(got[k]), np.asarray(exp[k]), err_msg=k)


def test_the_bus_plant_and_the_inprocess_plant_give_the_same_trace(tmp_path: Path) -> None:
    """The frames of a cycle (GET P, four replies, the packed torques) carry exactly what the in-process
    link hands the cycle: quantised positions, the pucks' torque units and clamps."""
    a = _experiment(tmp_path, "inprocess")
    b = _experiment(tmp_path, "virtual")
    for k in a:
        if k != "compute_us":
            np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


def test_fidelitys_lockstep_is_the_experiment_started_at_home(tmp_path: Path) -> None:
    """``wamrt experiment --start home`` and ``wamrt fidelity``'s lock-step run are the same run of the same
    scenario and task, and give the same figures."""
    m = run_experiment(Scenario(), "smc", "hosm", DURATION_S, tmp_path, plots=False, start="home")
    cols = load_trace(tmp_path / "trace.npz")[0]
    cfg = ProcessConfig()
    from wamrt.control.impedance import ImpedanceParams

    imp = [ImpedanceParams(*cfg.impedance.matrices())] * len(cols["t"])
    mine = trace_of_run(cols, imp, m["events"], 5, {"incomplete_cycles": 0.0})
    theirs = lockstep_trace(cfg, Scenario(emulator=cfg.emulator), DURATION_S)
    model = nominal_model("true")
    assert fidelity_metrics(mine, model) == fidelity_metrics(theirs, model)
    assert mine.cols == theirs.cols
