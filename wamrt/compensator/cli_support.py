"""The ``wamrt identify`` and ``wamrt train`` workflows: excitation runs on the emulator, least squares,
network training, held-out torque-residual report (RMS per joint, N m), JSON artifacts.

Held-out data: a separate excitation run of the same family (same settings, seed ``HELD_OUT_SEED``, so other
phases and a different motion), never samples of the training run. Residuals are against the measured
torque smoothed like the derivative estimates (``tau``); ``raw_torque`` repeats them against the unfiltered
torque. ``all`` uses every sample; ``moving`` only a joint's samples with estimated |qd| >= STICK_SPEED;
``stiction`` the others, where the friction is a reaction torque no model of (q, qd, qdd) can predict.
Model predictions are filtered like the measured torque (``identification.predict_torque``).

Models in the reports: ``datasheet`` (the nominal start), ``identified_coulomb`` (least squares of the
paper's Eq. (1): rigid body + Coulomb + viscous, rows slower than 0.15 rad/s left out), ``identified`` (the
shipped set: Stribeck-aware least squares, ``stribeck_least_squares``), ``identified_plus_network``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH, DEFAULT_NETWORK_PATH
from wamrt.compensator.identification import (
    BASE_NAMES,
    STICK_SPEED,
    ExcitationData,
    ExcitationSettings,
    StribeckFit,
    base_model,
    excitation_run,
    least_squares,
    physical_params,
    predict_torque,
    rms_per_joint,
    stribeck_least_squares,
)
from wamrt.compensator.network import N_HIDDEN, NeuralCompensator, train_network
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import DATASHEET_PARAMS

TRAIN_SEED = 1
HELD_OUT_SEED = 2


def torch_threads(n: int) -> None:
    """Keep training modest on a shared machine."""
    import torch

    torch.set_num_threads(n)


def _run(label: str, st: ExcitationSettings, seed: int) -> ExcitationData:
    bar = tqdm(total=round(st.duration * st.rate_hz), desc=label, unit="cyc", leave=False)
    last = [0]

    def progress(k: int, n: int) -> None:
        bar.update(k - last[0])
        last[0] = k

    try:
        return excitation_run(st, seed, progress).trimmed(1.0)
    finally:
        bar.close()


def _rms_masked(residual: np.ndarray, mask: np.ndarray) -> list[float]:
    return [float(np.sqrt(np.mean(residual[mask[:, i], i] ** 2))) for i in range(2)]


def residual_report(held: ExcitationData, predictions: dict[str, np.ndarray]) -> dict[str, Any]:
    """RMS per joint (N m) of tau - prediction for each named (n, 2) prediction, on all samples, moving
    samples, stiction samples, and against the raw torque."""
    mv = held.moving(STICK_SPEED)
    out: dict[str, Any] = {"stick_speed_rad_s": STICK_SPEED, "stiction_fraction": list(1.0 - mv.mean(0))}
    for subset in ("all", "moving", "stiction", "raw_torque"):
        out[subset] = {}
        for name, pred in predictions.items():
            if subset == "raw_torque":
                out[subset][name] = rms_per_joint(held.tau_raw - pred)
            elif subset == "all":
                out[subset][name] = rms_per_joint(held.tau - pred)
            else:
                m = mv if subset == "moving" else ~mv
                out[subset][name] = _rms_masked(held.tau - pred, m)
    return out


def _print_report(report: dict[str, Any]) -> None:
    sf = report["stiction_fraction"]
    print(
        "held-out RMS torque residual, N m (stiction samples, "
        f"|qd_hat| < {report['stick_speed_rad_s']} rad/s: q1 {100 * sf[0]:.1f} %, q2 {100 * sf[1]:.1f} %)"
    )
    for subset in ("all", "moving", "stiction", "raw_torque"):
        for name, v in report[subset].items():
            print(f"  {subset:10s} {name:24s} q1 {v[0]:.4f}  q2 {v[1]:.4f}")


def load_identified(path: str | Path = DEFAULT_IDENTIFIED_PATH) -> PlanarWamModel:
    """The exact base-parameter model of an ``identify`` output (with its Stribeck term, if any)."""
    data = json.loads(Path(path).read_text())
    theta = np.array([data["base"][k] for k in BASE_NAMES])
    sb = data.get("stribeck")
    fit = StribeckFit(tuple(sb["excess"]), tuple(sb["vs"])) if sb else StribeckFit()
    return base_model(theta, stribeck=fit)


def coulomb_model(data: ExcitationData) -> PlanarWamModel:
    """The paper's Eq. (1) least squares (Coulomb + viscous friction) on ``data``: the reports' baseline."""
    theta, _ = least_squares(data.q, data.qd, data.qdd, data.tau)
    return base_model(theta)


def identify(
    out_path: str | Path = DEFAULT_IDENTIFIED_PATH,
    duration: float = 60.0,
    seed: int = TRAIN_SEED,
    verbose: bool = True,
) -> dict[str, Any]:
    """Excitation run, least squares; write {base, params, held_out_rms} JSON to ``out_path``."""
    st = ExcitationSettings(duration=duration)
    data = _run("excitation", st, seed)
    held = _run("held-out", ExcitationSettings(duration=max(20.0, duration / 2)), HELD_OUT_SEED)
    theta, fit, cond = stribeck_least_squares(
        data.q, data.qd, data.qdd, data.tau, data.qd_dry, data.smoothing
    )
    model = base_model(theta, stribeck=fit)
    ds = PlanarWamModel.from_params(DATASHEET_PARAMS)
    report = residual_report(
        held,
        {
            "datasheet": predict_torque(ds, held),
            "identified_coulomb": predict_torque(coulomb_model(data), held),
            "identified": predict_torque(model, held),
        },
    )
    out = {
        "base": dict(zip(BASE_NAMES, (float(v) for v in theta), strict=True)),
        "stribeck": {"excess": list(fit.excess), "vs": list(fit.vs)},
        "params": physical_params(theta, stribeck=fit).to_dict(),
        "condition_number": cond,
        "held_out_rms_torque_residual": report,
        "excitation": {"duration_s": duration, "seed": seed, "held_out_seed": HELD_OUT_SEED},
    }
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    Path(out_path).write_text(json.dumps(out, indent=2) + "\n")
    if verbose:
        _print_report(report)
    return out


def train(
    out_path: str | Path = DEFAULT_NETWORK_PATH,
    identified_path: str | Path = DEFAULT_IDENTIFIED_PATH,
    duration: float = 60.0,
    epochs: int = 2000,
    seed: int = 0,
    verbose: bool = True,
    hidden: int = N_HIDDEN,
) -> dict[str, Any]:
    """Train the 6-8-2 network on tau - tau_identified from a fresh excitation run (the identification's
    run, seed ``TRAIN_SEED``), leaving each joint's stiction samples out of its loss; print and return the
    held-out RMS residual per joint for the datasheet model, the identified model, identified + network."""
    model = load_identified(identified_path)
    data = _run("excitation", ExcitationSettings(duration=duration), TRAIN_SEED)
    held = _run("held-out", ExcitationSettings(duration=max(20.0, duration / 2)), HELD_OUT_SEED)
    res = data.tau - predict_torque(model, data)
    x = np.hstack([data.q, data.qd, data.qdd])
    torch_threads(2)
    bar = tqdm(total=epochs, desc="training", unit="epoch", leave=False)
    last = [0]

    def progress(epoch: int, loss: float) -> None:
        bar.update(epoch + 1 - last[0])
        last[0] = epoch + 1
        bar.set_postfix(loss=f"{loss:.4f}")

    try:
        w = train_network(
            x, res, epochs=epochs, seed=seed, progress=progress, hidden=hidden, mask=data.moving(STICK_SPEED)
        )
    finally:
        bar.close()
    net = NeuralCompensator(w)
    ds = PlanarWamModel.from_params(DATASHEET_PARAMS)
    tau_id = predict_torque(model, held)
    pred = np.array(
        [
            net.predict((r[0], r[1]), (r[2], r[3]), (r[4], r[5]))
            for r in np.hstack([held.q, held.qd, held.qdd])
        ]
    )
    report = residual_report(
        held,
        {
            "datasheet": predict_torque(ds, held),
            "identified_coulomb": predict_torque(coulomb_model(data), held),
            "identified": tau_id,
            "identified_plus_network": tau_id + pred,
        },
    )
    net.to_json(
        out_path,
        {
            "held_out_rms_torque_residual": report,
            "epochs": epochs,
            "seed": seed,
            "hidden": hidden,
            "excitation": {"duration_s": duration, "seed": TRAIN_SEED, "held_out_seed": HELD_OUT_SEED},
        },
    )
    if verbose:
        _print_report(report)
    return report
