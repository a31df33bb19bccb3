"""``wamrt experiment``, ``wamrt fidelity``, ``wamrt identify`` and ``wamrt train``.

``identify`` and ``train`` write under the current directory by default (:data:`IDENTIFY_OUT`,
:data:`TRAIN_OUT`); the files the package ships (the daemon's default model and network) are written only
with ``--install``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from wamrt.cli_args import Renamed, number_in, positive, positive_int
from wamrt.config import Scenario
from wamrt.control.factory import CONTROLLER_NAMES
from wamrt.experiment import OBSERVER_KINDS, PAIRINGS, STARTS
from wamrt.settings import replace
from wamrt.validate import load_scenario

DURATION = number_in(0.0, 3600.0, "s", lo_open=True)
RATE = number_in(50.0, 2000.0, "Hz")
PLANTS = {"inprocess": "inprocess", "bus": "virtual"}
"""``--plant``: the emulated arm called directly, or through the CAN codec and the emulated pucks on
python-can's virtual bus (``run_experiment(bus=...)``)."""
SCENARIO_PLANT_HELP = (
    "scenario file whose [emulator] is the plant to run the excitation on (default: the default plant; "
    "the shipped ideal_plant scenario is the rigid-body one)"
)
IDENTIFY_OUT = Path("out/identify/identified.json")
TRAIN_OUT = Path("out/train/network.json")


def _check_modes(args: argparse.Namespace) -> None:
    """Refuse option combinations that mean nothing (ValueError: exit 2 with the reason)."""
    if args.compare and args.robustness:
        raise ValueError("--compare and --robustness are separate commands: give one")
    if args.pairing is not None and not args.compare:
        raise ValueError("--pairing needs --compare")
    if args.jobs is not None and not args.robustness:
        raise ValueError("--jobs needs --robustness")
    if args.scheduler is not None and not args.robustness:
        raise ValueError("--scheduler needs --robustness")
    if args.scheduler is not None and args.jobs is not None:
        raise ValueError("--jobs and --scheduler are exclusive: worker processes here, or a Dask cluster's")
    if args.small_ensemble_for_tests and not args.robustness:
        raise ValueError("--small-ensemble-for-tests needs --robustness")
    if args.calibrate and not args.robustness:
        raise ValueError("--calibrate needs --robustness (a single run takes --gravity-calibration FILE)")
    if args.robustness and args.gravity_calibration is not None:
        raise ValueError(
            "--gravity-calibration does not apply to --robustness (each cell is another plant): "
            "--calibrate calibrates each cell's gravity on its own plant"
        )
    if args.ensemble is not None and not (args.compare or args.robustness):
        raise ValueError("--ensemble needs --compare or --robustness")
    if args.start != "task" and (args.compare or args.robustness):
        raise ValueError("--start home is for a single run (the comparison and the map start on the task)")
    if args.robustness:
        # The map sets these itself: both controllers, the HOSM observer in process, and its model-kind
        # axis for the nominal model and the compensator.
        for opt, value, default in (
            ("--controller", args.controller, "smc"),
            ("--observer", args.observer, None),
            ("--plant", args.plant, "inprocess"),
            ("--nominal", args.nominal, "identified"),
            ("--compensator", args.compensator, "default"),
        ):
            if value != default:
                raise ValueError(
                    f"{opt} does not apply to --robustness (it runs smc and id with the hosm observer in "
                    "process, the nominal model and compensator of each cell's model kind)"
                )


CELL_CALIBRATION: Any = None
"""The map's ``--calibrate`` hook (``wamrt.experiment.robustness.CellCalibration``): the calibration package,
a layer above this one, registers ``wamrt.calibration.cell.calibrated_nominal`` here with its command."""


def _cell_calibration() -> Any:
    if CELL_CALIBRATION is None:
        raise ValueError("--calibrate needs the wamrt.calibration package, which did not register its hook")
    return CELL_CALIBRATION


