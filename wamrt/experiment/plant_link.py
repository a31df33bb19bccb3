"""The emulated arm in this process as the cycle's driver (``wamrt.rt.cycle.ArmDriver``), without frames.

A lock-step experiment over the CAN puck protocol (``wamrt.experiment.bus_plant``) spends most of its time
encoding, queueing and decoding frames; this link gives the cycle what the host driver would read from the
emulated pucks and applies what the pucks would apply, with the same arithmetic:

- positions: the motor encoders' counts mapped back to joint angles (``sim_backend.encoders.quantise``, the
  host's p2jp of the pucks' counts);
- torques: the host's j2mt x IPNM, floored, clamped to each puck's MT (within the 14-bit packed frame's
  +-8191), then the pucks' torque / IPNM mapped to the joints (``units.applied_joint_torques``);
- the bus's own timing (``[emulator] bus_timing``, :mod:`wamrt.protocol.bus_timing`): the encoders read
  one request frame after the cycle began, the torque acts a whole cycle's bus time after it;
- the safety puck's state: active from the start; a host E-stop or idle is honoured, a host activate from
  idle ignored (as the safety module does); motor pucks set idle apply no torque.

A test drives the same scenario through this link and through the bus plant and finds the same trace.
What it does not do: the safety puck's velocity, torque and heartbeat checks, lost or late frames.
"""

from __future__ import annotations

from sim_backend.encoders import planar_counts, planar_from_counts
from sim_backend.world import ArmWorld, Truth
from wamrt.model.linalg2 import Vec2
from wamrt.protocol import bus_timing, units
from wamrt.protocol.host_driver import JointReading, LinkState
from wamrt.protocol.properties import DEFAULT_VL2, VELOCITY_SCALE, SafetyMode

_MT = (units.DEFAULT_MT[0], units.DEFAULT_MT[1], units.DEFAULT_MT[2], units.DEFAULT_MT[3])
_IPNM: units.Vec4 = (units.DEFAULT_IPNM,) * 4


def puck_torques(tau: Vec2) -> Vec2:
    """The planar joint torques (N m) the pucks apply for a host command ``tau`` (N m)."""
    j = units.applied_joint_torques((0.0, tau[0], 0.0, tau[1]), _IPNM, _MT)
    return (j[1], j[3])


class PlantLink:
    """An ``ArmWorld`` behind the cycle, stepped one control period at a time by :meth:`advance`."""

    def __init__(
        self,
        world: ArmWorld,
        rate_hz: float,
        vl2_m_s: float = DEFAULT_VL2 / VELOCITY_SCALE,
        bus_timed: bool = False,
    ) -> None:
        self.world = world
        self.latch_s = bus_timing.LATCH_S if bus_timed else 0.0
        """Cycle start -> the encoders latched, s."""
        self.torque_delay_s = bus_timing.CYCLE_S if bus_timed else 0.0
        """Cycle start -> the torque applied, s."""
        self.period = 1.0 / rate_hz
        self.substeps = max(1, round(self.period / world.dt))
        if self.period < world.dt * 0.999:
            raise ValueError(f"control period {self.period} s is shorter than the physics step {world.dt} s")
        self.safety_mode: SafetyMode | None = SafetyMode.ACTIVE
        self.vl2_m_s = vl2_m_s
        """The emulated safety puck's VL2 (``[emulator] safety_vl2_m_s``), m/s: what the host would read."""
        self._motors_on = True
        self._cycle = 0

    def read(self) -> JointReading:
        w = self.world
        self._cycle += 1
        q4 = w.joint_positions(self.latch_s)
        counts = planar_counts((q4[1], q4[3]))
        q = planar_from_counts(counts)
        return JointReading(
            self._cycle,
            w.time(),
            (0.0, q[0], 0.0, q[1]),
            counts,
            0xF,
            4,
            LinkState.OK,
            0,
            self.safety_mode,
            None,
            self.safety_mode == SafetyMode.ESTOP,
            0.0,
            (),
        )

    def send_torques(self, tau: tuple[float, float]) -> None:
        on = self._motors_on and self.safety_mode == SafetyMode.ACTIVE
        self.world.set_torque(puck_torques(tau) if on else (0.0, 0.0), self.torque_delay_s)

    def set_idle(self) -> None:
        self._motors_on = False
        self.world.set_torque((0.0, 0.0))

    def request_estop(self) -> None:
        self.safety_mode = SafetyMode.ESTOP
        self.set_idle()

    def request_idle(self) -> None:
        if self.safety_mode == SafetyMode.ACTIVE:
            self.safety_mode = SafetyMode.IDLE

    def request_active(self) -> None:
        """Ignored, as the safety module ignores a host's idle -> active."""

    def advance(self) -> None:
        """One control period of physics (the motors brake while the safety puck is not active)."""
        self.world.advance(self.substeps, braked=self.safety_mode != SafetyMode.ACTIVE)

    def truth(self) -> Truth:
        return self.world.truth()
