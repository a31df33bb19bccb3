"""The ``wamrt identify`` and ``wamrt train`` workflows: excitation runs on the emulator, least squares,
network training, held-out torque-residual report (RMS per joint, N m), JSON artifacts."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH, DEFAULT_NETWORK_PATH
from wamrt.compensator.identification import (
    BASE_NAMES,
    ExcitationData,
    ExcitationSettings,
    base_model,
    excitation_run,
    least_squares,
    model_torque,
    physical_params,
    rms_per_joint,
)
from wamrt.compensator.network import NeuralCompensator, train_network
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import DATASHEET_PARAMS

TRAIN_SEED = 1
HELD_OUT_SEED = 2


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


def load_identified(path: str | Path = DEFAULT_IDENTIFIED_PATH) -> PlanarWamModel:
    """The exact base-parameter model of an ``identify`` output."""
    data = json.loads(Path(path).read_text())
    theta = np.array([data["base"][k] for k in BASE_NAMES])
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
    theta, cond = least_squares(data.q, data.qd, data.qdd, data.tau)
    model = base_model(theta)
    ds = PlanarWamModel.from_params(DATASHEET_PARAMS)
    report = {
        "datasheet": rms_per_joint(held.tau - model_torque(ds, held.q, held.qd, held.qdd)),
        "identified": rms_per_joint(held.tau - model_torque(model, held.q, held.qd, held.qdd)),
    }
    out = {
        "base": dict(zip(BASE_NAMES, (float(v) for v in theta), strict=True)),
        "params": physical_params(theta).to_dict(),
        "condition_number": cond,
        "held_out_rms_torque_residual": report,
        "excitation": {"duration_s": duration, "seed": seed, "held_out_seed": HELD_OUT_SEED},
    }
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    Path(out_path).write_text(json.dumps(out, indent=2) + "\n")
    if verbose:
        print(f"held-out RMS torque residual (N m, q1 q2): datasheet {report['datasheet']}")
        print(f"                                        identified {report['identified']}")
    return out


def train(
    out_path: str | Path = DEFAULT_NETWORK_PATH,
    identified_path: str | Path = DEFAULT_IDENTIFIED_PATH,
    duration: float = 60.0,
    epochs: int = 1500,
    seed: int = 0,
    verbose: bool = True,
) -> dict[str, Any]:
    """Train the 6-8-2 network on tau - tau_identified from a fresh excitation run; print and return the
    held-out RMS residual per joint for the datasheet model, the identified model, identified + network."""
    model = load_identified(identified_path)
    data = _run("excitation", ExcitationSettings(duration=duration), TRAIN_SEED)
    held = _run("held-out", ExcitationSettings(duration=max(20.0, duration / 2)), HELD_OUT_SEED)
    res = data.tau - model_torque(model, data.q, data.qd, data.qdd)
    x = np.hstack([data.q, data.qd, data.qdd])
    bar = tqdm(total=epochs, desc="training", unit="epoch", leave=False)
    last = [0]

    def progress(epoch: int, loss: float) -> None:
        bar.update(epoch + 1 - last[0])
        last[0] = epoch + 1
        bar.set_postfix(loss=f"{loss:.4f}")

    try:
        w = train_network(x, res, epochs=epochs, seed=seed, progress=progress)
    finally:
        bar.close()
    net = NeuralCompensator(w)
    ds = PlanarWamModel.from_params(DATASHEET_PARAMS)
    res_h = held.tau - model_torque(model, held.q, held.qd, held.qdd)
    pred = np.array(
        [
            net.predict((r[0], r[1]), (r[2], r[3]), (r[4], r[5]))
            for r in np.hstack([held.q, held.qd, held.qdd])
        ]
    )
    report = {
        "datasheet": rms_per_joint(held.tau - model_torque(ds, held.q, held.qd, held.qdd)),
        "identified": rms_per_joint(res_h),
        "identified_plus_network": rms_per_joint(res_h - pred),
    }
    net.to_json(out_path, {"held_out_rms_torque_residual": report, "epochs": epochs, "seed": seed})
    if verbose:
        for k, v in report.items():
            print(f"held-out RMS torque residual {k:24s} q1 {v[0]:.4f} N m, q2 {v[1]:.4f} N m")
    return report
