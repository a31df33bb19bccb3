"""The emulator's answering path: the host's request schedule, the four replies back to back, kernel receive
stamps, the truth ring to the publisher process, and the reply-latency attribution of ``wamrt bench``."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from lockstep_support import LockStep

from sim_backend.pucks.request_schedule import GUARD_S, MISS_S, SPIN_S, RequestSchedule
from wamrt.api.emulator_publisher import row_truth
from wamrt.api.truth_ring import COLUMNS, CYCLE, MARGIN, TICK, TruthRing
from wamrt.bench.replies import attribute, daemon_figures, fault_lines, format_result
from wamrt.protocol import codec, ids
from wamrt.protocol.bus import FramePort, open_bus

PERIOD = 0.002


def _locked(n: int = 5, t0: float = 10.0) -> RequestSchedule:
    s = RequestSchedule()
    for k in range(n):
        s.request(t0 + k * PERIOD)
        s.torques()
    return s


def test_the_schedule_learns_the_period_and_keeps_the_guard_clear() -> None:
    s = _locked()
    last = 10.0 + 4 * PERIOD
    assert s.period == pytest.approx(PERIOD)
    assert s.next_at == pytest.approx(last + PERIOD)
    assert s.quiet(last + 0.5 * PERIOD)
    assert not s.quiet(s.next_at - 0.5 * GUARD_S)  # a step would still run when the request comes
    assert s.spinning(s.next_at - 0.5 * SPIN_S) and not s.spinning(s.next_at - 2 * SPIN_S)
    # a request that does not come stops holding work back
    assert s.quiet(s.next_at + 2 * MISS_S) and not s.spinning(s.next_at + 2 * MISS_S)
    assert s.quiet_from(s.next_at - 0.5 * GUARD_S) == pytest.approx(s.next_at + MISS_S)


def test_between_a_request_and_its_torque_frame_is_not_quiet() -> None:
    s = _locked()
    t = s.next_at
    s.request(t)
    assert not s.quiet(t + 0.1 * PERIOD)  # waiting for the cycle's torque frame
    assert s.quiet(t + 0.6 * PERIOD)  # at most half a period
    s.torques()
    assert s.quiet(t + 0.1 * PERIOD)


def test_the_schedule_follows_a_new_rate_and_ignores_one_odd_interval() -> None:
    s = _locked()
    t = s.next_at + 0.0007  # one late request
    s.request(t)
    assert s.period == pytest.approx(PERIOD, rel=0.01)
    for k in range(1, 5):  # the host switched to 1 kHz
        s.request(t + k * 0.001)
    assert s.period == pytest.approx(0.001)
    fresh = RequestSchedule()
    assert fresh.period is None and fresh.next_at == math.inf and fresh.quiet(0.0)


def test_the_truth_ring_carries_every_record_and_counts_what_a_slow_reader_lost() -> None:
    w = TruthRing(slots=256)
    r = TruthRing(name=w.name)
    try:
        tr = row_truth(np.arange(len(COLUMNS), dtype=float))
        for k in range(10):
            w.write(CYCLE if k % 2 else TICK, 100.0 + k, tr)
        rows, lost = r.read_new()
        assert lost == 0 and rows.shape == (10, len(COLUMNS))
        assert list(rows[:, 1]) == [100.0 + k for k in range(10)]
        back = row_truth(rows[3])
        assert back.q == tr.q and back.f_contact == tr.f_contact and back.penetration == tr.penetration
        assert r.read_new()[0].shape[0] == 0
        for k in range(300):
            w.write(CYCLE, 200.0 + k, tr)
        rows, lost = r.read_new()
        assert rows.shape[0] == 256 - MARGIN and lost == 300 - (256 - MARGIN)
        assert rows[-1, 1] == 499.0  # the newest are kept
        assert not r.stopped
        w.stop()
        assert r.stopped
    finally:
        r.close()
        w.close()


def test_udp_frames_carry_the_kernels_receive_time() -> None:
    """A frame waiting in the socket carries its arrival time, not its read time. Now and then (twice in
    four full-suite runs, never in 40 runs of this test alone) one frame's time was its read's instead:
    the port counts frames that came without the kernel's stamp (``unstamped``), and 2 of 3 must carry it."""
    from wamrt.ports import free_udp_port

    port = free_udp_port()
    a = FramePort(open_bus("udp_multicast", None, port, "host"))
    b = FramePort(open_bus("udp_multicast", None, port, "host"))
    frame = (0x5A3, b"\x12\x34\x56")  # not a frame any wamrt node sends: only ours can match
    try:
        assert b.enable_kernel_stamps()
        stamped = 0
        for _ in range(3):
            before = time.time()
            a.send(*frame)
            time.sleep(0.05)  # the frame waits in the socket: its stamp is its arrival, not this read
            got = None
            unstamped0 = b.unstamped
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end and (got is None or got[:2] != frame):
                got = b.recv(0.5)
            after = time.time()
            assert got is not None and got[:2] == frame
            assert before <= got[2] <= after
            if got[2] <= before + 0.03 < after:
                stamped += 1
            else:  # the read's time (counted by the port), or a send the VM stalled
                print(f"late stamp: {got[2] - before:.4f} s, unstamped {b.unstamped - unstamped0}")
        assert stamped >= 2, stamped
        assert a.sent_at > 0.0
    finally:
        a.close()
        b.close()


