"""``wamrt calibrate``: the gravity calibration, live (the running daemon of ``--config``'s arm) or
``--lockstep`` (the daemon's cycle against the emulated arm in this process, ``--payload-kg`` on it)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from wamrt.cli_args import number_in

DURATION = number_in(0.0, 3600.0, "s", lo_open=True)


def cmd_calibrate(args: argparse.Namespace) -> int:
    from wamrt.calibration.procedure import ProcedureSettings, run_procedure
    from wamrt.experiment.provenance import provenance
    from wamrt.gravity.calfile import calibrated_model
    from wamrt.validate import load_config

    made = provenance()  # the code that ran, for a stored --json result
    cfg = load_config(args.config, artifacts=True)
    settings = ProcedureSettings(hold_s=args.hold, settle_s=args.settle)
    say = print if not args.json else (lambda line: print(line, file=sys.stderr))
    report: dict[str, Any] = {}
    if args.lockstep:
        from wamrt.calibration.lockstep import calibrate_lockstep, free_space_force
        from wamrt.config import Scenario
        from wamrt.rt.service import daemon_model, load_compensator
        from wamrt.settings import replace

        scenario = Scenario(emulator=replace(cfg.emulator, payload_kg=args.payload_kg))
        model = daemon_model(cfg)
        comp = load_compensator(cfg.daemon.compensator)
        cal = calibrate_lockstep(
            scenario, model, comp, settings=settings, rate_hz=cfg.loop.rate_hz, progress=say
        )
        if args.check > 0.0:
            for name, m in (("before", model), ("after", calibrated_model(model, cal.moments))):
                r = free_space_force(scenario, m, comp, args.check, cfg.loop.rate_hz)
                report[name] = r
                say(
                    f"free-space force estimate {name} calibration over {args.check:g} s of the task loop: "
                    f"RMS x {r['rms_n'][0]:.3f} N, z {r['rms_n'][1]:.3f} N (mean z {r['mean_n'][1]:+.3f} N)"
                )
    else:
        from wamrt.calibration.live import LiveSession
        from wamrt.rt.service import daemon_model

        session = LiveSession(cfg)
        try:
            name = daemon_model(cfg).params.name
            cal = run_procedure(
                session, settings=settings, arm=cfg.zenoh.arm, mode="live", model=name, progress=say
            )
        finally:
            session.close()
    cal.write(args.out)
    w1, w2 = cal.moments.w1, cal.moments.w2
    say(
        f"first moments (N m, link frames u, v): w1 = [{w1[0]:+.4f}, {w1[1]:+.4f}], w2 = [{w2[0]:+.4f}, "
        f"{w2[1]:+.4f}]; residual RMS [{cal.residual_rms[0]:.3f}, {cal.residual_rms[1]:.3f}] N m"
    )
    say(f'written: {args.out} (load it with [daemon] gravity_calibration = "{args.out}")')
    if args.json:
        out = {"calibration": cal.to_json(), "check": report, "provenance": made}
        print(json.dumps(out, indent=2))
    return 0


def register(sub: Any) -> None:
    from wamrt.calibration.cell import calibrated_nominal
    from wamrt.experiment import cli as experiment_cli

    # The robustness map's --calibrate (wamrt experiment, a layer below) runs this package's procedure.
    experiment_cli.CELL_CALIBRATION = calibrated_nominal
    c = sub.add_parser(
        "calibrate",
        help="gravity calibration: hold poses in position control, fit the links' first moments",
        description="Moves the active arm through the daemon (rpc/move_to: its joint-space move and "
        "position hold) to each calibration pose, approached from below and above, averages the commanded "
        "holding torque on each side, fits one first-moment vector per link and writes the calibration file. "
        "--lockstep runs the same procedure on the daemon's cycle against the emulated arm in this process.",
    )
    c.add_argument("--config", metavar="F", help="configuration file (TOML): the arm, the daemon's model")
    c.add_argument("--out", default="out/calibrate/gravity.json", help="the calibration file to write")
    c.add_argument("--hold", type=DURATION, default=4.0, help="averaging time per side, s (default 4)")
    c.add_argument("--settle", type=DURATION, default=1.0, help="wait after each approach, s (default 1)")
    c.add_argument("--lockstep", action="store_true", help="in process against the emulated arm, lock-step")
    c.add_argument(
        "--payload-kg", type=float, default=0.0, help="--lockstep: a tool mass on the emulated arm (kg)"
    )
    c.add_argument(
        "--check",
        type=float,
        default=0.0,
        metavar="S",
        help="--lockstep: then run S s of the daemon's task without the surface, before and after the "
        "calibration, and print the force estimate's RMS (default 0: no check)",
    )
    c.add_argument("--json", action="store_true", help="print the calibration and the check as JSON")
    c.set_defaults(func=cmd_calibrate)
