"""The emulated arm with a fake plant as a standalone real-time process (no physics engine).

    python -m sim_backend.pucks.fake_plant_node --bus udp_multicast --bus-port 43200 [--dof 7]
        [--joint-encoders] [--motor-vers N] [--safety-vers N] [--safety-boot-firmware] [--bus-log FILE]

Prints ``READY`` on stdout once the bus is open. Commands on stdin, one per line:
``press activate|idle|estop|release``, ``drop <p>``, ``stats`` (prints one JSON line), ``quit``.
The plant advances by the wall-clock time elapsed every ``--period`` s.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading

from sim_backend.pucks.emulated_arm import ArmVariant, EmulatedArm
from sim_backend.pucks.fake_plant import FakePlant
from wamrt.protocol.bus import FramePort, open_bus, resolve_interface
from wamrt.protocol.bus_log import BusLog, channel_name
from wamrt.protocol.properties import MOTOR_VERS, SAFETY_VERS


def serve_stdin_commands(arm: EmulatedArm, stop: threading.Event) -> None:
    """Pendant and test commands on stdin, one per line, until ``quit`` or end of input."""
    for line in sys.stdin:
        words = line.split()
        if not words:
            continue
        try:
            if words[0] == "press":
                arm.press(words[1])
            elif words[0] == "drop":
                with arm.lock:
                    arm.drop_probability = float(words[1])
            elif words[0] == "stats":
                with arm.lock:
                    stats = {
                        "frames_in": arm.frames_in,
                        "frames_out": arm.frames_out,
                        "dropped": arm.dropped,
                        "before_power_up": arm.before_power_up,
                        "errors": arm.error_counts(),
                        "refused_mode_sets": arm.safety.refused_mode_sets,
                        "ifault": arm.safety.ifault,
                        "safety_mode": int(arm.safety.mode),
                        "faults": list(arm.safety.faults),
                        "emulator_time_s": arm.plant.time(),
                    }
                print(json.dumps(stats), flush=True)
            elif words[0] == "quit":
                break
            else:
                print(f"ERR unknown command {words[0]!r}", flush=True)
        except (IndexError, ValueError) as exc:
            print(f"ERR {exc}", flush=True)
    stop.set()


def main(argv: list[str] | None = None) -> int:
    """Run the emulated arm until ``quit`` or end of stdin."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bus", default="udp_multicast", help="CAN interface (the spelling of wamrt's commands)")
    ap.add_argument("--channel", default=None)
    ap.add_argument("--bus-port", type=int, default=None, help="udp_multicast UDP port")
    ap.add_argument("--period", type=float, default=0.001, help="plant/safety tick period, s")
    ap.add_argument("--drop", type=float, default=0.0, help="probability of dropping a received frame")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--dof", type=int, default=4, choices=(4, 7), help="7: wrist pucks 5-7 answer too")
    ap.add_argument("--joint-encoders", action="store_true", help="6-byte position replies (ROLE 0x4000)")
    ap.add_argument("--motor-vers", type=int, default=MOTOR_VERS, help="motor firmware VERS reported")
    ap.add_argument("--safety-vers", type=int, default=SAFETY_VERS, help="safety firmware VERS reported")
    ap.add_argument("--safety-boot-firmware", action="store_true", help="the safety puck in STAT 0")
    ap.add_argument("--bus-log", default=None, help="write every frame to this file (.log: candump format)")
    args = ap.parse_args(argv)
    try:
        variant = ArmVariant(
            args.dof, args.joint_encoders, args.motor_vers, args.safety_vers, args.safety_boot_firmware
        )
        bus_log = (
            BusLog(args.bus_log, channel_name(resolve_interface(args.bus), args.channel))
            if args.bus_log
            else None
        )
    except ValueError as e:
        ap.error(str(e))
    bus = open_bus(args.bus, args.channel, args.bus_port)
    plant = FakePlant()
    port = FramePort(bus)
    port.bus_log = bus_log
    arm = EmulatedArm(port, plant, drop_probability=args.drop, seed=args.seed, variant=variant)
    stop = threading.Event()
    threading.Thread(target=serve_stdin_commands, args=(arm, stop), daemon=True).start()
    print("READY", flush=True)
    try:
        arm.run_forever(stop, on_step=plant.step, period_s=args.period)
    finally:
        bus.shutdown()
        if bus_log is not None:
            bus_log.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
