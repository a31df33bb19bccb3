"""Lock-step harness: an emulated arm and a host driver on a private ``virtual`` bus (one process)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import can

from sim_backend.pucks.emulated_arm import ArmVariant, EmulatedArm, LockStepClock
from sim_backend.pucks.fake_plant import FakePlant
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.host_driver import HostConfig, HostDriver

_channels = itertools.count()
OPEN: list[LockStep] = []
"""Harnesses not closed yet (the conftest closes them after each test)."""


@dataclass
class LockStep:
    """Host, arm, plant and a sniffer on one virtual channel; ``step`` advances emulator time."""

    host: HostDriver
    arm: EmulatedArm
    plant: FakePlant
    clock: LockStepClock
    sniffer: can.BusABC
    buses: list[can.BusABC]
    _inject: FramePort | None = None

    def frames(self) -> list[tuple[int, bytes]]:
        """Every frame seen on the bus since the last call, in order."""
        out = []
        while (msg := self.sniffer.recv(0.0)) is not None:
            out.append((msg.arbitration_id, bytes(msg.data)))
        return out

    def run(self, n: int, tau: tuple[float, float] = (0.0, 0.0), dt: float = 0.002) -> list:
        """``n`` host cycles, each followed by ``dt`` s of emulator time."""
        readings = []
        for _ in range(n):
            readings.append(self.host.cycle(tau))
            self.clock.sleep(dt)
        return readings

    def inject(self, arb_id: int, data: bytes) -> list[tuple[int, bytes]]:
        """Send one frame as the host would (a raw port, no driver), let the arm answer, and return every
        frame seen on the bus since the last call (the injected one first)."""
        if self._inject is None:
            bus = open_bus("virtual", self.sniffer.channel_info.split()[-1])
            self.buses.append(bus)
            self._inject = FramePort(bus)
        self._inject.send(arb_id, data)
        self.arm.process_pending()
        return self.frames()

    def close(self) -> None:
        """Shut every bus of the harness down."""
        for b in self.buses:
            b.shutdown()


def make_lockstep(
    drop_probability: float = 0.0,
    seed: int = 0,
    config: HostConfig | None = None,
    variant: ArmVariant | None = None,
) -> LockStep:
    channel = f"wamrt-test-{next(_channels)}"
    sniffer = can.Bus(interface="virtual", channel=channel, rx_queue_size=0)
    host_bus = open_bus("virtual", channel)
    arm_bus = open_bus("virtual", channel)
    plant = FakePlant()
    arm = EmulatedArm(
        FramePort(arm_bus), plant, drop_probability=drop_probability, seed=seed, variant=variant
    )
    clock = LockStepClock(arm, plant.step)
    host = HostDriver(FramePort(host_bus), config, pump=arm.process_pending, sleep=clock.sleep)
    ls = LockStep(host, arm, plant, clock, sniffer, [sniffer, host_bus, arm_bus])
    OPEN.append(ls)
    return ls
