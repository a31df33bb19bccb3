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
shipped set: Stribeck-aware least squares, ``stribeck_least_squares``), ``identified_plus_network``,
``identified_coulomb_plus_network`` (the paper's pairing: Eq. (1) and a network trained on its residual) and
``plant`` (the emulator's own parameters and joint friction: the floor of what any model of (q, qd, qdd)
reaches through this data's smoothing). ``compensation`` in a train report: per joint, on moving samples,
the fraction of each pairing's identified residual that its network removes and the datasheet residual
over identified + network."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH, DEFAULT_NETWORK_PATH
from wamrt.compensator.identification import (
    BASE_NAMES,
    STICK_SPEED,
    ExcitationData,
    ExcitationSettings,
    StribeckFit,
    base_model,
    least_squares,
    physical_params,
    predict_torque,
    rms_per_joint,
    stribeck_least_squares,
)
from wamrt.compensator.network import N_HIDDEN, NeuralCompensator, train_network
from wamrt.config import EmulatorSettings
from wamrt.experiment.excitation import excitation_run
from wamrt.experiment.progress import Progress
from wamrt.experiment.provenance import provenance
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import DATASHEET_PARAMS, TRUE_PARAMS

TRAIN_SEED = 1
HELD_OUT_SEED = 2
#: Training defaults of ``wamrt train`` (Adam, cosine schedule): measured on the held-out run, 1500 epochs at
#: 0.02 left the paper pairing's q2 network short of its fit (0.018-0.020 instead of 0.012-0.013 N m).
TRAIN_EPOCHS = 4000
TRAIN_LR = 0.05


TORCH_MISSING = "training needs torch, which the daemon does not: pip install 'wamrt[train]'"


def require_torch() -> None:
    """Raise ValueError (:data:`TORCH_MISSING`) when torch cannot be imported, before any excitation run."""
    try:
        import torch  # noqa: F401
    except ImportError:
        raise ValueError(TORCH_MISSING) from None


def torch_threads(n: int) -> None:
    """Keep training modest on a shared machine."""
    import torch

    torch.set_num_threads(n)


def _run(
    label: str,
    st: ExcitationSettings,
    seed: int,
    show: bool = True,
    emulator: EmulatorSettings | None = None,
) -> ExcitationData:
    """An excitation run on ``emulator``'s plant (default: the default plant), its progress on stderr
    (``show``)."""
    with Progress(round(st.duration * st.rate_hz), label, "cycles", enabled=show, leave=False) as bar:
        return excitation_run(st, seed, bar, emulator).trimmed(1.0)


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
            print(f"  {subset:10s} {name:32s} q1 {v[0]:.4f}  q2 {v[1]:.4f}")
    for base, c in report.get("compensation", {}).items():
        red, dr = c["reduction"], c["datasheet_ratio"]
        print(
            f"compensation, moving samples, network over {base}: residual {100 * red[0]:.1f} % / "
            f"{100 * red[1]:.1f} % lower (q1 / q2); datasheet residual {dr[0]:.1f} / {dr[1]:.1f} times higher"
        )


def plant_model() -> PlanarWamModel:
    """The emulator's own model: ``TRUE_PARAMS`` with the world's joint friction (Coulomb, Stribeck peak,
    viscous). Diagnostics only: the residual floor of the reports, never a nominal model."""
    from sim_backend.drivers import world_config
    from wamrt.config import EmulatorSettings

    fr = world_config(EmulatorSettings(surface=False)).friction
    p = TRUE_PARAMS.with_(
        name="plant",
        fc1=fr.coulomb[0],
        fc2=fr.coulomb[1],
        fv1=fr.viscous[0],
        fv2=fr.viscous[1],
        fs1=fr.static[0],
        fs2=fr.static[1],
        vs1=fr.stribeck_velocity[0],
        vs2=fr.stribeck_velocity[1],
    )
    return PlanarWamModel.from_params(p)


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


def coulomb_entry(data: ExcitationData) -> dict[str, Any]:
    """The Eq. (1) fit of ``data`` as stored beside the identified set (``coulomb`` in its JSON): base
    parameters and the physical set the ``identified_coulomb`` nominal model is built from."""
    theta, _ = least_squares(data.q, data.qd, data.qdd, data.tau)
    return {
        "base": dict(zip(BASE_NAMES, (float(v) for v in theta), strict=True)),
        "params": physical_params(theta, name="identified_coulomb").to_dict(),
    }


def identify(
    out_path: str | Path = DEFAULT_IDENTIFIED_PATH,
    duration: float = 60.0,
    seed: int = TRAIN_SEED,
    verbose: bool = True,
    emulator: EmulatorSettings | None = None,
) -> dict[str, Any]:
    """Excitation run, least squares; write {base, stribeck, params, condition_number, coulomb (the paper's
    Eq. (1) fit of the same run: the ``identified_coulomb`` nominal model), held_out_rms_torque_residual,
    excitation} JSON to ``out_path``. ``emulator``: the plant to identify (a scenario's ``[emulator]``;
    default: the default plant)."""
    st = ExcitationSettings(duration=duration)
    data = _run("excitation", st, seed, verbose, emulator)
    held_st = ExcitationSettings(duration=max(20.0, duration / 2))
    held = _run("held-out", held_st, HELD_OUT_SEED, verbose, emulator)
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
            "plant": predict_torque(plant_model(), held),
        },
    )
    out = {
        "base": dict(zip(BASE_NAMES, (float(v) for v in theta), strict=True)),
        "stribeck": {"excess": list(fit.excess), "vs": list(fit.vs)},
        "params": physical_params(theta, stribeck=fit).to_dict(),
        "condition_number": cond,
        "coulomb": coulomb_entry(data),
        "held_out_rms_torque_residual": report,
        "excitation": {"duration_s": duration, "seed": seed, "held_out_seed": HELD_OUT_SEED},
        "provenance": provenance(),
    }
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    Path(out_path).write_text(json.dumps(out, indent=2) + "\n")
    if verbose:
        _print_report(report)
    return out


