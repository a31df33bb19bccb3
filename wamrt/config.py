"""The process configuration and scenario schemas (TOML), read with :func:`wamrt.settings.load`. Every key
has a default; unknown keys, wrong types and refused values are errors naming the key.

A *config* file configures the processes (bus, loop, zenoh, telemetry, impedance, observer, controller,
safety, auth, emulator). A *scenario* file configures one experiment: any of ``[emulator]``,
``[trajectory]``, ``[impedance]``, ``[observer]``, ``[controller]``. The sections no factory owns are
defined here; ``[trajectory]`` is ``wamrt.trajectory_settings``'s; ``[observer]`` and ``[controller]``
stay raw tables here, read by the observer and controller factories (``wamrt.estimation.factory``,
``wamrt.control.factory``), which own their settings types; :mod:`wamrt.validate` checks a whole file
with them. Every name a key chooses is a closed choice here (``Literal`` fields; the registries' tests keep
them equal to the factories'). This module imports only the settings layer, so every other part of the
project can read the configuration.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, get_args

import msgspec

from wamrt.impedance_rules import NAMES, ImpedanceBounds, ImpedanceRuleError, parse_matrix
from wamrt.settings import ConfigError as ConfigError  # re-exported: the schema's errors are the library's
from wamrt.settings import Settings, load, load_toml, problems, raise_problems, to_table
from wamrt.trajectory_settings import TrajectorySettings

Mat2 = tuple[float, float, float, float]

BusInterface = Literal["auto", "socketcan", "udp_multicast", "virtual"]
MulticastScope = Literal["host", "network"]
Publisher = Literal["process", "thread"]
ControllerName = Literal["smc", "id", "position", "gravity", "idle"]
"""The operator's controllers: ``wamrt.control.factory.CONTROLLER_NAMES``, in its order."""
ObserverKind = Literal["hosm", "gmo", "fd"]
"""``wamrt.estimation.factory.KINDS``."""
ReferenceName = Literal["paper-loop", "hold"]

BUS_INTERFACES: tuple[str, ...] = get_args(BusInterface)
MULTICAST_SCOPES: tuple[str, ...] = get_args(MulticastScope)
CONTROLLER_NAMES: tuple[str, ...] = get_args(ControllerName)
OBSERVER_KINDS: tuple[str, ...] = get_args(ObserverKind)
NOMINAL_MODELS = ("identified", "identified_coulomb", "datasheet", "true")
"""``daemon.model``'s names (``wamrt.compensator.artifacts.NOMINAL_KINDS``); any other value is a path."""

# -- scenario ---------------------------------------------------------------------------------------------


