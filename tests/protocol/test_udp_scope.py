"""udp_multicast confined to the host: frames travel on loopback only, the socket is bound to the group (no
unicast reaches it), and nothing sent on another interface is received."""

from __future__ import annotations

import random
import socket
import time

import can
import pytest

from wamrt.config import ConfigError, config_from_table
from wamrt.protocol.bus import DEFAULT_UDP_GROUP, UDP_DATAGRAM_MAX, FramePort, open_bus
from wamrt.protocol.udp_bus import WamrtUdpBus, is_host_confined


def _port() -> int:
    return random.randint(45000, 60000)


def _recv(port: FramePort, timeout: float = 0.5) -> tuple[int, bytes] | None:
    end = time.monotonic() + timeout
    while (left := end - time.monotonic()) > 0.0:
        frame = port.recv(left)
        if frame is not None:
            return frame[0], frame[1]
    return None


def _non_loopback_ipv4() -> str | None:
    """This machine's address on its default route (no packet is sent by connecting a UDP socket)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))
        except OSError:
            return None
        addr = str(s.getsockname()[0])
    return None if addr.startswith("127.") or addr == "0.0.0.0" else addr


@pytest.fixture
def udp_port() -> int:
    return _port()


def test_host_scope_exchanges_frames_on_loopback(udp_port: int) -> None:
    a = FramePort(open_bus("udp_multicast", port=udp_port))
    b = FramePort(open_bus("udp_multicast", port=udp_port))
    try:
        assert a._sock is not None and is_host_confined(a._sock)
        assert a.send(0x123, b"\x01\x02")
        assert _recv(b) == (0x123, b"\x01\x02")
        assert b.send(0x124, b"\x03")
        assert _recv(a) == (0x124, b"\x03")  # a's own echo of 0x123 is filtered, not returned
        assert a.kernel_echo_filter and a.echoes == 0  # ... by the kernel: it never reached user space
        assert a.received == 1 and _recv(a, 0.1) is None
    finally:
        a.close()
        b.close()


def test_socket_is_bound_to_the_group_and_unicast_never_arrives(udp_port: int) -> None:
    from can.interfaces.udp_multicast.utils import pack_message

    rx = FramePort(open_bus("udp_multicast", port=udp_port))
    tx = FramePort(open_bus("udp_multicast", port=udp_port))
    raw = pack_message(can.Message(arbitration_id=0x55, data=b"\x09", is_extended_id=False))
    try:
        assert rx._sock is not None and rx._sock.getsockname() == (DEFAULT_UDP_GROUP, udp_port)
        targets = ["127.0.0.1"] + [a for a in (_non_loopback_ipv4(),) if a is not None]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as inj:
            for addr in targets:
                inj.sendto(raw, (addr, udp_port))
        time.sleep(0.05)
        assert tx.send(0x10, b"\x01")
        assert _recv(rx) == (0x10, b"\x01")  # the unicast datagrams sent first never arrived
        assert _recv(tx, 0.1) is None
        assert rx.received == 1 and tx.received == 0
    finally:
        rx.close()
        tx.close()


def test_datagrams_are_read_whole_up_to_the_read_size_and_longer_ones_are_counted(udp_port: int) -> None:
    """A 64-byte CAN FD frame fits the fast path's read (skipped whole: not a classic frame, not malformed);
    a datagram longer than ``UDP_DATAGRAM_MAX`` arrives truncated, is counted malformed, and the port goes
    on receiving."""
    from can.interfaces.udp_multicast.utils import pack_message

    rx = FramePort(open_bus("udp_multicast", port=udp_port))
    tx = FramePort(open_bus("udp_multicast", port=udp_port))
    fd = can.Message(arbitration_id=0x1ABCDEF, data=bytes(range(64)), is_fd=True, is_extended_id=True)
    named = can.Message(arbitration_id=0x22, data=b"\x01", is_extended_id=False, channel="c" * 400)
    assert len(pack_message(fd)) < UDP_DATAGRAM_MAX < len(pack_message(named))
    try:
        tx.bus.send(fd)  # the bus's own send (python-can's API), not the port's packed fast path
        assert _recv(rx, 0.2) is None
        assert rx.malformed == 0 and rx.received == 0
        tx.bus.send(named)
        assert _recv(rx, 0.2) is None
        assert rx.malformed == 1
        assert tx.send(0x10, b"\x01")
        assert _recv(rx) == (0x10, b"\x01")
    finally:
        rx.close()
        tx.close()


def test_network_scope_does_not_reach_a_host_scoped_bus(udp_port: int) -> None:
    if _non_loopback_ipv4() is None:
        pytest.skip("no non-loopback interface to send on")
    host = FramePort(open_bus("udp_multicast", port=udp_port))
    net = FramePort(open_bus("udp_multicast", port=udp_port, multicast_scope="network"))
    try:
        assert net._sock is not None and not is_host_confined(net._sock)
        assert net.send(0x20, b"\x01")
        assert _recv(host, 0.3) is None  # sent on the default route's interface: not on loopback
    finally:
        host.close()
        net.close()


def test_bad_scope_is_refused() -> None:
    with pytest.raises(ValueError, match="multicast_scope"):
        open_bus("udp_multicast", port=_port(), multicast_scope="everywhere")
    with pytest.raises(ConfigError, match=r"bus\.multicast_scope"):
        config_from_table({"bus": {"multicast_scope": "everywhere"}})


def test_kernel_echo_filter_drops_only_our_own_frames(udp_port: int) -> None:
    """Three ports on one group: each receives the other two's frames exactly once and never its own."""
    ports = [FramePort(open_bus("udp_multicast", port=udp_port)) for _ in range(3)]
    try:
        assert all(p.kernel_echo_filter for p in ports)
        for i, p in enumerate(ports):
            assert p.send(0x100 + i, bytes([i]))
        time.sleep(0.05)
        for i, p in enumerate(ports):
            got = set()
            while (f := _recv(p, 0.1)) is not None:
                got.add(f)
            assert got == {(0x100 + j, bytes([j])) for j in range(3) if j != i}
            assert p.received == 2 and p.echoes == 0
    finally:
        for p in ports:
            p.close()


