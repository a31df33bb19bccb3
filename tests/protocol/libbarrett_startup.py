"""libbarrett's start-up of a 4-DOF WAM, frame by frame, as its source reads (BarrettTechnology/libbarrett
@109faf6), written down here by hand, independent of wamrt's code, for the trace tests to compare with.

The situation: pucks 1-4 powered up in their boot firmware (STAT 0), the safety puck (10) in its main
firmware (VERS >= 61), idle, the WAM not zeroed (ZERO 0), nothing else on the bus; a program built on
``standard_main_function.h`` (``ProductManager pm; pm.waitForWam(); pm.wakeAllPucks(); pm.getWam4()``),
the libbarrett examples' way. Only the frames the host sends are listed; every GET is answered by the
addressed puck to group 6 (the enumeration's only by the nodes present), GET P to group 4 by the four
pucks to group 3.

1. ``ProductManager::enumerate`` (src/products/product_manager.cpp): for id 1..31 ``Puck::tryGetProperty``
   of STAT (GET, then ``btsleepRT(0.001)``, then a non-blocking read, include/.../puck-inl.h). For each
   responder ``new Puck`` (src/products/puck.cpp): ``updateRole`` GET ROLE, ``updateStatus`` GET VERS and
   GET STAT, blocking, before the next id. Property ids are the PT_Unknown list's (property_list.cpp):
   VERS 0, ROLE 1, STAT 5.
2. ``waitForWam``: ``getSafetyModule`` constructs ``SafetyModule`` (src/products/safety_module.cpp), whose
   ``setDefaultSafetyLimits`` does ``Puck::resetProperty`` of VL1, VL2, TL1, TL2: ``setProperty(DEF, id)``
   then ``setProperty(LOAD, id, blocking=true)``, the blocking SET followed by GET STAT. Safety ids
   (PL_Safety[8], VERS >= 61): DEF 32, LOAD 31, VL1 45, VL2 46, TL1 47, TL2 48. Then ``waitForMode(IDLE)``:
   GET MODE (8), polled every 0.25 s until idle; then ``wamIsZeroed`` for the prompt: GET ZERO (42).
3. ``wakeAllPucks`` -> ``Puck::wake`` (puck.cpp): per puck in the Monitor ``setProperty(STAT, 2)`` then
   ``btsleepRT(TURN_OFF_TIME = 0.01)``; then ``btsleepRT(WAKE_UP_TIME = 1.0)``; then per puck
   ``tryGetProperty(STAT, 0.05)`` and ``updateStatus``: GET STAT, GET VERS, GET STAT.
4. ``getWam4`` -> ``LowLevelWam`` (include/.../low_level_wam-inl.h): ``MultiPuckProduct`` runs
   ``MotorPuck::setPuck`` per puck (motor_puck.cpp): GET CTS (68), GET IPNM (86); ``group.setProperty(MODE,
   IDLE)`` to group 4 (0x404); ``wamIsZeroed``: GET ZERO; not zeroed and no "zeroangle" in the stock
   wam4 configuration: ``definePosition(home)``: ``ignoreNextVelocityFault`` SET IFAULT (55) = 5, SET P
   (48) = floor(j2pp home) on pucks 1-4 (home (0, -2, 0, 3.13), CTS 4096: 0, -36833, 36832, -36728),
   ``setWamZeroed`` SET ZERO = 1; then ``ignoreNextVelocityFault`` again; ``update()``: GET P to group 4.
   None of these SETs is blocking. Then the loop starts and ``waitForMode(ACTIVE, true, 0.05)`` reads
   MODE at once (and every 50 ms).

Every SET is ``Puck::setProperty``: DLC 6, ``[0x80 | id, 0, value little-endian 32-bit]``.
"""

from __future__ import annotations

Frame = tuple[int, str]
"""(arbitration id, payload as upper-case hex)."""

ARM = (1, 2, 3, 4, 10)
"""The nodes that answer the enumeration."""


def _enumeration() -> list[Frame]:
    out: list[Frame] = []
    for n in range(1, 32):
        out.append((n, "05"))  # GET STAT
        if n in ARM:
            out += [(n, "01"), (n, "00"), (n, "05")]  # GET ROLE, GET VERS, GET STAT
    return out