class EmulatorSettings(Settings, frozen=True):
    """The emulated arm of a scenario. Units: m, N/m, N s/m, N m, Hz, rad."""

    surface_x: float = 0.08
    stiffness: float = 2000.0
    damping: float = 20.0
    friction: float = 0.2
    surface: bool = True
    noise: float = 0.0
    """Actuator torque noise std, N m."""
    parameter_set: str = "true"
    physics_hz: float = 1000.0
    seed: int = 0
    q1_lower: float = -2.2
    """Widened J2 stop for the paper's start pose (the real stop is -2.0 rad)."""
    start_q: tuple[float, float] | None = None
    """Initial joint angles; default: inverse kinematics of the trajectory's start point."""
    dof: int = 4
    """Pucks the emulated WAM answers with: 4, or 7 (wrist pucks 5-7 answer too, as on a 7-DOF WAM, which
    the daemon refuses; the plant stays the planar 4-DOF arm)."""
    joint_encoders: bool = False
    """Motor pucks with joint encoders (ROLE option 0x4000): 6-byte position replies."""
    mass_scale: float = 1.0
    """Model error: both link masses times this (> 0; centres of mass kept, so gravity torque scales by
    it). Read by the emulator only, never by a controller or observer."""
    inertia_scale: float = 1.0
    """Model error: both links' inertias about their centres of mass times this (> 0)."""
    friction_scale: float = 1.0
    """Model error: the joints' Coulomb, static and viscous friction times this (>= 0)."""
    payload_kg: float = 0.0
    """Model error: a point mass at the tool point, kg (>= 0)."""
    upper_arm_moment_scale: float = 0.99
    """Gravity error: the upper arm's first moment times this (> 0), as the arm's tolerances give it."""
    forearm_moment_scale: float = 1.16
    """Gravity error: the forearm's first moment times this (> 0)."""
    forearm_moment_rotation_deg: float = 8.0
    """Gravity error: the forearm's first moment turned by this (degrees, from the link axis toward u)."""
    cable: bool = True
    """The cable drive: rotors of ``rotor_inertia`` joined to the links by cables of ``cable_stiffness``
    and ``cable_damping``; the pucks' encoders measure the motor side. false: rigid and rotorless."""
    rotor_inertia: tuple[float, float] = (0.189, 0.035)
    """Reflected rotor inertia of J2 (motors 2 + 3) and J4, kg m^2 (> 0 with the cable on)."""
    cable_stiffness: tuple[float, float] = (6700.0, 2200.0)
    """Cable stiffness at J2 and J4, N m/rad (> 0 with the cable on)."""
    cable_damping: tuple[float, float] = (7.1, 1.8)
    """Cable damping at J2 and J4, N m s/rad (>= 0)."""
    kt_error: tuple[float, float, float, float] = (0.02, -0.05, -0.01, -0.039)
    """Torque-constant error per motor puck 1..4 (applied = commanded x (1 + error); > -1)."""
    cogging_nm: float = 0.008
    """Torque ripple per motor, N m at the motor (6 cycles per motor revolution; >= 0)."""
    load_friction: float = 0.04
    """Dry friction added per N m the cable transmits (>= 0)."""
    bus_timing: bool = True
    """Pace the emulator's answers as a 1 Mbit/s CAN bus would (a cycle's frames take about 0.5 ms), and
    apply the same transport delay in lock-step runs. false: answers at once (the udp / virtual bus's own
    timing), lock-step without delay."""
    safety_vl2_m_s: float = 1.0
    """The emulated safety puck's stored velocity fault limit VL2 (elbow and tool), m/s: its firmware
    default, 1.0 (0: never fault; at most 7.99, Q4.12)."""

    def __post_init__(self) -> None:
        if self.dof not in (4, 7):
            raise ConfigError(f"emulator.dof: must be 4 or 7, got {self.dof!r}")
        for key, low, strict in (
            ("mass_scale", 0.0, True),
            ("inertia_scale", 0.0, True),
            ("friction_scale", 0.0, False),
            ("payload_kg", 0.0, False),
            ("safety_vl2_m_s", 0.0, False),
            ("upper_arm_moment_scale", 0.0, True),
            ("forearm_moment_scale", 0.0, True),
            ("forearm_moment_rotation_deg", -math.inf, False),
            ("cogging_nm", 0.0, False),
            ("load_friction", 0.0, False),
        ):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ConfigError(f"emulator.{key}: expected a number, got {v!r}")
            bad = not math.isfinite(v) or (v <= low if strict else v < low)
            if bad:
                rule = f"> {low:g}" if strict else f">= {low:g}"
                raise ConfigError(f"emulator.{key}: must be a finite number {rule}, got {v!r}")
        for key, low, strict in (
            ("rotor_inertia", 0.0, self.cable),
            ("cable_stiffness", 0.0, self.cable),
            ("cable_damping", 0.0, False),
            ("kt_error", -1.0, True),
        ):
            for v in getattr(self, key):
                bad = not math.isfinite(v) or (v <= low if strict else v < low)
                if bad:
                    rule = f"> {low:g}" if strict else f">= {low:g}"
                    raise ConfigError(f"emulator.{key}: each must be a finite number {rule}, got {v!r}")
        if self.safety_vl2_m_s >= 8.0:
            raise ConfigError(
                f"emulator.safety_vl2_m_s: must be below 8 m/s (Q4.12), got {self.safety_vl2_m_s!r}"
            )


IDEAL_PLANT: dict[str, Any] = {
    "cable": False,
    "kt_error": (0.0, 0.0, 0.0, 0.0),
    "cogging_nm": 0.0,
    "load_friction": 0.0,
    "upper_arm_moment_scale": 1.0,
    "forearm_moment_scale": 1.0,
    "forearm_moment_rotation_deg": 0.0,
    "bus_timing": False,
}
"""The ``[emulator]`` keys that make the plant ideal (the shipped ``ideal_plant`` scenario): rigid and
rotorless, exact torque constants, no ripple, load-independent friction, the parameter set's gravity, no bus
timing."""