def test_slow_replies_are_attributed_to_what_overlapped_them() -> None:
    # five requests: in, read, out (s); latencies 50 us, then four of 500 us
    req = np.array(
        [
            [1.000, 1.00001, 1.00005],
            [1.002, 1.0024, 1.0025],  # during a physics step
            [1.004, 1.0044, 1.0045],  # during a collection
            [1.106, 1.1064, 1.1065],  # just after a stall of the machine
            [1.208, 1.2084, 1.2085],  # nothing recorded
        ]
    )
    iv = {
        "physics": np.array([[1.0019, 1.0023], [1.5, 1.6]]),
        "collection": np.array([[1.0041, 1.0042]]),
        "publication": np.zeros((0, 2)),
    }
    r = attribute(req, iv, stalls=np.array([[1.1050, 1.1052], [1.3, 1.31]]))
    assert r["replies"] == 5 and r["slow"] == 4
    assert r["slow_by_cause"] == {"machine": 1, "collection": 1, "physics": 1, "publication": 0, "other": 1}
    assert r["latency_us"]["p50"] == pytest.approx(500.0)
    assert r["latency_outside_stalls_us"]["max"] == pytest.approx(500.0)
    assert r["latency_us"]["max"] == pytest.approx(500.0)
    assert r["wake_us"]["p50"] == pytest.approx(400.0)
    none = attribute(req, iv, stalls=None)
    assert none["slow_by_cause"]["machine"] == 0 and none["slow_by_cause"]["other"] == 2


def test_the_daemons_held_and_late_cycles_are_split_by_the_machines_stalls() -> None:
    # state samples every 10 ms (t_cycle, s) with cumulative counters; 2 cycles held at 0.02-0.03 s, 1 late
    # at 0.05-0.06 s, 3 held at 0.08-0.09 s; one 1 ms stall of the machine at 0.0305 s
    counts = [(0, 0), (0, 0), (0, 0), (2, 0), (2, 0), (2, 0), (2, 1), (2, 1), (2, 1), (5, 1), (5, 1)]
    states = [
        {
            "mode": "active",
            "seq": k,
            "t_cycle": 10.0 + 0.01 * k,
            "loop": {"incomplete_cycles": h, "late_cycles": late, "overruns": late},
        }
        for k, (h, late) in enumerate(counts)
    ]
    r = daemon_figures(states, 500.0, [(10.0305, 10.0315)])
    assert r["daemon"] == {"incomplete_cycles": 5.0, "late_cycles": 1.0, "overruns": 1.0, "cycles": 50.0}
    assert r["held_plus_late_fraction"] == pytest.approx(6 / 50)
    split = r["daemon_irregular"]
    assert split["irregular_in_stalls"] == 2.0 and split["incomplete_in_stalls"] == 2.0
    assert split["irregular_other"] == 4.0 and split["incomplete_other"] == 3.0
    assert r["held_plus_late_outside_stalls_fraction"] == pytest.approx(4 / 50)
    # without a stall monitor: no split; without samples: no fraction to quote
    assert "daemon_irregular" not in daemon_figures(states, 500.0, None)
    assert math.isnan(daemon_figures(states[:1], 500.0, [])["held_plus_late_fraction"])
    req = np.array([[1.0, 1.00001, 1.00005]])
    text = format_result(
        {"duration_s": 0.1, "rate_hz": 500.0, "dashboard": False, **attribute(req, {}, None), **r}
    )
    assert "5 incomplete, 1 late: 12.000 %" in text
    assert "with none near: 4 (8.000 %, 3 incomplete)" in text


