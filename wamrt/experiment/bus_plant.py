"""The plant reached over a python-can ``virtual`` bus, lock-step and deterministic.

The PyBullet arm sits behind the five emulated pucks (``sim_backend.pucks``); the host driver talks to them
exactly as the daemon does: start-up sequence, then per cycle GET P to group 4, four position replies and
one packed-torque frame. Emulator time advances only when the host sleeps (``LockStepClock``), so a run is
reproducible frame for frame.

Bring-up (start-up, zeroing, the pendant's activate) takes about 1.2 s of emulator time, during which the
pucks are idle and the arm would sag under gravity; afterwards the arm is placed back at rest at the
requested pose, which is what ``place`` promises.
"""

from __future__ import annotations

import itertools

from sim_backend.drivers import world_config
from sim_backend.pucks.emulated_arm import LOCKSTEP_PACING, NO_PACING, EmulatedArm, LockStepClock
from sim_backend.world import ArmWorld, Truth
from wamrt.config import Scenario
from wamrt.model.linalg2 import Vec2
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.host_driver import HostConfig, HostDriver
from wamrt.protocol.properties import SafetyMode

_channels = itertools.count()


class BusPlant:
    """Lock-step plant over the CAN puck protocol on a private ``virtual`` channel."""

    def __init__(
        self, scenario: Scenario, rate_hz: float, drop_probability: float = 0.0, seed: int = 0
    ) -> None:
        self.period = 1.0 / rate_hz
        self.world = ArmWorld(world_config(scenario.emulator))
        channel = f"wamrt-lockstep-{next(_channels)}"
        self._host_bus = open_bus("virtual", channel)
        self._arm_bus = open_bus("virtual", channel)
        self.arm = EmulatedArm(
            FramePort(self._arm_bus),
            self.world,
            drop_probability=drop_probability,
            seed=seed,
            vl2_m_s=scenario.emulator.safety_vl2_m_s,
            pacing=LOCKSTEP_PACING if scenario.emulator.bus_timing else NO_PACING,
        )
        self._debt = 0.0
        self.clock = LockStepClock(self.arm, self._advance, max_step_s=self.world.dt)
        self.host = HostDriver(
            FramePort(self._host_bus), HostConfig(), pump=self.arm.process_pending, sleep=self.clock.sleep
        )
        self._up = False
        self._frames0 = 0
        self._cycles0 = 0

    def _advance(self, dt: float) -> None:
        """Emulator time in whole physics steps (LockStepClock hands out steps of at most world.dt)."""
        self._debt += dt
        n = int(self._debt / self.world.dt + 1e-9)
        self._debt -= n * self.world.dt
        if not self._up:
            if n:
                self.world.hold_for(n * self.world.dt)
            return
        if n:
            # As the emulator process: the motors brake while the safety puck is not active.
            self.world.advance(n, braked=self.arm.safety.mode != SafetyMode.ACTIVE)

    def _bring_up(self) -> None:
        home = self.host.cfg.home
        self.world.reset((home[1], home[3]))  # the arm rests at home while it is zeroed
        self.host.startup()
        self.arm.press("activate")
        for _ in range(100):
            self.host.cycle((0.0, 0.0))
            self.clock.sleep(self.period)
            if self.host.safety_mode == SafetyMode.ACTIVE:
                break
        else:
            raise RuntimeError("the emulated safety puck did not become active")
        self._up = True  # from now on emulator time steps the physics

    def place(self, q: Vec2) -> None:
        """Bring the arm up (once) and put it at rest at q (rad), without a position read."""
        if not self._up:
            self._bring_up()
        self.world.reset(q)
        self.world.set_torque((0.0, 0.0))
        self._frames0 = self.host.stats["frames_sent"] + self.host.stats["frames_received"]
        self._cycles0 = self.host.stats["cycles"]

    @property
    def driver(self) -> HostDriver:
        return self.host

    def advance(self) -> None:
        """One control period of emulator time (the frames the pucks owe are handled as it passes)."""
        self.clock.sleep(self.period)

    @property
    def frames_per_cycle(self) -> float | None:
        cycles = self.host.stats["cycles"] - self._cycles0
        if cycles <= 0:
            return None
        frames = self.host.stats["frames_sent"] + self.host.stats["frames_received"] - self._frames0
        return frames / cycles

    def truth(self) -> Truth:
        return self.world.truth()

    def close(self) -> None:
        self._host_bus.shutdown()
        self._arm_bus.shutdown()
        self.world.close()
