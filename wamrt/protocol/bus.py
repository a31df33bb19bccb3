"""Open a python-can bus for the puck protocol, and the thin frame <-> ``can.Message`` helpers.

Interfaces:

- ``socketcan``: channel ``vcan0`` (or ``can0``); kernel filters, kernel timestamps.
- ``udp_multicast``: between processes on this host (IPv4 group ``239.74.163.2`` by default, hop limit 1,
  so frames do not leave the machine); no delivery guarantee, never burst on it.
- ``virtual``: inside one process, reliable and ordered; a finite ``rx_queue_size`` so a reader that stops
  reading cannot grow memory, and callers send with :data:`SEND_TIMEOUT_S` so a full queue never blocks.
- ``auto``: ``socketcan`` on ``vcan0`` if ``/sys/class/net/vcan0`` exists, else ``udp_multicast``.

``receive_own_messages`` is always False (udp_multicast cannot do anything else).
"""

from __future__ import annotations

import os

import can

DEFAULT_VIRTUAL_CHANNEL = "wamrt"
DEFAULT_UDP_GROUP = "239.74.163.2"
DEFAULT_UDP_PORT = 43113
DEFAULT_SOCKETCAN_CHANNEL = "vcan0"
VIRTUAL_RX_QUEUE = 4096
"""Frames a virtual bus buffers before sends to it fail (~0.7 s of 6-frame cycles at 1 kHz)."""
SEND_TIMEOUT_S = 0.005
"""Timeout every send in wamrt passes to python-can (virtual blocks forever with None)."""


def resolve_interface(interface: str) -> str:
    """``auto`` -> ``socketcan`` if vcan0 exists, else ``udp_multicast``; other names unchanged."""
    if interface == "auto":
        return "socketcan" if os.path.exists("/sys/class/net/vcan0") else "udp_multicast"
    return interface


def open_bus(interface: str = "auto", channel: str | None = None, port: int | None = None) -> can.BusABC:
    """Open a bus by interface name with the options the puck protocol needs.

    ``channel``: socketcan interface name, multicast group address or virtual channel name (defaults above).
    ``port``: UDP port for ``udp_multicast`` (use a private one per test run to avoid cross-talk).
    """
    interface = resolve_interface(interface)
    if interface == "socketcan":
        return can.Bus(
            interface="socketcan", channel=channel or DEFAULT_SOCKETCAN_CHANNEL, receive_own_messages=False
        )
    if interface == "udp_multicast":
        return can.Bus(
            interface="udp_multicast",
            channel=channel or DEFAULT_UDP_GROUP,
            port=port or DEFAULT_UDP_PORT,
            hop_limit=1,
            receive_own_messages=False,
        )
    if interface == "virtual":
        return can.Bus(
            interface="virtual",
            channel=channel or DEFAULT_VIRTUAL_CHANNEL,
            receive_own_messages=False,
            rx_queue_size=VIRTUAL_RX_QUEUE,
        )
    raise ValueError(f"unsupported interface {interface!r} (socketcan, udp_multicast, virtual, auto)")


def to_message(arb_id: int, data: bytes) -> can.Message:
    """A standard-id classic CAN message for (arbitration id, payload)."""
    return can.Message(arbitration_id=arb_id, data=data, is_extended_id=False)


def from_message(msg: can.Message) -> tuple[int, bytes] | None:
    """(arbitration id, payload) of a received message; None for error, remote, extended or FD frames."""
    if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd:
        return None
    return msg.arbitration_id, bytes(msg.data)


class FramePort:
    """Send and receive (arbitration id, payload) pairs on a python-can bus, never blocking forever.

    Send failures (full virtual queue, ENOBUFS on socketcan) are counted, not raised: a real-time loop must
    not die on one lost frame.
    """

    def __init__(self, bus: can.BusABC, send_timeout: float = SEND_TIMEOUT_S) -> None:
        self.bus = bus
        self.send_timeout = send_timeout
        self.send_errors = 0
        self.sent = 0
        self.received = 0

    def send(self, arb_id: int, data: bytes) -> bool:
        """Send one frame; False (and counted) if python-can could not queue it."""
        try:
            msg = can.Message(arbitration_id=arb_id, data=data, is_extended_id=False)
            self.bus.send(msg, self.send_timeout)
        except can.CanError:
            self.send_errors += 1
            return False
        self.sent += 1
        return True

    def recv(self, timeout: float) -> tuple[int, bytes, float] | None:
        """Next frame as (arbitration id, payload, timestamp s) within ``timeout`` s, or None.

        Non-data frames (error, remote, extended, FD) are skipped.
        """
        msg = self.bus.recv(timeout)
        while msg is not None:
            if not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd):
                self.received += 1
                return msg.arbitration_id, bytes(msg.data), msg.timestamp
            msg = self.bus.recv(0.0)
        return None

    def close(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()