class ImpedanceSettings(Settings, frozen=True):
    """Target impedance, diagonal (2 values) or full 2x2 row-major (4 values): M_d kg, B_d N s/m, K_d N/m.
    The rules are ``wamrt.impedance_rules``'s (symmetric, M_d positive definite, B_d and K_d positive
    semi-definite); ``wamrt.control.impedance.ImpedanceParams(*settings.matrices())`` is the controllers'
    form."""

    M_d: tuple[float, ...] = (2.0, 2.0)
    B_d: tuple[float, ...] = (40.0, 40.0)
    K_d: tuple[float, ...] = (200.0, 200.0)

    def matrices(self) -> tuple[Mat2, Mat2, Mat2]:
        """(M_d, B_d, K_d), each 2x2 row-major."""
        return (_mat2(self.M_d), _mat2(self.B_d), _mat2(self.K_d))

    def __post_init__(self) -> None:
        for name in NAMES:
            try:
                parse_matrix(name, getattr(self, name))
            except ImpedanceRuleError as e:
                raise ConfigError(f"impedance.{e}") from None


def _mat2(v: tuple[float, ...]) -> Mat2:
    if len(v) == 2:
        return (v[0], 0.0, 0.0, v[1])
    return (v[0], v[1], v[2], v[3])


class Scenario(Settings, frozen=True):
    """One experiment's settings. ``observer`` and ``controller`` are raw tables read by the observer and
    controller factories."""

    name: str = "paper"
    emulator: EmulatorSettings = msgspec.field(default_factory=EmulatorSettings)
    trajectory: TrajectorySettings = msgspec.field(default_factory=TrajectorySettings)
    impedance: ImpedanceSettings = msgspec.field(default_factory=ImpedanceSettings)
    observer: dict[str, Any] = msgspec.field(default_factory=dict)
    controller: dict[str, Any] = msgspec.field(default_factory=dict)

    def to_table(self) -> dict[str, Any]:
        out: dict[str, Any] = to_table(self)
        return out


def scenario_from_table(table: dict[str, Any]) -> Scenario:
    """The scenario in a TOML table; one ConfigError listing every problem this schema sees."""
    raise_problems(problems(table, Scenario))
    return load(table, Scenario)


def load_scenario(path: str | Path | None) -> Scenario:
    """The scenario in ``path`` (None: the built-in paper scenario)."""
    if path is None:
        return Scenario()
    table = load_toml(path)
    try:
        return scenario_from_table(table)
    except ConfigError as e:
        raise e.within(f"{path}: ") from None


# -- process configuration --------------------------------------------------------------------------------


class BusSettings(Settings, frozen=True):
    interface: BusInterface = "auto"
    """auto | socketcan | udp_multicast | virtual (auto: socketcan vcan0 when present, else udp_multicast)."""
    channel: str = ""
    """Interface channel; empty = the interface's default (vcan0, the loopback multicast group, 'wam')."""
    port: int = 0
    """UDP port of ``udp_multicast`` (0: python-can's default); one port per arm keeps arms apart."""
    multicast_scope: MulticastScope = "host"
    """``udp_multicast``: host (loopback only) | network (the default route's interface, for an emulator
    on another machine); every process on one bus needs the same scope."""
    enumerate_wait_ms: float = 1.0
    """Start-up: how long the enumeration waits after each id's GET STAT before asking the next, ms
    (libbarrett's 1 ms; a puck answers in well under that). Only an emulator on a loaded machine or in a
    slow VM needs more; a later answer is still taken, out of libbarrett's frame order."""


class LoopSettings(Settings, frozen=True):
    rate_hz: float = 500.0
    priority: int = 80
    """SCHED_FIFO priority when permitted."""
    cpu: int = -1
    """CPU to pin the loop thread to (-1: no affinity)."""
    spin_us: float = 200.0
    """Busy-wait margin before each release, us."""
    warm_up: bool = True
    """40 us before the release, send one datagram to the port's own sender socket, where the kernel drops
    it (udp_multicast, host scope; nothing on other buses): the cycle's first system calls then find the
    kernel's send path warm (``FramePort.warm_up``). The spin always does the driver's between-cycles work
    (``HostDriver.spin_poll``: the safety poll, frames that arrived)."""
    reply_timeout_us: float = 800.0
    """How long a cycle waits for the four position replies, us. A real WAM's 1 Mbit/s bus delivers the
    fourth 375 us after the request (``wamrt.protocol.bus_timing``; the emulator paces its answers so with
    ``[emulator] bus_timing``)."""
    hold_cycles: int = 20
    """Cycles the last command is held on lost replies before faulting."""
    safety_poll_ms: float = 50.0
    """Period of the safety puck's MODE read while running, ms (PEN is read the cycle after); the design's
    50 ms. 0: never (the safety puck is then asked only when the position replies stop)."""