def cmd_robustness(args: argparse.Namespace, scenario: Scenario, out: Path) -> int:
    """``--robustness``: the map into ``out``; the results page beside its parent gains its section."""
    import time

    from wamrt.experiment.progress import Progress
    from wamrt.experiment.results_doc import write_results_doc
    from wamrt.experiment.robustness import MIN_ENSEMBLE, Grid, run_map

    ensemble = MIN_ENSEMBLE if args.ensemble is None else args.ensemble
    if ensemble < MIN_ENSEMBLE and not args.small_ensemble_for_tests:
        raise ValueError(
            f"--ensemble {ensemble}: the robustness map needs at least {MIN_ENSEMBLE} members per cell "
            "(--small-ensemble-for-tests allows fewer, for tests only)"
        )
    t0 = time.monotonic()
    text = _text_out(args)
    progress = Progress(len(Grid().cells()) * ensemble, "robustness map", "members", json_output=args.json)
    data = run_map(
        out,
        ensemble=ensemble,
        jobs=args.jobs,
        seed=args.seed,
        duration=args.duration,
        rate_hz=args.rate,
        scenario=scenario,
        progress=progress,
        scheduler=args.scheduler,
        calibrate=_cell_calibration() if args.calibrate else None,
    )
    progress.close()
    wall = time.monotonic() - t0
    if args.json:
        print(json.dumps(data, indent=2, allow_nan=True))
    f = data["findings"]
    where = f" on {args.scheduler}" if args.scheduler else ""
    print(f"robustness map: {f['cells']} cells x {ensemble} members in {wall:.1f} s{where}", file=text)
    print(
        f"  claim (SMC / ID <= 0.5 on x and z) holds in {len(f['claim_holds'])} of {f['cells']} cells",
        file=text,
    )
    print(f"  SMC keeps I_e < 2 N (x and z, ensemble median) in {f['smc_below_2n_cells']} cells", file=text)
    print(f"  ID diverged in {len(f['diverged']['id'])} cells, SMC in {len(f['diverged']['smc'])}", file=text)
    if args.calibrate:
        failed = [
            c for c in f["diverged"]["smc"] if any(r.startswith("calibration failed") for r in c["reasons"])
        ]
        print(f"  of them, the gravity calibration failed in {len(failed)} cells (no runs)", file=text)
    print(f"map: {out / 'robustness.json'}", file=text)
    summary = out.parent / "summary.json"
    if summary.exists():
        doc = write_results_doc(summary, out.parent.parent / f"{out.parent.name}.md")
        print(f"results page: {doc}", file=text)
    return 0


def cmd_experiment(args: argparse.Namespace) -> int:
    _check_modes(args)
    scenario = load_scenario(args.scenario)
    compensator: str | None = None if args.compensator == "none" else args.compensator
    out = Path(args.out)
    if args.robustness:
        return cmd_robustness(args, scenario, out)
    text = _text_out(args)
    if args.compare:
        from wamrt.experiment.compare import PAPER_RUNS, RUNS, compare
        from wamrt.experiment.progress import Progress
        from wamrt.experiment.results_doc import write_results_doc

        pairing = args.pairing or "equal"
        ensemble = args.ensemble or 1
        # The paper pairing's runs go beside the equal one's: OUT/paper/ (its summary.json included).
        page_dir = out
        if pairing == "paper":
            out = out / "paper"
        progress = Progress(ensemble, "ensemble", "members", json_output=args.json, enabled=ensemble > 1)
        summary = compare(
            scenario,
            out,
            duration=args.duration,
            rate_hz=args.rate,
            observer=args.observer,
            seed=args.seed,
            bus=PLANTS[args.plant],
            nominal=args.nominal,
            compensator=compensator,
            ensemble=ensemble,
            progress=progress if ensemble > 1 else None,
            pairing=pairing,
            runs=RUNS if pairing == "equal" else PAPER_RUNS,
        )
        progress.close()
        # The page sits beside the output folder (docs/results -> docs/results.md), figures linked inside;
        # it shows the paper pairing (OUT/paper/) and the robustness map (OUT/robustness/) when present.
        doc = None
        if (page_dir / "summary.json").exists():
            doc = write_results_doc(page_dir / "summary.json", page_dir.parent / f"{page_dir.name}.md")
        if args.json:
            print(json.dumps(summary, indent=2, allow_nan=True))
        checks = summary.get("checks", {})
        for name, c in checks.items():
            if isinstance(c, dict) and "ok" in c:
                verdict = "PASS" if c["ok"] else "FAIL"
                print(
                    f"{verdict}  {name}: {_short(c.get('value'))} (limit {_short(c.get('limit'))})", file=text
                )
        ens = summary.get("ensemble")
        if ens:
            print(
                f"ensemble of {ens['members']} (start pose offsets k * {ens['offset_step_rad']:g} rad):",
                file=text,
            )
            for name, e in ens["checks"].items():
                print(
                    f"  {name}: median {_short(e['median'])}, range {_short(e['min'])} .. "
                    f"{_short(e['max'])}, passed {e['passed']}/{ens['members']}",
                    file=text,
                )
        print(f"summary: {out / 'summary.json'}", file=text)
        page = f"results page: {doc}" if doc else "results page: needs the equal pairing's summary.json"
        print(page, file=text)
        return 0
    from wamrt.experiment.runner import run_experiment

    m = run_experiment(
        scenario,
        controller=args.controller,
        observer=args.observer,
        duration=args.duration,
        out_dir=out,
        seed=args.seed,
        rate_hz=args.rate,
        bus=PLANTS[args.plant],
        nominal=args.nominal,
        compensator=compensator,
        start=args.start,
        gravity_calibration=args.gravity_calibration or "",
    )
    keys = (
        "controller",
        "observer",
        "wall_time_s",
        "realtime_factor",
        "frames_per_cycle",
        "impedance_error_rms",
        "force_peak",
        "force_estimate_rms_error",
        "velocity_estimate_rms_error",
        "chattering_index",
    )
    if args.json:
        print(json.dumps(m, indent=2, allow_nan=True))
    for k in keys:
        if k in m:
            print(f"{k:>28}: {_short(m[k])}", file=text)
    print(f"metrics: {out / 'metrics.json'}", file=text)
    return 0


