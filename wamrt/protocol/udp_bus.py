"""``wamrt_udp``: a python-can interface plug-in for CAN frames over UDP multicast, in python-can's own
``udp_multicast`` wire format (one msgpack map per frame), on sockets it owns.

Registered through python-can's ``can.interface`` entry point, so ``can.Bus(interface="wamrt_udp", ...)``
opens it like any other interface, and it interoperates with python-can's ``udp_multicast`` on the same
group and port. What it adds, and why wamrt uses it instead of ``udp_multicast``:

- ``scope="host"`` (the default): the receive socket is bound to the group address (no unicast datagram,
  from anywhere, reaches it), joins the group on ``lo`` only, and frames are sent on ``lo`` with a hop
  limit of 1: nothing leaves the machine, and a datagram costs ~2 us instead of ~20 us through a NIC
  driver. ``scope="network"`` binds the port on every address and joins on the default route's
  interface, as ``udp_multicast`` does, for an emulator on another machine.
- Its own frames do not come back: multicast loopback delivers every datagram to every member socket on
  the host, the sender's included, so frames are sent from a second socket whose source port the receive
  socket's kernel filter (classic BPF) drops. ``own_echoes_filtered`` says whether the kernel took the
  filter; where it did not, the caller compares (:class:`~wamrt.protocol.bus.FramePort` does).
- The sockets are public (:attr:`rx_socket`, :attr:`tx_socket`, :attr:`destination`), non-blocking, with a
  1 MiB receive buffer, so a real-time caller can read and write datagrams without building a
  ``can.Message`` per frame (:mod:`wamrt.protocol.udp_wire` packs and parses them).

IPv4 groups only (python-can's ``udp_multicast`` also speaks IPv6).
"""

from __future__ import annotations

import contextlib
import select
import socket
import struct
import time
from typing import Any

import can
from can.interfaces.udp_multicast.utils import pack_message, unpack_message

from wamrt.protocol.udp_wire import unpack_frame

DEFAULT_GROUP = "239.74.163.2"
DEFAULT_PORT = 43113
SCOPES = ("host", "network")
RCVBUF = 1 << 20
"""Receive buffer asked for (bytes): a stalled reader must not lose frames."""
DATAGRAM_MAX = 448
"""Bytes read per datagram: a classic frame in python-can's format is 162, a 64-byte CAN FD frame about
240, and a buffer this small is one of CPython's small-object allocations (about 0.1 us per receive less
than 4096). A longer datagram arrives truncated and fails to parse."""
_LOOPBACK = socket.inet_aton("127.0.0.1")
_ANY = socket.inet_aton("0.0.0.0")
SO_ATTACH_FILTER = getattr(socket, "SO_ATTACH_FILTER", 26)
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)
IP_MULTICAST_ALL = getattr(socket, "IP_MULTICAST_ALL", 49)
"""Linux: 0 = deliver only the groups this socket joined, on the interfaces it joined them (the default 1
delivers every group any socket on the machine joined, on any interface)."""

BpfProgram = list[tuple[int, int, int, int]]
DROP_ALL: BpfProgram = [(0x06, 0, 0, 0)]


def drop_source_port(port: int) -> BpfProgram:
    """A socket filter for UDP sockets (offset 0 is the UDP header) dropping datagrams from ``port``."""
    return [
        (0x28, 0, 0, 0),  # ldh [0]: the source port
        (0x15, 0, 1, port),  # jeq #port: next (drop), else skip one (accept)
        (0x06, 0, 0, 0),  # ret #0: drop
        (0x06, 0, 0, 0xFFFFFFFF),  # ret #-1: accept whole
    ]


def attach_bpf(sock: socket.socket, program: BpfProgram) -> None:
    """Attach a classic BPF socket filter (``(code, jt, jf, k)`` instructions); OSError if refused."""
    import ctypes

    insns = ctypes.create_string_buffer(b"".join([struct.pack("HBBI", *i) for i in program]))
    fprog = struct.pack("@HP", len(program), ctypes.addressof(insns))  # struct sock_fprog
    sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, fprog)


def is_host_confined(sock: socket.socket) -> bool:
    """True if a multicast socket sends on loopback (``scope="host"``)."""
    try:
        return sock.getsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, 4) == _LOOPBACK
    except OSError:
        return False


def _ipv4_group(group: str) -> bytes:
    try:
        packed = socket.inet_aton(group)
    except OSError:
        raise ValueError(f"wamrt_udp needs an IPv4 multicast group, not {group!r}") from None
    if not 224 <= packed[0] <= 239:
        raise ValueError(f"{group!r} is not an IPv4 multicast group (224.0.0.0/4)")
    return packed