class ZenohSettings(Settings, frozen=True):
    mode: str = "peer"
    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    arm: str = "wam0"
    username: str = ""
    password: str = ""
    tls_root_ca: str = ""


class TelemetrySettings(Settings, frozen=True):
    rate_hz: float = 100.0
    publisher: Publisher = "process"
    """process: a separate publisher process reads a shared-memory ring the loop writes (the loop's GIL is
    never contended by JSON formatting); thread: a publisher thread in the daemon process."""


_BOUNDS = ImpedanceBounds()


class ImpedanceLimits(Settings, frozen=True):
    """What an operator may set live (eigenvalue ranges of the matrices, ``wamrt.impedance_rules``) and how
    the effective impedance follows a new target."""

    M_d_min: float = _BOUNDS.M_d_min
    M_d_max: float = _BOUNDS.M_d_max
    B_d_max: float = _BOUNDS.B_d_max
    K_d_max: float = _BOUNDS.K_d_max
    ramp_time_s: float = 0.2
    energy_tank: bool = False
    tank_initial_j: float = 2.0
    tank_max_j: float = 5.0

    def bounds(self) -> ImpedanceBounds:
        """The ranges as the rules take them."""
        return ImpedanceBounds(self.M_d_min, self.M_d_max, self.B_d_max, self.K_d_max)


class SafetySettings(Settings, frozen=True):
    torque_limit: tuple[float, float] = (25.0, 15.0)
    """Per planar joint (q1 = WAM J2, q2 = WAM J4), N m."""
    velocity_limit: tuple[float, float] = (3.0, 3.0)
    """Per planar joint, rad/s."""
    workspace_x: tuple[float, float] = (-0.95, 0.95)
    workspace_z: tuple[float, float] = (-0.3, 0.95)
    task_speed_fraction: float = 0.9
    """The paper's motion keeps the elbow and the tool at most this fraction of the safety puck's velocity
    fault limit VL2 (read at start-up): at a constant, slower pace where its own timing would be faster.
    0: the paper's own timing whatever VL2 (within (0, 1] otherwise)."""

    def __post_init__(self) -> None:
        f = self.task_speed_fraction
        if not (math.isfinite(f) and 0.0 <= f <= 1.0):
            raise ConfigError(f"safety.task_speed_fraction: must be within [0, 1], got {f!r}")


class DaemonSettings(Settings, frozen=True):
    """What the daemon runs."""

    controller: ControllerName = "smc"
    """Controller active after start-up (smc | id | position | gravity | idle)."""
    observer: ObserverKind = "hosm"
    """hosm | gmo | fd."""
    model: str = "identified"
    """Nominal model: identified (the shipped identified set, Stribeck friction included) |
    identified_coulomb (its Eq. (1) fit) | datasheet | true | a path to an identified set (JSON: a name
    with a ``/`` or ending in ``.json``)."""
    compensator: str = "default"
    """Network weights: "default" (the shipped network, trained on the identified model's residual) | a
    path (JSON: with a ``/`` or ending in ``.json``) | empty: no compensator."""
    reference: ReferenceName = "paper-loop"
    """paper-loop: the paper scenario in a loop, joined to the arm's pose; hold: hold the pose."""
    switch_blend_s: float = 0.2
    """Time constant of the bumpless torque blend at a controller switch, s."""
    gravity_calibration: str = ""
    """A gravity calibration file (JSON, written by ``wamrt calibrate``) whose first moments replace the
    nominal model's gravity for the controllers and the observer; empty: none (the model's own)."""

    def __post_init__(self) -> None:
        if self.model not in NOMINAL_MODELS and not _is_path(self.model):
            names = ", ".join(map(repr, NOMINAL_MODELS))
            raise ConfigError(
                f"daemon.model: expected one of {names} or a path to an identified set (.json), "
                f"got {self.model!r}"
            )
        if self.compensator not in ("default", "") and not _is_path(self.compensator):
            raise ConfigError(
                "daemon.compensator: expected 'default', '' (none) or a path to network weights (.json), "
                f"got {self.compensator!r}"
            )


