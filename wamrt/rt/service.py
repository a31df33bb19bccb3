"""Assembling a daemon from the configuration: nominal model, compensator, bus link, control loop."""

from __future__ import annotations

from wamrt.config import ConfigError, ProcessConfig
from wamrt.control.base import TorqueCompensator
from wamrt.model.model import PlanarWamModel
from wamrt.protocol.bus import FramePort, open_bus, resolve_interface
from wamrt.protocol.bus_log import BusLog, channel_name
from wamrt.protocol.host_driver import HostConfig, HostDriver
from wamrt.rt.daemon import ControlDaemon


def nominal_model(spec: str) -> PlanarWamModel:
    from wamrt.compensator.artifacts import resolve_params

    try:
        return PlanarWamModel.from_params(resolve_params(spec))
    except (OSError, ValueError, KeyError) as e:
        raise ConfigError(f"daemon.model: cannot load {spec!r}: {e}") from e


def daemon_model(cfg: ProcessConfig) -> PlanarWamModel:
    """The daemon's model: ``[daemon] model``, with the gravity of ``[daemon] gravity_calibration`` when one
    is named. ConfigError naming the key and the file when either does not load (nothing is applied)."""
    model = nominal_model(cfg.daemon.model)
    if not cfg.daemon.gravity_calibration:
        return model
    from wamrt.gravity.calfile import calibrated_model, load_calibration

    return calibrated_model(model, load_calibration(cfg.daemon.gravity_calibration).moments)


def load_compensator(spec: str) -> TorqueCompensator | None:
    if not spec:
        return None
    from wamrt.compensator.artifacts import DEFAULT_NETWORK_PATH
    from wamrt.compensator.network import NeuralCompensator

    path = DEFAULT_NETWORK_PATH if spec == "default" else spec
    try:
        return NeuralCompensator.from_json(path)
    except (OSError, ValueError, KeyError) as e:
        raise ConfigError(f"daemon.compensator: cannot load {spec!r}: {e}") from e


def host_config(cfg: ProcessConfig) -> HostConfig:
    lc = cfg.loop
    # MODE at phase 0 and PEN at phase 1 of the poll period: at least two cycles.
    poll = max(2, round(lc.safety_poll_ms * 1e-3 * lc.rate_hz)) if lc.safety_poll_ms > 0.0 else 0
    return HostConfig(
        reply_timeout_s=lc.reply_timeout_us * 1e-6,
        silent_limit=lc.hold_cycles,
        safety_poll_cycles=poll,
        warm_up=lc.warm_up,
        enumerate_wait_s=cfg.bus.enumerate_wait_ms * 1e-3,
    )


def probe_bus(cfg: ProcessConfig) -> None:
    """Open and close the configured bus once (an OSError naming the device when it is missing: at start
    that is a configuration to fix, while the running loop retries a bus that went away)."""
    bus = cfg.bus
    open_bus(bus.interface, bus.channel or None, bus.port or None, bus.multicast_scope).shutdown()


def open_bus_log(cfg: ProcessConfig, path: str) -> BusLog:
    """A bus log for the configured bus (``--bus-log``); its lines name the SocketCAN interface (``can0``)
    or the python-can interface (``udp_multicast``, ``virtual``)."""
    return BusLog(path, channel_name(resolve_interface(cfg.bus.interface), cfg.bus.channel or None))


def make_daemon(
    cfg: ProcessConfig, bus_port: int | None = None, bus_log: BusLog | None = None
) -> ControlDaemon:
    """A daemon on the configured bus (``bus_port``: udp_multicast port override, for tests; ``bus_log``:
    where the link's frames are traced, see :func:`open_bus_log`)."""
    channel = cfg.bus.channel or None
    bus_port = bus_port or cfg.bus.port or None

    def link() -> HostDriver:
        port = FramePort(open_bus(cfg.bus.interface, channel, bus_port, cfg.bus.multicast_scope))
        port.bus_log = bus_log
        if cfg.loop.cpu >= 0:
            # A loop pinned to its own CPU busy-polls for the position replies instead of sleeping: no
            # wake-up latency per reply (unpinned, it would steal the CPU the emulator may need).
            port.spin_s = 2.0 * cfg.loop.reply_timeout_us * 1e-6
        return HostDriver(port, host_config(cfg))

    model = daemon_model(cfg)
    return ControlDaemon(cfg, link, model, load_compensator(cfg.daemon.compensator))
