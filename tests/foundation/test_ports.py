"""Free ports for the processes the tests and commands start: TCP ones below the ephemeral range, where a
client retrying a connection can never be handed the same port as its own source (and connect to itself)."""

from __future__ import annotations

import socket

from wamrt.ports import ephemeral_low, free_tcp_port, free_udp_port


def test_a_free_tcp_port_is_below_the_ephemeral_range_and_bindable() -> None:
    low = ephemeral_low()
    ports = {free_tcp_port() for _ in range(20)}
    assert all(p < low for p in ports) and len(ports) > 1
    for p in list(ports)[:3]:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", p))  # free when handed out
            s.listen()


def test_a_port_in_use_is_not_handed_out() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", free_tcp_port()))
        s.listen()
        taken = s.getsockname()[1]
        assert all(free_tcp_port() != taken for _ in range(200))


def test_a_free_udp_port() -> None:
    p = free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", p))