def _is_path(value: str) -> bool:
    return "/" in value or value.endswith(".json")


class AuthSettings(Settings, frozen=True):
    token_file: str = "~/.config/wamrt/token"


class ProcessConfig(Settings, frozen=True):
    """Everything ``wamrt daemon``, ``emulator`` and ``dashboard`` read (``wamrt config`` prints it)."""

    bus: BusSettings = msgspec.field(default_factory=BusSettings)
    loop: LoopSettings = msgspec.field(default_factory=LoopSettings)
    zenoh: ZenohSettings = msgspec.field(default_factory=ZenohSettings)
    telemetry: TelemetrySettings = msgspec.field(default_factory=TelemetrySettings)
    impedance: ImpedanceSettings = msgspec.field(default_factory=ImpedanceSettings)
    impedance_limits: ImpedanceLimits = msgspec.field(default_factory=ImpedanceLimits)
    daemon: DaemonSettings = msgspec.field(default_factory=DaemonSettings)
    observer: dict[str, Any] = msgspec.field(default_factory=dict)
    controller: dict[str, Any] = msgspec.field(default_factory=dict)
    safety: SafetySettings = msgspec.field(default_factory=SafetySettings)
    auth: AuthSettings = msgspec.field(default_factory=AuthSettings)
    emulator: EmulatorSettings = msgspec.field(default_factory=EmulatorSettings)

    def to_table(self) -> dict[str, Any]:
        out: dict[str, Any] = to_table(self)
        return out


_CHECKS: tuple[tuple[tuple[str, ...], Callable[[ProcessConfig], str | None]], ...] = (
    (
        ("loop",),
        lambda c: (
            None
            if 50.0 <= c.loop.rate_hz <= 1000.0
            else f"loop.rate_hz: must be within 50..1000 Hz, got {c.loop.rate_hz}"
        ),
    ),
    (
        ("bus",),
        lambda c: (
            None
            if 0.0 < c.bus.enumerate_wait_ms <= 1000.0
            else f"bus.enumerate_wait_ms: must be within (0, 1000] ms, got {c.bus.enumerate_wait_ms}"
        ),
    ),
    (
        ("loop",),
        lambda c: (
            None
            if c.loop.safety_poll_ms >= 0.0
            else f"loop.safety_poll_ms: must be >= 0, got {c.loop.safety_poll_ms}"
        ),
    ),
    (
        ("telemetry", "loop"),
        lambda c: (
            None
            if 0.0 < c.telemetry.rate_hz <= c.loop.rate_hz
            else f"telemetry.rate_hz: must be within (0, loop.rate_hz], got {c.telemetry.rate_hz}"
        ),
    ),
)
"""The checks across keys of a file (section names each reads, the check: a problem or None)."""


def config_problems(table: Any) -> list[str]:
    """Every problem of a process configuration table that this schema sees (the ``[observer]`` and
    ``[controller]`` sub-tables are :mod:`wamrt.validate`'s), one line each naming its key path; the checks
    across keys run on the sections that load."""
    if not isinstance(table, dict):
        return problems(table, ProcessConfig)
    found: list[str] = []
    bad: set[str] = set()
    for key, value in table.items():
        if section_problems := problems({key: value}, ProcessConfig):
            bad.add(key)
            found += section_problems
    loaded = {k: v for k, v in table.items() if k not in bad}
    cfg = load(loaded, ProcessConfig)
    for sections, check in _CHECKS:
        if not bad.intersection(sections) and (problem := check(cfg)) is not None:
            found.append(problem)
    return found


def config_from_table(table: dict[str, Any]) -> ProcessConfig:
    """The configuration in a TOML table, with the checks across keys (a ``ProcessConfig`` built in code
    skips them: benches and tests run outside the operator's ranges). Raises one ConfigError listing every
    problem (:func:`config_problems`)."""
    raise_problems(config_problems(table))
    return load(table, ProcessConfig)


def load_config(path: str | Path | None) -> ProcessConfig:
    """The process configuration in ``path`` (None: all defaults), this schema's checks only: the
    commands read files with :func:`wamrt.validate.load_config`, which checks the sub-tables too."""
    if path is None:
        return ProcessConfig()
    table = load_toml(path)
    try:
        return config_from_table(table)
    except ConfigError as e:
        raise e.within(f"{path}: ") from None
