"""After a stall of its answering thread the emulator takes the queued frames together and answers only the
newest position request (``EmulatedArm.backlog``): the host has given up on the older ones, and answering
each first, paced as the bus would, delays the one it waits for. Every other frame is kept, in order."""

from __future__ import annotations

from lockstep_support import make_lockstep

from wamrt.protocol import codec, ids
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.properties import MotorProp, SafetyProp

GET_P = bytes((int(MotorProp.P),))


def test_a_backlog_keeps_every_frame_but_the_superseded_position_requests() -> None:
    ls = make_lockstep()
    bus = open_bus("virtual", ls.sniffer.channel_info.split()[-1])
    ls.buses.append(bus)
    port = FramePort(bus)
    torques = codec.encode_torques(0, 0, 0, 100)
    get_mode = bytes((int(SafetyProp.MODE),))
    sent = [
        (ids.ID_GET_P_GROUP4, GET_P),
        (ids.ID_TORQUES, torques),
        (ids.ID_GET_P_GROUP4, GET_P),
        (ids.make_id(False, ids.HOST, ids.SAFETY), get_mode),
        (ids.ID_TORQUES, torques),
        (ids.ID_GET_P_GROUP4, GET_P),
        (ids.ID_TORQUES, torques),
    ]
    for arb_id, data in sent:
        port.send(arb_id, data)
    got = [(f[0], f[1]) for f in ls.arm.backlog(None)]
    # the two older requests go; the torques, the property request and the newest request stay in order
    assert got == [sent[1], sent[3], sent[4], sent[5], sent[6]]
    assert ls.arm.superseded == 2
    # a lone request (the ordinary cycle) is never dropped
    port.send(ids.ID_GET_P_GROUP4, GET_P)
    assert [(f[0], f[1]) for f in ls.arm.backlog(None)] == [(ids.ID_GET_P_GROUP4, GET_P)]
    assert ls.arm.superseded == 2