LIBBARRETT_STARTUP: list[Frame] = [
    *_enumeration(),
    # SafetyModule::setDefaultSafetyLimits: SET DEF = id, SET LOAD = id, GET STAT; VL1, VL2, TL1, TL2
    (0x00A, "A0002D000000"),
    (0x00A, "9F002D000000"),
    (0x00A, "05"),
    (0x00A, "A0002E000000"),
    (0x00A, "9F002E000000"),
    (0x00A, "05"),
    (0x00A, "A0002F000000"),
    (0x00A, "9F002F000000"),
    (0x00A, "05"),
    (0x00A, "A00030000000"),
    (0x00A, "9F0030000000"),
    (0x00A, "05"),
    (0x00A, "08"),  # waitForMode(IDLE): GET MODE
    (0x00A, "2A"),  # wamIsZeroed (the prompt): GET ZERO
    # Puck::wake: SET STAT = 2, 10 ms apart, then 1 s
    (0x001, "850002000000"),
    (0x002, "850002000000"),
    (0x003, "850002000000"),
    (0x004, "850002000000"),
    # per puck: GET STAT (tryGetProperty, 50 ms), updateStatus: GET VERS, GET STAT
    (0x001, "05"),
    (0x001, "00"),
    (0x001, "05"),
    (0x002, "05"),
    (0x002, "00"),
    (0x002, "05"),
    (0x003, "05"),
    (0x003, "00"),
    (0x003, "05"),
    (0x004, "05"),
    (0x004, "00"),
    (0x004, "05"),
    # MotorPuck::setPuck: GET CTS, GET IPNM per puck
    (0x001, "44"),
    (0x001, "56"),
    (0x002, "44"),
    (0x002, "56"),
    (0x003, "44"),
    (0x003, "56"),
    (0x004, "44"),
    (0x004, "56"),
    (0x404, "880000000000"),  # SET MODE = 0 (idle) to group 4
    (0x00A, "2A"),  # wamIsZeroed: GET ZERO
    # definePosition(home)
    (0x00A, "B70005000000"),  # SET IFAULT = 5
    (0x001, "B00000000000"),  # SET P = 0
    (0x002, "B0001F70FFFF"),  # SET P = -36833
    (0x003, "B000E08F0000"),  # SET P = 36832
    (0x004, "B0008870FFFF"),  # SET P = -36728
    (0x00A, "AA0001000000"),  # SET ZERO = 1
    (0x00A, "B70005000000"),  # ignoreNextVelocityFault: SET IFAULT = 5
    (0x404, "30"),  # update(): GET P to group 4
    (0x00A, "08"),  # waitForMode(ACTIVE): GET MODE
]
"""The host's frames of the start-up, in order."""

ENUMERATION_WAIT_S = 0.001
"""After each enumeration GET STAT (tryGetProperty's default timeout, slept before reading)."""
WAKE_SPACING_S = 0.01
"""After each wake-up SET STAT = 2 (Puck::TURN_OFF_TIME)."""
WAKE_UP_S = 1.0
"""After the last one (Puck::WAKE_UP_TIME)."""
WAKE_CHECK_S = 0.05
"""Each post-wake GET STAT sleeps this long before reading."""
MINIMUM_DURATION_S = 31 * ENUMERATION_WAIT_S + 4 * WAKE_SPACING_S + WAKE_UP_S + 4 * WAKE_CHECK_S
"""libbarrett's start-up cannot be shorter than its sleeps: 1.271 s."""

WAKE_SET = "850002000000"


def host_frames(frames: list[tuple[int, bytes, float]]) -> list[tuple[int, str, float]]:
    """The host's (node 0's) frames of a trace as (id, hex, time)."""
    return [(a, d.hex().upper(), t) for a, d, t in frames if (a >> 5) & 0x1F == 0]


def startup_part(frames: list[tuple[int, str, float]]) -> list[tuple[int, str, float]]:
    """The start-up's frames of a host trace: up to the first GET MODE after the first GET P to group 4."""
    i_getp = next(i for i, (a, d, _) in enumerate(frames) if (a, d) == (0x404, "30"))
    i_mode = next(i for i in range(i_getp, len(frames)) if frames[i][:2] == (0x00A, "08"))
    return frames[: i_mode + 1]


def differences(got: list[tuple[int, str, float]], expected: list[Frame] = LIBBARRETT_STARTUP) -> list[str]:
    """Frame-by-frame differences between a host start-up and libbarrett's (empty: none)."""
    out = []
    for i in range(max(len(got), len(expected))):
        g = f"{got[i][0]:03X}#{got[i][1]}" if i < len(got) else "(none)"
        e = f"{expected[i][0]:03X}#{expected[i][1]}" if i < len(expected) else "(none)"
        if g != e:
            out.append(f"frame {i}: host {g}, libbarrett {e}")
    return out


def timing_shortfalls(got: list[tuple[int, str, float]], slack_s: float = 0.0) -> list[str]:
    """Where the host waited less than libbarrett does before its next frame (empty: never).

    The waits checked are the ones that give the pucks time: after each id's first GET STAT of the
    enumeration (1 ms, answered or not), after each wake-up SET (10 ms) and, after the last one, the 1 s
    wake-up. ``slack_s``: clock resolution allowed."""
    out = []
    asked: set[int] = set()
    for i in range(len(got) - 1):
        a, d, t = got[i]
        gap = got[i + 1][2] - t
        need = 0.0
        if d == "05" and a < 32 and a not in asked and len(asked) < 31:
            asked.add(a)
            need = ENUMERATION_WAIT_S
        if d == WAKE_SET:
            need = WAKE_SPACING_S + (WAKE_UP_S if got[i + 1][1] != WAKE_SET else 0.0)
        if gap + slack_s < need:
            wait = f"next after {gap * 1e3:.3f} ms, libbarrett waits {need * 1e3:.0f} ms"
            out.append(f"frame {i} ({a:03X}#{d}): {wait}")
    return out


def late_enumeration_answers(frames: list[tuple[int, bytes, float]], wait_s: float) -> list[int]:
    """The nodes whose answer to the enumeration's GET STAT reached the host more than ``wait_s`` after the
    request, in a whole trace (sent and received frames, (id, data, time)): the host has moved on to the
    next id by then, so its frames come in another order than libbarrett's (which would miss the node)."""
    late = []
    asked: set[int] = set()
    for i, (a, d, t) in enumerate(frames):
        if not (a < 32 and d == b"\x05") or a in asked:
            continue
        asked.add(a)
        reply_id = (1 << 10) | (a << 5) | 6  # to group 6 (wamrt.protocol.ids.property_reply_id)
        t_reply = next((t2 for a2, _, t2 in frames[i + 1 :] if a2 == reply_id), None)
        if t_reply is not None and t_reply - t > wait_s:
            late.append(a)
        if len(asked) == 31:
            break
    return late