def _text_out(args: argparse.Namespace) -> Any:
    """Where the human-readable lines go: stdout, or stderr when stdout carries ``--json``."""
    return sys.stderr if args.json else sys.stdout


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_short(x) for x in v) + "]"
    return json.dumps(v) if isinstance(v, dict) else str(v)


def output_path(out: str | None, install: bool, default: Path, shipped: Path) -> Path:
    """Where ``identify`` / ``train`` write: ``--out``, else ``default`` (under the current directory); the
    ``shipped`` file only with ``--install`` (ValueError otherwise, before anything runs)."""
    if install and out is not None:
        raise ValueError("--install writes the shipped file; give it or --out, not both")
    if install:
        return shipped
    path = Path(out) if out is not None else default
    if path.resolve() == shipped.resolve():
        raise ValueError(
            f"{path} is the shipped file the daemon loads by default: give --install to replace it"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _written(what: str, path: Path, install: bool, key: str) -> str:
    if install:
        return f"{what}: {path} (installed: the daemon's default from now on)"
    return f'{what}: {path} (the shipped one is unchanged; use it with {key} = "{path}", or --install)'


def cmd_identify(args: argparse.Namespace) -> int:
    from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH
    from wamrt.experiment.identify import identify

    out = output_path(args.out, args.install, IDENTIFY_OUT, DEFAULT_IDENTIFIED_PATH)
    em = load_scenario(args.scenario).emulator if args.scenario else None
    result = identify(
        out_path=out, duration=args.duration, seed=args.seed, verbose=not args.json, emulator=em
    )
    if args.json:
        print(json.dumps(result, indent=2, allow_nan=True))
    print(_written("identified set", out, args.install, "[daemon] model"), file=_text_out(args))
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH, DEFAULT_NETWORK_PATH
    from wamrt.compensator.network import N_HIDDEN, RIPPLE_ORDERS
    from wamrt.experiment.identify import TRAIN_EPOCHS, TRAIN_LR, require_torch, train

    require_torch()
    out = output_path(args.out, args.install, TRAIN_OUT, DEFAULT_NETWORK_PATH)
    report = train(
        out_path=out,
        identified_path=args.identified or DEFAULT_IDENTIFIED_PATH,
        duration=args.duration,
        epochs=args.epochs or TRAIN_EPOCHS,
        seed=args.seed,
        lr=args.lr or TRAIN_LR,
        hidden=args.hidden or N_HIDDEN,
        verbose=not args.json,
        emulator=load_scenario(args.scenario).emulator if args.scenario else None,
        plots=args.plots,
        ripple_orders=RIPPLE_ORDERS if args.ripple else (),
    )
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=True))
    print(_written("network", out, args.install, "[daemon] compensator"), file=_text_out(args))
    return 0