def _fit_network(
    label: str,
    data: ExcitationData,
    model: PlanarWamModel,
    epochs: int,
    lr: float,
    seed: int,
    hidden: int,
    show: bool = True,
    ripple_orders: tuple[int, ...] = (),
) -> NeuralCompensator:
    """The network trained on ``data.tau - model`` (each joint's stiction samples out of its loss), its
    progress on stderr (``show``); with the ripple head of ``ripple_orders`` (``network``)."""
    res = data.tau - predict_torque(model, data)
    x = np.hstack([data.q, data.qd, data.qdd])
    with Progress(epochs, label, "epochs", enabled=show, leave=False) as bar:
        w = train_network(
            x,
            res,
            epochs=epochs,
            lr=lr,
            seed=seed,
            progress=lambda epoch, loss: bar.update(epoch + 1, postfix=f"loss {loss:.4f}"),
            hidden=hidden,
            mask=data.moving(STICK_SPEED),
            ripple_orders=ripple_orders,
        )
    return NeuralCompensator(w)


def network_torque(net: NeuralCompensator, data: ExcitationData) -> np.ndarray:
    """(n, 2) dtau (N m) of ``net`` along a recorded run's (q, qd, qdd)."""
    return np.array(
        [
            net.predict((r[0], r[1]), (r[2], r[3]), (r[4], r[5]))
            for r in np.hstack([data.q, data.qd, data.qdd])
        ]
    )


#: (identified + network, identified alone) pairs of a train report's ``compensation`` summary.
PAIRINGS = (
    ("identified_plus_network", "identified"),
    ("identified_coulomb_plus_network", "identified_coulomb"),
)