def test_a_group_get_p_gets_four_replies_before_any_puck_hears_one(lockstep: LockStep) -> None:
    lockstep.host.startup()
    arm = lockstep.arm
    lockstep.frames()
    events: list[tuple[str, int]] = []
    heard = arm.safety._position_heard

    class Sending:
        def __init__(self, port: FramePort) -> None:
            self.port = port

        def send(self, arb_id: int, data: bytes) -> bool:
            events.append(("sent", arb_id))
            return self.port.send(arb_id, data)

        def __getattr__(self, name: str) -> object:
            return getattr(self.port, name)

    def hearing(node: int, now: float) -> None:
        events.append(("heard", node))
        heard(node, now)

    arm.port = Sending(arm.port)  # type: ignore[assignment]
    arm.safety._position_heard = hearing  # type: ignore[method-assign]
    arm.handle_frame(ids.ID_GET_P_GROUP4, codec.GET_P_PAYLOAD)
    assert events == [("sent", ids.position_reply_id(n)) for n in ids.MOTOR_NODES] + [
        ("heard", n) for n in ids.MOTOR_NODES
    ]
    # the same replies as each puck's own answer to GET P
    replies = [f for f in lockstep.frames() if f[0] != ids.ID_GET_P_GROUP4]
    assert replies == [(ids.position_reply_id(m.node), m.position_reply()) for m in arm.motors]


