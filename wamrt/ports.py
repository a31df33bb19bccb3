"""Free loopback ports for the processes a command or a test starts (Zenoh endpoints, udp_multicast buses).

A port the kernel hands out for ``bind(0)`` lies in its ephemeral range, the same range it draws the
source ports of outgoing connections from. A client that keeps trying to connect to such a port before its
server listens can be given that very port as its own source and connect to itself (TCP's simultaneous
open), after which the server cannot bind it. So the TCP ports here come from below the ephemeral range.
"""

from __future__ import annotations

import random
import socket
from pathlib import Path

PORT_RANGE = Path("/proc/sys/net/ipv4/ip_local_port_range")
"""Where Linux keeps its ephemeral range ("low high")."""
BELOW = 20_000
"""The lowest port :func:`free_tcp_port` picks."""


def ephemeral_low() -> int:
    """The first port of the kernel's ephemeral range (32768 when it cannot be read)."""
    try:
        return int(PORT_RANGE.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 32_768


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on ``host`` now, below the ephemeral range (else one the kernel picks)."""
    low = ephemeral_low()
    rng = random.Random()
    for _ in range(200):
        port = rng.randrange(BELOW, low) if low > BELOW + 100 else 0
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return int(s.getsockname()[1])
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def free_udp_port() -> int:
    """A UDP port free on every interface now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        return int(s.getsockname()[1])