def compensation_summary(report: dict[str, Any]) -> dict[str, Any]:
    """Per pairing, on the moving samples of a residual report, per joint: ``reduction`` =
    1 - RMS(identified + network) / RMS(identified), ``datasheet_ratio`` = RMS(datasheet) / RMS(identified +
    network)."""
    mv = report["moving"]
    out: dict[str, Any] = {}
    for net_name, base_name in PAIRINGS:
        if net_name in mv and base_name in mv:
            out[base_name] = {
                "reduction": [1.0 - mv[net_name][i] / mv[base_name][i] for i in range(2)],
                "datasheet_ratio": [mv["datasheet"][i] / mv[net_name][i] for i in range(2)],
            }
    return out


def train(
    out_path: str | Path = DEFAULT_NETWORK_PATH,
    identified_path: str | Path = DEFAULT_IDENTIFIED_PATH,
    duration: float = 60.0,
    epochs: int = TRAIN_EPOCHS,
    seed: int = 0,
    verbose: bool = True,
    hidden: int = N_HIDDEN,
    lr: float = TRAIN_LR,
    emulator: EmulatorSettings | None = None,
    plots: str | Path | None = None,
    ripple_orders: tuple[int, ...] = (),
) -> dict[str, Any]:
    """Train the 6-8-2 network on tau - tau_identified from a fresh excitation run (the identification's
    run, seed ``TRAIN_SEED``), leaving each joint's stiction samples out of its loss, and write it to
    ``out_path``. For the report, a second network of the same settings is trained on the residual of the
    paper's Eq. (1) least squares of the same run (the paper's pairing; not written). Print and return the
    held-out RMS residual per joint of every model, with the ``compensation`` summary. ``plots``: a folder for
    the paper's Figs. 4-5 over the held-out run (:mod:`wamrt.experiment.compensation_plots`).
    ``ripple_orders``: both networks also fit the ripple head of those orders (``wamrt.compensator.network``;
    not the paper's network)."""
    require_torch()
    model = load_identified(identified_path)
    data = _run("excitation", ExcitationSettings(duration=duration), TRAIN_SEED, verbose, emulator)
    held_st = ExcitationSettings(duration=max(20.0, duration / 2))
    held = _run("held-out", held_st, HELD_OUT_SEED, verbose, emulator)
    torch_threads(2)
    net = _fit_network("training", data, model, epochs, lr, seed, hidden, verbose, ripple_orders)
    eq1 = coulomb_model(data)
    net_eq1 = _fit_network(
        "training, Eq. (1) pairing", data, eq1, epochs, lr, seed, hidden, verbose, ripple_orders
    )
    ds = PlanarWamModel.from_params(DATASHEET_PARAMS)
    tau_id = predict_torque(model, held)
    tau_eq1 = predict_torque(eq1, held)
    report = residual_report(
        held,
        {
            "datasheet": predict_torque(ds, held),
            "identified_coulomb": tau_eq1,
            "identified_coulomb_plus_network": tau_eq1 + network_torque(net_eq1, held),
            "identified": tau_id,
            "identified_plus_network": tau_id + network_torque(net, held),
            "plant": predict_torque(plant_model(), held),
        },
    )
    report["compensation"] = compensation_summary(report)
    if plots is not None:
        from wamrt.experiment.compensation_plots import plot_compensation

        plot_compensation(
            Path(plots),
            held.t,
            held.tau,
            {
                "datasheet": predict_torque(ds, held),
                "identified": tau_id,
                "identified + network": tau_id + network_torque(net, held),
            },
        )
    net.to_json(
        out_path,
        {
            "held_out_rms_torque_residual": report,
            "epochs": epochs,
            "lr": lr,
            "seed": seed,
            "hidden": hidden,
            "ripple_orders": list(ripple_orders),
            "excitation": {"duration_s": duration, "seed": TRAIN_SEED, "held_out_seed": HELD_OUT_SEED},
            "provenance": provenance(),
        },
    )
    if verbose:
        _print_report(report)
    return report