def test_bus_pacing_latches_the_encoders_and_holds_the_replies_as_a_can_bus_would(
    lockstep: LockStep, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Live pacing (``[emulator] bus_timing``): the replies leave no earlier than the 375 us a 1 Mbit/s bus
    takes for the request and four replies, and carry the encoders 75 us after the request; lock-step
    pacing never waits."""
    from sim_backend.pucks.emulated_arm import LIVE_PACING, LOCKSTEP_PACING
    from wamrt.protocol import bus_timing

    lockstep.host.startup()
    arm = lockstep.arm
    lockstep.frames()
    arm.plant.qd[3] = 10.0  # J4 turning at 10 rad/s: the latch instant shows in the counts
    counts_now = arm.motors[3].position_reply()
    arm.pacing = LIVE_PACING
    sent: list[float] = []

    class Stamping:
        def __init__(self, port: FramePort) -> None:
            self.port = port

        def send(self, arb_id: int, data: bytes) -> bool:
            sent.append(time.monotonic())
            return self.port.send(arb_id, data)

        def __getattr__(self, name: str) -> object:
            return getattr(self.port, name)

    arm.port = Stamping(arm.port)  # type: ignore[assignment]
    for _ in range(5):
        sent.clear()
        t_in = time.monotonic()
        arm._serve((ids.ID_GET_P_GROUP4, codec.GET_P_PAYLOAD, time.time()), t_in, None)
        assert len(sent) == 4 and min(sent) >= t_in + bus_timing.REPLIES_S
    replies = [f for f in lockstep.frames() if f[0] == ids.position_reply_id(4)]
    # 75 us at 10 rad/s through J4's 18:1 is 13.5e-3 motor rad, 8.8 counts: the latched reading is ahead
    assert replies and replies[-1][1] != counts_now
    # With the kernel's arrival stamps the bus's time counts from the frame's arrival, not its read: a
    # request read 200 us after it arrived is due 175 us after the read. The due time is what the wait is
    # given (a stall of this machine may still send it later, never earlier).
    from sim_backend.pucks import emulated_arm

    waits: list[float] = []
    real_wait = emulated_arm._wait_until

    def recording_wait(t: float) -> None:
        waits.append(t)
        real_wait(t)

    monkeypatch.setattr(emulated_arm, "_wait_until", recording_wait)
    arm.kernel_arrivals = True
    for _ in range(5):
        sent.clear()
        t_read = time.monotonic()
        stamp = t_read - 200e-6 + arm._wall_minus_mono  # the kernel's wall-clock stamp, 200 us before
        arrival = arm.arrival(stamp, t_read)
        assert arrival == pytest.approx(t_read - 200e-6, abs=1e-6)  # a double holds the wall clock to 0.2 us
        arm._serve((ids.ID_GET_P_GROUP4, codec.GET_P_PAYLOAD, stamp), t_read, None, arrival)
        assert len(sent) == 4 and min(sent) >= arrival + bus_timing.REPLIES_S
        assert waits[-1] == pytest.approx(arrival + bus_timing.REPLIES_S, abs=1e-9)
    # a stamp from the future or from a stepped wall clock is not an arrival: the read's time stands in
    t_read = time.monotonic()
    assert arm.arrival(time.time() + 1.0, t_read) == t_read
    assert arm.arrival(time.time() - 10.0, t_read) == t_read
    arm.kernel_arrivals = False
    assert arm.arrival(time.time() - 200e-6, t_read) == t_read
    arm.port = arm.port.port  # type: ignore[attr-defined]
    arm.pacing = LOCKSTEP_PACING
    t0 = time.monotonic()
    arm.handle_frame(ids.ID_GET_P_GROUP4, codec.GET_P_PAYLOAD)
    assert time.monotonic() - t0 < bus_timing.REPLIES_S  # lock-step: no wall-clock wait


def test_a_missed_request_is_waited_for_asleep_not_polled(lockstep: LockStep) -> None:
    """Once the host's period is learned, a request that does not come must not keep the answering thread
    polling (at its real-time priority it would take the CPU a late host needs)."""
    import can

    arm = lockstep.arm
    stop = threading.Event()
    cpu: list[float] = []

    def serve() -> None:
        t0 = time.thread_time()
        arm.run_forever(stop, None, 0.001)
        cpu.append(time.thread_time() - t0)

    th = threading.Thread(target=serve)
    th.start()
    try:
        for _ in range(8):  # a 500 Hz host, then silence
            lockstep.sniffer.send(
                can.Message(
                    arbitration_id=ids.ID_GET_P_GROUP4, data=codec.GET_P_PAYLOAD, is_extended_id=False
                )
            )
            time.sleep(PERIOD)
        assert arm.schedule.period is not None
        time.sleep(0.5)
    finally:
        stop.set()
        th.join(5.0)
    assert cpu and cpu[0] < 0.25, f"the answering thread used {cpu[0]:.2f} s of CPU in ~0.52 s"


def test_the_stored_reply_bench_reader_refuses_a_missing_folder(tmp_path, capsys) -> None:
    from wamrt.bench.replies import main

    assert main([str(tmp_path / "nowhere")]) == 2
    assert "usage: python -m wamrt.bench.replies DIR" in capsys.readouterr().err
    assert main([str(tmp_path)]) == 0 and capsys.readouterr().out == ""  # an empty folder: no sets


def test_a_faulted_run_keeps_what_each_log_said_about_the_fault() -> None:
    logs = {
        "emulator": "INFO start\nINFO safety puck fault: velocity: elbow 1.02 m/s, torques 0.2 ms ago\n",
        "daemon": "\n".join(f"WARNING fault {i}" for i in range(5)) + "\nINFO cycle\n",
    }
    lines = fault_lines(logs, keep=3)
    assert lines == [
        "emulator: INFO safety puck fault: velocity: elbow 1.02 m/s, torques 0.2 ms ago",
        "daemon: WARNING fault 2",
        "daemon: WARNING fault 3",
        "daemon: WARNING fault 4",
    ]
    assert fault_lines({"emulator": "INFO nothing happened\n"}) == []