def cmd_fidelity(args: argparse.Namespace) -> int:
    import functools
    import sys

    from wamrt.experiment.fidelity import format_report, run_fidelity
    from wamrt.experiment.progress import Progress
    from wamrt.validate import load_config

    cfg = load_config(args.config, artifacts=True)
    scenario = load_scenario(args.scenario) if args.scenario else Scenario(emulator=cfg.emulator)
    if args.rate is not None:
        cfg = replace(cfg, loop=replace(cfg.loop, rate_hz=args.rate))
    res = run_fidelity(
        cfg,
        scenario,
        args.duration,
        progress=lambda s: print(f"wamrt fidelity: {s}", file=sys.stderr),
        out_dir=Path(args.out) if args.out else None,
        ensemble=args.ensemble,
        bar=functools.partial(Progress, json_output=args.json),
        repeat=args.repeat,
    )
    if args.json:
        print(json.dumps(res, indent=2, allow_nan=True))
    else:
        print(format_report(res))
    return 0


def register(sub: Any) -> None:
    c = sub.add_parser(
        "experiment",
        help="headless, deterministic lock-step run of the paper scenario (metrics, trace, plots)",
    )
    c.add_argument("--controller", choices=CONTROLLER_NAMES, default="smc")
    c.add_argument(
        "--observer",
        choices=OBSERVER_KINDS,
        default=None,
        help="default: hosm; truth*: ground truth (all, or one HOSM output), for diagnosis only",
    )
    c.add_argument("--scenario", help="scenario file (TOML); default: the paper scenario")
    c.add_argument("--duration", type=DURATION, default=10.0, help="simulated seconds (default 10)")
    c.add_argument("--rate", type=RATE, default=500.0, help="control rate, Hz (default 500)")
    c.add_argument("--out", default="out/experiment", help="output directory")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument(
        "--start",
        choices=STARTS,
        default="task",
        help="task: at rest at the paper's start pose, the paper's motion at once (the paper's figures); "
        "home: at the WAM's power-on pose, the daemon's approach first, then its looping task (what make run "
        "does; wamrt fidelity's lock-step run) (default task)",
    )
    c.add_argument(
        "--plant",
        choices=tuple(PLANTS),
        default="inprocess",
        help="inprocess: the emulated arm called directly; bus: through the CAN codec and the emulated "
        "pucks on python-can's virtual bus (default inprocess)",
    )
    c.add_argument(
        "--bus",
        action=Renamed,
        new="--plant inprocess|bus (--bus is the CAN interface of daemon, emulator, demo)",
    )
    c.add_argument(
        "--nominal",
        default="identified",
        help="datasheet | true | identified | identified_coulomb (the Eq. (1) fit) | PATH",
    )
    c.add_argument("--compensator", default="default", help="none | default | PATH (network weights)")
    c.add_argument(
        "--gravity-calibration",
        metavar="F",
        default=None,
        help="a gravity calibration file (wamrt calibrate) whose gravity replaces the nominal model's, as "
        "[daemon] gravity_calibration does (single runs; default: none)",
    )
    c.add_argument("--compare", action="store_true", help="run smc, id, position (+ sign SMC) and compare")
    c.add_argument(
        "--ensemble",
        type=positive_int,
        default=None,
        help="with --compare: repeat it N times from start poses 1e-9 rad apart; report each check's spread "
        "(default 1); with --robustness: members per cell (default and minimum 8)",
    )
    c.add_argument(
        "--pairing",
        choices=PAIRINGS,
        default=None,
        help="with --compare: equal (default: every run the same model and compensator) | paper (the ID run "
        "with the identified Eq. (1) model and no network, as Eq. (40); written to OUT/paper/)",
    )
    c.add_argument(
        "--robustness",
        action="store_true",
        help="the SMC / ID map over model errors the controllers do not know (link mass and inertia, joint "
        "friction, tool payload, nominal-model kind): OUT/robustness.json and figures",
    )
    c.add_argument(
        "--jobs",
        type=positive_int,
        default=None,
        help="with --robustness: worker processes (default: all CPUs)",
    )
    c.add_argument(
        "--scheduler",
        metavar="ADDR",
        default=None,
        help="with --robustness, instead of --jobs: the address of a Dask scheduler (tcp://HOST:8786) whose "
        "workers run the map, or local:N for a loopback cluster of N worker processes; every worker needs "
        "the same wamrt (needs wamrt[distributed])",
    )
    c.add_argument(
        "--calibrate",
        action="store_true",
        help="with --robustness: first run the gravity calibration (wamrt calibrate --lockstep) on each "
        "cell's plant and give both controllers its gravity, as an operator calibrates after fitting a tool",
    )
    c.add_argument(
        "--small-ensemble-for-tests",
        action="store_true",
        help="with --robustness: allow --ensemble below 8 (tests only; such a map is not a result)",
    )
    c.add_argument("--json", action="store_true", help="print the metrics (summary, map) as JSON")
    c.set_defaults(func=cmd_experiment)

    c = sub.add_parser(
        "fidelity",
        help="the live stack (emulator + daemon, real time) against the lock-step run of the same scenario",
        description="Runs the emulator and the daemon as processes in real time for --duration s after the "
        "pendant's activate, records wam/<arm>/state and the emulator's per-cycle ground truth "
        "(wam/<arm>/sim/cycles), then the same daemon lock-step against the same emulated arm for the same "
        "duration, and prints the same figures for both with the live / lock-step ratio.",
    )
    c.add_argument("--config", help="configuration file (TOML) of the daemon (both runs)")
    c.add_argument("--scenario", help="scenario file (TOML): its [emulator] table (surface, friction...)")
    c.add_argument(
        "--duration", type=DURATION, default=40.0, help="seconds of each run (default 40: 2 paper runs)"
    )
    c.add_argument("--rate", type=RATE, default=None, help="control rate, Hz (default: the configuration's)")
    c.add_argument("--json", action="store_true", help="print JSON")
    c.add_argument(
        "--out",
        help="directory for the result with its provenance (fidelity.json, what python -m "
        "wamrt.experiment.fidelity_table renders), the figure of both runs and their paired cycles and "
        "events",
    )
    c.add_argument(
        "--ensemble",
        type=positive_int,
        default=1,
        help="repeat the lock-step run N times from start poses 1e-9 rad apart, each sampled at another "
        "telemetry phase: medians and ranges",
    )
    c.add_argument(
        "--repeat",
        type=positive_int,
        default=1,
        help="N live runs one after another against the one lock-step ensemble: the live medians and ranges, "
        "every fault, and how many live runs fall outside the lock-step range widened by 25 %% (default 1)",
    )
    c.set_defaults(func=cmd_fidelity)

    c = sub.add_parser("identify", help="excitation run on the emulator and least-squares identification")
    c.add_argument("--out", help=f"output JSON (default {IDENTIFY_OUT}, under the current directory)")
    c.add_argument(
        "--install", action="store_true", help="write the shipped identified set (the daemon's default model)"
    )
    c.add_argument("--duration", type=DURATION, default=60.0, help="excitation run, s (default 60)")
    c.add_argument("--seed", type=int, default=1)
    c.add_argument("--scenario", help=SCENARIO_PLANT_HELP)
    c.add_argument("--json", action="store_true", help="print the result as JSON")
    c.set_defaults(func=cmd_identify)

    c = sub.add_parser(
        "train",
        help="train the neural torque compensator on identified-model residuals (needs wamrt[train])",
    )
    c.add_argument("--out", help=f"output JSON weights (default {TRAIN_OUT}, under the current directory)")
    c.add_argument(
        "--install", action="store_true", help="write the shipped network (the daemon's default compensator)"
    )
    c.add_argument("--identified", help="identified set to train against (default: the shipped one)")
    c.add_argument("--duration", type=DURATION, default=60.0, help="excitation run, s (default 60)")
    c.add_argument("--epochs", type=positive_int, help="default 4000 (identify.TRAIN_EPOCHS)")
    c.add_argument("--lr", type=positive, help="Adam learning rate, default 0.05 (identify.TRAIN_LR)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument(
        "--hidden",
        type=positive_int,
        help="hidden units (default 8, the paper's network; other sizes are variants, e.g. to see whether a "
        "residual is beyond the network's capacity or beyond what (q, qd, qdd) determine)",
    )
    c.add_argument("--scenario", help=SCENARIO_PLANT_HELP)
    c.add_argument(
        "--ripple",
        action="store_true",
        help="also fit a linear ripple head on the motor angles (sin / cos of 6 and 12 cycles per motor "
        "turn; not the paper's network): the torque ripple a network of (q, qd, qdd) cannot represent",
    )
    c.add_argument(
        "--plots",
        help="folder for the paper's Figs. 4-5 over the held-out run (fig04_torque_q1.png, "
        "fig05_torque_q2.png; the results page shows them from docs/results)",
    )
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.set_defaults(func=cmd_train)
