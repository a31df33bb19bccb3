"""Open a python-can bus for the puck protocol, and the thin frame <-> ``can.Message`` helpers.

Interfaces:

- ``socketcan``: channel ``vcan0`` (or ``can0``); kernel filters, kernel timestamps.
- ``udp_multicast``: between processes on this host (IPv4 group ``239.74.163.2`` by default, hop limit 1,
  so frames do not leave the machine); no delivery guarantee, never burst on it.
- ``virtual``: inside one process, reliable and ordered; a finite ``rx_queue_size`` so a reader that stops
  reading cannot grow memory, and callers send with :data:`SEND_TIMEOUT_S` so a full queue never blocks.
- ``auto``: ``socketcan`` on ``vcan0`` if ``/sys/class/net/vcan0`` exists, else ``udp_multicast``.

``receive_own_messages`` is always False (udp_multicast rejects True). Note that udp_multicast nevertheless
delivers a socket's own datagrams back to it (multicast loopback): :class:`FramePort` filters those echoes.
"""

from __future__ import annotations

import os
from collections import deque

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
    not die on one lost frame. ``filter_echo`` (default: True on udp_multicast) drops received frames equal
    to ones this port sent recently (the multicast loopback of our own frames), counted in ``echoes``.
    """

    ECHO_WINDOW = 64
    """Sent frames remembered for echo filtering."""

    def __init__(
        self, bus: can.BusABC, send_timeout: float = SEND_TIMEOUT_S, filter_echo: bool | None = None
    ) -> None:
        self.bus = bus
        self.send_timeout = send_timeout
        if filter_echo is None:
            filter_echo = type(bus).__name__ == "UdpMulticastBus"
        self._echo: deque[tuple[int, bytes]] | None = deque(maxlen=self.ECHO_WINDOW) if filter_echo else None
        self.send_errors = 0
        self.sent = 0
        self.received = 0
        self.echoes = 0

    def send(self, arb_id: int, data: bytes) -> bool:
        """Send one frame; False (and counted) if python-can could not queue it."""
        try:
            msg = can.Message(arbitration_id=arb_id, data=data, is_extended_id=False)
            self.bus.send(msg, self.send_timeout)
        except can.CanError:
            self.send_errors += 1
            return False
        self.sent += 1
        if self._echo is not None:
            self._echo.append((arb_id, data))
        return True

    def _is_echo(self, arb_id: int, data: bytes) -> bool:
        echo = self._echo
        if not echo:
            return False
        key = (arb_id, data)
        if echo[0] == key:
            echo.popleft()
            return True
        try:
            k = echo.index(key)
        except ValueError:
            return False
        for _ in range(k + 1):  # older echoes before it were lost
            echo.popleft()
        return True

    def recv(self, timeout: float) -> tuple[int, bytes, float] | None:
        """Next frame as (arbitration id, payload, timestamp s) within ``timeout`` s, or None.

        Non-data frames (error, remote, extended, FD) are skipped.
        """
        msg = self.bus.recv(timeout)
        while msg is not None:
            if not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd):
                data = bytes(msg.data)
                if self._echo is not None and self._is_echo(msg.arbitration_id, data):
                    self.echoes += 1
                else:
                    self.received += 1
                    return msg.arbitration_id, data, msg.timestamp
            msg = self.bus.recv(0.0)
        return None

    def close(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()
