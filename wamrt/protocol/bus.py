"""Open a python-can bus for the puck protocol, and the thin frame <-> ``can.Message`` helpers.

Interfaces:

- ``socketcan``: channel ``vcan0`` (or ``can0``); kernel filters, kernel timestamps.
- ``udp_multicast``: between processes on this host, through wamrt's python-can interface ``wamrt_udp``
  (:mod:`wamrt.protocol.udp_bus`: python-can's ``udp_multicast`` wire format, so either interoperates on one
  group and port; IPv4 group ``239.74.163.2`` by default, hop limit 1; no delivery guarantee, never burst
  on it). ``multicast_scope="host"`` (the default) keeps it on loopback and bound to the group (no unicast
  reaches it); ``"network"`` uses the default route's interface, for emulator and host on two machines.
  An IPv6 group in ``network`` scope opens python-can's own ``udp_multicast`` (no fast path).
- ``virtual``: inside one process, reliable and ordered; a finite ``rx_queue_size`` so a reader that stops
  reading cannot grow memory, and callers send with :data:`SEND_TIMEOUT_S` so a full queue never blocks.
- ``auto``: ``socketcan`` on ``vcan0`` if ``/sys/class/net/vcan0`` exists, else ``udp_multicast``.

``receive_own_messages`` is always False. Multicast loopback nevertheless delivers a socket's own datagrams
back to the host's members: ``wamrt_udp`` drops its own in the kernel where socket filters are available;
elsewhere (and on python-can's ``udp_multicast``) :class:`FramePort` filters those echoes by comparing
with the frames it sent.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import socket
import struct
import time
from collections import deque

import can

from wamrt.protocol.bus_log import BusLog
from wamrt.protocol.udp_bus import DATAGRAM_MAX, WamrtUdpBus
from wamrt.protocol.udp_wire import pack_frame, unpack_frame

DEFAULT_VIRTUAL_CHANNEL = "wamrt"
DEFAULT_UDP_GROUP = "239.74.163.2"
DEFAULT_UDP_PORT = 43113
DEFAULT_SOCKETCAN_CHANNEL = "vcan0"
VIRTUAL_RX_QUEUE = 4096
"""Frames a virtual bus buffers before sends to it fail (~0.7 s of 6-frame cycles at 1 kHz)."""
SEND_TIMEOUT_S = 0.005
"""Timeout every send in wamrt passes to python-can (virtual blocks forever with None)."""
UDP_INTERFACE = "wamrt_udp"
"""The python-can interface ``udp_multicast`` opens (registered by this package's ``can.interface`` entry
point)."""
UDP_DATAGRAM_MAX = DATAGRAM_MAX
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
"""Linux: the kernel stamps each datagram with its arrival time (CLOCK_REALTIME, struct timespec)."""
_TIMESPEC = struct.Struct("@ll")
"""Bytes the udp fast path reads per datagram (a longer one arrives truncated and is counted malformed)."""
MULTICAST_SCOPES = ("host", "network")


def resolve_interface(interface: str) -> str:
    """``auto`` -> ``socketcan`` if vcan0 exists, else ``udp_multicast``; other names unchanged."""
    if interface == "auto":
        return "socketcan" if os.path.exists("/sys/class/net/vcan0") else "udp_multicast"
    return interface


def open_bus(
    interface: str = "auto",
    channel: str | None = None,
    port: int | None = None,
    multicast_scope: str = "host",
) -> can.BusABC:
    """Open a bus by interface name with the options the puck protocol needs.

    ``channel``: socketcan interface name, multicast group address or virtual channel name (defaults above).
    ``port``: UDP port for ``udp_multicast`` (use a private one per test run to avoid cross-talk).
    ``multicast_scope``: ``host`` (loopback only, the default) or ``network`` (udp_multicast only; every
    process on one bus must use the same scope).
    """
    if multicast_scope not in MULTICAST_SCOPES:
        raise ValueError(f"multicast_scope must be one of {MULTICAST_SCOPES}, not {multicast_scope!r}")
    interface = resolve_interface(interface)
    if interface == "socketcan":
        name = channel or DEFAULT_SOCKETCAN_CHANNEL
        try:
            return can.Bus(interface="socketcan", channel=name, receive_own_messages=False)
        except OSError as e:
            raise OSError(e.errno, f"socketcan {name}: {e.strerror or e}{_socketcan_hint(e.errno)}") from e
    if interface == "udp_multicast":
        group = channel or DEFAULT_UDP_GROUP
        if ":" in group:  # IPv6: python-can's own interface, its public API only
            if multicast_scope == "host":
                raise ValueError(f"multicast_scope 'host' needs an IPv4 group, not {group!r}")
            return can.Bus(
                interface="udp_multicast",
                channel=group,
                port=port or DEFAULT_UDP_PORT,
                hop_limit=1,
                receive_own_messages=False,
            )
        return can.Bus(
            interface=UDP_INTERFACE,
            channel=group,
            port=port or DEFAULT_UDP_PORT,
            hop_limit=1,
            scope=multicast_scope,
        )
    if interface == "virtual":
        return can.Bus(
            interface="virtual",
            channel=channel or DEFAULT_VIRTUAL_CHANNEL,
            receive_own_messages=False,
            rx_queue_size=VIRTUAL_RX_QUEUE,
        )
    raise ValueError(f"unsupported interface {interface!r} (socketcan, udp_multicast, virtual, auto)")


def _socketcan_hint(errno_value: int | None) -> str:
    if errno_value == errno.ENODEV:
        return (
            " (for a virtual one: ip link add dev vcan0 type vcan && ip link set up vcan0; "
            "without SocketCAN: --bus udp_multicast)"
        )
    if errno_value == errno.EAFNOSUPPORT:
        return " (this kernel has no SocketCAN: modprobe can-raw vcan, or --bus udp_multicast)"
    return ""


def to_message(arb_id: int, data: bytes) -> can.Message:
    """A standard-id classic CAN message for (arbitration id, payload)."""
    return can.Message(arbitration_id=arb_id, data=data, is_extended_id=False)


def from_message(msg: can.Message) -> tuple[int, bytes] | None:
    """(arbitration id, payload) of a received message; None for error, remote, extended or FD frames."""
    if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd:
        return None
    return msg.arbitration_id, bytes(msg.data)


_WARM_UP_DATAGRAM = bytes(160)
"""The size of a packed frame (:meth:`FramePort.warm_up`)."""


class FramePort:
    """Send and receive (arbitration id, payload) pairs on a python-can bus, never blocking forever.

    Send failures (full virtual queue, ENOBUFS on socketcan) are counted, not raised: a real-time loop must
    not die on one lost frame. ``filter_echo`` (default: True on udp_multicast) drops received frames equal
    to ones this port sent recently (the multicast loopback of our own frames), counted in ``echoes``.

    On ``wamrt_udp`` (``fast``, the default there) the port reads and writes the bus's public sockets in
    python-can's wire format (a msgpack map per frame) but skips the ``can.Message`` round trip and the map
    (:mod:`wamrt.protocol.udp_wire`): constant frames are packed once, our own echoes (where the kernel does
    not drop them: ``kernel_echo_filter``) are recognised by their raw bytes before any decoding, frames are
    drained with non-blocking reads, and only a wait for a frame that is not there yet blocks (``select``
    with a microsecond timeout). The time spent
    blocked is accumulated in :attr:`wait_s` (all interfaces), so a caller can tell waiting from working.

    ``bus_log``: every frame sent and received is also handed to a :class:`~wamrt.protocol.bus_log.BusLog`
    (a deque append; its own thread writes the file). None (the default) costs one comparison per frame.
    """

    ECHO_WINDOW = 64
    """Sent frames remembered for echo filtering."""
    PACK_CACHE = 256
    """Distinct constant frames kept packed (udp fast path)."""

    def __init__(
        self,
        bus: can.BusABC,
        send_timeout: float = SEND_TIMEOUT_S,
        filter_echo: bool | None = None,
        fast: bool | None = None,
    ) -> None:
        self.bus = bus
        self.send_timeout = send_timeout
        udp = bus if isinstance(bus, WamrtUdpBus) else None
        kernel_filtered = udp is not None and udp.own_echoes_filtered
        if filter_echo is None:  # multicast loopback echoes our frames unless the kernel drops them
            filter_echo = (udp is not None and not kernel_filtered) or type(bus).__name__ == "UdpMulticastBus"
        self._echo: deque[object] | None = deque(maxlen=self.ECHO_WINDOW) if filter_echo else None
        self.send_errors = 0
        self.sent = 0
        self.received = 0
        self.echoes = 0
        self.malformed = 0
        self.unstamped = 0
        """Frames received without the kernel's time stamp though it was asked for (their time is the
        read's)."""
        self.wait_s = 0.0
        """Total time spent blocked waiting for a frame (s)."""
        self.spin_s = 0.0
        """udp fast path: waits up to this long busy-poll instead of sleeping in ``select`` (a pinned
        real-time thread saves the wake-up latency; never use it on a CPU shared with the peer)."""
        self._sock: socket.socket | None = None
        self._send_sock: socket.socket | None = None
        self._warm_dest: tuple[str, int] | None = None
        self.kernel_echo_filter = kernel_filtered
        """True when our own echoes are dropped by the kernel (``echoes`` then stays 0)."""
        self.bus_log: BusLog | None = None
        """Where every frame sent and received is traced (``--bus-log``); None: no trace."""
        self._kernel_stamps = False
        self.sent_at = 0.0
        """CLOCK_MONOTONIC time (s) the last frame left (was handed to the kernel)."""
        self._anc_size = 0
        if (fast is None or fast) and udp is not None:
            self._setup_fast(udp)

    # --- udp_multicast fast path ------------------------------------------------------------------------

    def _setup_fast(self, bus: WamrtUdpBus) -> None:
        sock = bus.rx_socket
        self._sock = sock
        self._send_sock = bus.tx_socket
        if bus.own_echoes_filtered:
            self._warm_dest = bus.tx_socket.getsockname()
        dest = bus.destination
        self._dest = dest
        self._packed: dict[tuple[int, bytes], bytes] = {}
        self._select = select.select
        self._rlist = [sock]
        # Zero-timeout polls go through a registered poll object: no fd sets to build from a list each
        # call (about 0.33 against 0.8 us per poll here). Waits with a timeout stay with ``select``, whose
        # timeout has microsecond resolution (``poll`` rounds up to whole milliseconds).
        self._poller = select.poll()
        self._poller.register(sock, select.POLLIN)

    def _pack(self, arb_id: int, data: bytes) -> bytes:
        key = (arb_id, data)
        raw = self._packed.get(key)
        if raw is None:
            raw = pack_frame(arb_id, data)
            if len(self._packed) < self.PACK_CACHE and len(data) <= 4:
                self._packed[key] = raw  # requests and short replies repeat; torque frames mostly do not
        return raw

    def _send_fast(self, sock: socket.socket, arb_id: int, data: bytes) -> bool:
        try:
            raw = self._pack(arb_id, data)
            sock.sendto(raw, self._dest)
            self.sent_at = time.monotonic()
        except (OSError, ValueError):  # ValueError: not a classic standard-id frame (udp_wire.pack_frame)
            self.send_errors += 1
            return False
        self.sent += 1
        if self._echo is not None:
            self._echo.append(raw)
        bl = self.bus_log
        if bl is not None:
            bl.sent(arb_id, data)
        return True

    def _wait_readable(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the socket to become readable, busy-polling when the wait fits in
        ``spin_s``; the time goes to :attr:`wait_s`."""
        t0 = time.perf_counter()
        if timeout <= self.spin_s:
            end = t0 + timeout
            while not (ready := bool(self._poller.poll(0))):
                if time.perf_counter() >= end:
                    break
        else:
            ready = bool(self._select(self._rlist, (), (), timeout)[0])
        self.wait_s += time.perf_counter() - t0
        return ready

    def _recv_fast(self, sock: socket.socket, timeout: float) -> tuple[int, bytes, float] | None:
        echo = self._echo
        waited = False
        if timeout <= self.spin_s and not self._poller.poll(0):
            # Nothing queued: poll (or return) before receiving. A receive that finds nothing raises
            # BlockingIOError, which costs more than the poll, and a busy-polling loop would pay it for
            # every reply of every cycle.
            if timeout <= 0.0 or not self._wait_readable(timeout):
                return None
            waited = True
        stamped = self._kernel_stamps
        while True:
            try:
                if stamped:
                    raw, anc, _, _ = sock.recvmsg(UDP_DATAGRAM_MAX, self._anc_size)
                else:
                    raw = sock.recv(UDP_DATAGRAM_MAX)
            except BlockingIOError:
                # After an echo (or a poll that raced with another reader) the caller re-waits what is left.
                if waited or timeout <= 0.0 or not self._wait_readable(timeout):
                    return None
                waited = True
                continue
            except OSError:
                return None
            if echo and self._is_echo(raw):
                self.echoes += 1
                continue
            try:
                frame = unpack_frame(raw)
            except Exception:
                self.malformed += 1
                continue
            if frame is None:
                continue
            self.received += 1
            if stamped and anc and anc[0][1] == SO_TIMESTAMPNS:
                sec, nsec = _TIMESPEC.unpack_from(anc[0][2])
                t = sec + nsec * 1e-9
            else:
                if stamped:
                    self.unstamped += 1
                t = time.time()
            bl = self.bus_log
            if bl is not None:
                bl.received(frame[0], frame[1], t)
            return frame[0], frame[1], t

    def enable_kernel_stamps(self) -> bool:
        """Time-stamp received frames with the kernel's arrival time (udp fast path: ``SO_TIMESTAMPNS``;
        socketcan and python-can's udp_multicast always do). The timestamp stays CLOCK_REALTIME seconds, as
        ``time.time()``. True when the frames' timestamps are the kernel's."""
        sock = self._sock
        if sock is None:
            return type(self.bus).__name__ in ("SocketcanBus", "UdpMulticastBus")
        try:
            sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        except OSError:
            return False
        self._anc_size = socket.CMSG_SPACE(_TIMESPEC.size)
        self._kernel_stamps = True
        return True

    # --- public API ---------------------------------------------------------------------------------------

    def send(self, arb_id: int, data: bytes) -> bool:
        """Send one frame; False (and counted) if python-can could not queue it."""
        sock = self._send_sock
        if sock is not None:
            return self._send_fast(sock, arb_id, data)
        try:
            msg = can.Message(arbitration_id=arb_id, data=data, is_extended_id=False)
            self.bus.send(msg, self.send_timeout)
        except can.CanError:
            self.send_errors += 1
            return False
        self.sent_at = time.monotonic()
        self.sent += 1
        if self._echo is not None:
            self._echo.append((arb_id, data))
        bl = self.bus_log
        if bl is not None:
            bl.sent(arb_id, data)
        return True

    @property
    def fast(self) -> bool:
        """True on the udp_multicast fast path, where receiving (or finding nothing) costs about a
        microsecond."""
        return self._sock is not None

    def warm_up(self) -> None:
        """Send one frame-sized datagram to the sender socket's own address, where its filter drops it
        (host-confined udp fast path; a no-op otherwise). Nothing reaches the bus or any other socket.

        Why: on this project's VM the first ``sendto`` of a cycle cost 10-15 us p50, the next one within
        ~50 us about 4-6 us (measured, ``wamrt bench`` ``compute_parts_us``): the kernel's send path goes
        cold between cycles. A loop calls this in the spin just before its release, so that the cycle's GET
        P finds it warm."""
        if self._warm_dest is not None and self._send_sock is not None:
            with contextlib.suppress(OSError):
                self._send_sock.sendto(_WARM_UP_DATAGRAM, self._warm_dest)

    def _is_echo(self, key: object) -> bool:
        echo = self._echo
        if not echo:
            return False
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
        sock = self._sock
        if sock is not None:
            return self._recv_fast(sock, timeout)
        if timeout > 0.0:
            t0 = time.perf_counter()
            msg = self.bus.recv(timeout)
            self.wait_s += time.perf_counter() - t0
        else:
            msg = self.bus.recv(0.0)
        while msg is not None:
            if not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id or msg.is_fd):
                data = bytes(msg.data)
                if self._echo is not None and self._is_echo((msg.arbitration_id, data)):
                    self.echoes += 1
                else:
                    self.received += 1
                    bl = self.bus_log
                    if bl is not None:
                        bl.received(msg.arbitration_id, data, msg.timestamp)
                    return msg.arbitration_id, data, msg.timestamp
            msg = self.bus.recv(0.0)
        return None

    def close(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()