def test_without_the_kernel_filter_echoes_are_compared_in_user_space(udp_port: int) -> None:
    """Where the kernel does not take the socket filter, our own frames come back and the port drops them
    by comparison (python-can's API, no fast path)."""
    bus = can.Bus(interface="wamrt_udp", port=udp_port, kernel_echo_filter=False)
    assert isinstance(bus, WamrtUdpBus) and not bus.own_echoes_filtered
    a = FramePort(bus, fast=False)
    b = FramePort(open_bus("udp_multicast", port=udp_port))
    try:
        assert not a.kernel_echo_filter
        assert a.send(0x123, b"\x01")
        assert _recv(b) == (0x123, b"\x01")
        assert b.send(0x124, b"\x03")
        assert _recv(a) == (0x124, b"\x03")
        assert a.echoes == 1
    finally:
        a.close()
        b.close()


def _udp_out_datagrams() -> int:
    with open("/proc/net/snmp") as f:
        rows = [line.split() for line in f if line.startswith("Udp:")]
    return int(rows[1][rows[0].index("OutDatagrams")])


def test_warm_up_sends_a_datagram_that_reaches_no_port_on_the_bus(udp_port: int) -> None:
    """``FramePort.warm_up`` goes through the kernel's send path (counted in /proc/net/snmp) to the sender's
    own socket, whose filter drops it: neither port receives anything, and no frame is counted as sent."""
    a = FramePort(open_bus("udp_multicast", port=udp_port))
    b = FramePort(open_bus("udp_multicast", port=udp_port))
    try:
        out0 = _udp_out_datagrams()
        for _ in range(50):
            a.warm_up()
        assert _udp_out_datagrams() - out0 >= 50
        assert _recv(b, 0.1) is None and _recv(a, 0.05) is None
        assert a.sent == 0 and b.received == 0 and a.malformed == 0 and b.malformed == 0
        assert a.send(0x125, b"\x07")  # the bus is unaffected
        assert _recv(b) == (0x125, b"\x07")
    finally:
        a.close()
        b.close()


def test_warm_up_is_a_no_op_off_the_udp_fast_path() -> None:
    channel = f"warm-{_port()}"
    v = FramePort(open_bus("virtual", channel=channel))
    w = FramePort(open_bus("virtual", channel=channel))
    try:
        v.warm_up()
        assert v.sent == 0 and _recv(w, 0.05) is None
    finally:
        v.close()
        w.close()


def test_wamrt_udp_is_a_python_can_interface_and_speaks_udp_multicasts_format(udp_port: int) -> None:
    """``can.Bus(interface="wamrt_udp")`` resolves through the package's ``can.interface`` entry point, and
    frames cross between it and python-can's own ``udp_multicast`` both ways (network scope, where
    python-can sends: the default route's interface)."""
    if _non_loopback_ipv4() is None:
        pytest.skip("no non-loopback interface to send on")
    ours = can.Bus(interface="wamrt_udp", port=udp_port, scope="network")
    theirs = can.Bus(interface="udp_multicast", channel=DEFAULT_UDP_GROUP, port=udp_port, hop_limit=1)
    try:
        assert isinstance(ours, WamrtUdpBus) and not is_host_confined(ours.tx_socket)
        ours.send(can.Message(arbitration_id=0x31, data=b"\x01\x02", is_extended_id=False))
        got = theirs.recv(0.5)
        assert got is not None and (got.arbitration_id, bytes(got.data)) == (0x31, b"\x01\x02")
        theirs.send(can.Message(arbitration_id=0x32, data=b"\x03", is_extended_id=False))
        got = ours.recv(0.5)
        while got is not None and got.arbitration_id == 0x31:  # where the kernel filter is unavailable
            got = ours.recv(0.5)
        assert got is not None and (got.arbitration_id, bytes(got.data)) == (0x32, b"\x03")
    finally:
        ours.shutdown()
        theirs.shutdown()


def test_wamrt_udp_refuses_what_it_cannot_do(udp_port: int) -> None:
    with pytest.raises(ValueError, match="IPv4 multicast group"):
        can.Bus(interface="wamrt_udp", channel="10.0.0.1", port=udp_port)
    with pytest.raises(ValueError, match="multicast_scope"):
        can.Bus(interface="wamrt_udp", port=udp_port, scope="site")
    with pytest.raises(can.CanInterfaceNotImplementedError):
        can.Bus(interface="wamrt_udp", port=udp_port, receive_own_messages=True)
    with pytest.raises(ValueError, match="IPv4 group"):
        open_bus("udp_multicast", channel="ff02::1:2", port=udp_port)