class WamrtUdpBus(can.BusABC):
    """CAN frames over IPv4 UDP multicast in python-can's ``udp_multicast`` format (module docstring).

    ``channel``: the group address; ``port``: the UDP port; ``hop_limit``: the multicast TTL; ``scope``:
    ``host`` (loopback only) or ``network``; ``kernel_echo_filter``: drop our own frames in the kernel
    (False: they are received like any other and the caller filters them). ``receive_own_messages`` is
    accepted for python-can's generic callers and must be False.
    """

    def __init__(
        self,
        channel: str = DEFAULT_GROUP,
        port: int = DEFAULT_PORT,
        hop_limit: int = 1,
        scope: str = "host",
        kernel_echo_filter: bool = True,
        receive_own_messages: bool = False,
        **kwargs: Any,
    ) -> None:
        if scope not in SCOPES:
            raise ValueError(f"multicast_scope must be one of {SCOPES}, not {scope!r}")
        if receive_own_messages:
            raise can.CanInterfaceNotImplementedError("wamrt_udp never receives its own messages")
        group = _ipv4_group(str(channel))
        self.group = str(channel)
        self.port = int(port)
        self.scope = scope
        self.destination: tuple[str, int] = (self.group, self.port)
        """Where frames are sent: (group, port)."""
        iface = _LOOPBACK if scope == "host" else _ANY
        self.rx_socket = self._open_rx(group, iface)
        """The receive socket: non-blocking, member of the group."""
        self.own_echoes_filtered = False
        """True when the kernel drops our own frames before :attr:`rx_socket` sees them."""
        try:
            self.tx_socket = self._open_tx(hop_limit, iface)
            """The send socket: non-blocking; never receives anything itself."""
            if kernel_echo_filter:
                with contextlib.suppress(OSError):  # no socket filters here: the caller compares
                    attach_bpf(self.tx_socket, DROP_ALL)
                    attach_bpf(self.rx_socket, drop_source_port(self.tx_socket.getsockname()[1]))
                    self.own_echoes_filtered = True
        except OSError:
            self.rx_socket.close()
            raise
        self.channel_info = f"wamrt_udp {self.group}:{self.port} ({scope})"
        super().__init__(channel=self.group, **kwargs)

    def _open_rx(self, group: bytes, iface: bytes) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            if iface == _LOOPBACK:
                sock.setsockopt(socket.IPPROTO_IP, IP_MULTICAST_ALL, 0)
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, _LOOPBACK)  # were it ever to send
                sock.bind((self.group, self.port))
            else:
                sock.bind(("", self.port))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, group + iface)
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF)
                if sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF) < RCVBUF:
                    sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, RCVBUF)  # needs CAP_NET_ADMIN
            sock.setblocking(False)
        except OSError:
            sock.close()
            raise
        return sock

    def _open_tx(self, hop_limit: int, iface: bytes) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, struct.pack("@I", hop_limit))
            sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            if iface == _LOOPBACK:
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, _LOOPBACK)
                sock.bind(("127.0.0.1", 0))
            else:
                sock.bind(("", 0))
            sock.setblocking(False)
        except OSError:
            sock.close()
            raise
        return sock

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send one frame (never blocks: a full socket buffer raises ``can.CanOperationError``)."""
        try:
            self.tx_socket.sendto(pack_message(msg), self.destination)
        except OSError as e:
            raise can.CanOperationError(f"wamrt_udp send failed: {e}") from e

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                raw = self.rx_socket.recv(DATAGRAM_MAX)
            except BlockingIOError:
                left = None if end is None else max(0.0, end - time.monotonic())
                if left == 0.0 or not select.select([self.rx_socket], [], [], left)[0]:
                    return None, False
                continue
            except OSError as e:
                raise can.CanOperationError(f"wamrt_udp receive failed: {e}") from e
            t = time.time()
            try:
                frame = unpack_frame(raw)
            except Exception:
                continue  # not a frame: a bus must go on receiving
            if frame is not None:
                msg = can.Message(timestamp=t, arbitration_id=frame[0], data=frame[1], is_extended_id=False)
            else:
                try:
                    msg = unpack_message(raw, replace={"timestamp": t}, check=True)
                except Exception:
                    continue
            return msg, False

    def fileno(self) -> int:
        return self.rx_socket.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self.tx_socket.close()
        self.rx_socket.close()
