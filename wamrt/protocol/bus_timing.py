"""The time a real WAM's CAN bus takes for one control cycle's frames, at 1 Mbit/s.

A cycle is a GET P to group 4 (1 data byte), four position replies in arbitration order (3 bytes each) and
one packed torque frame to group 1 (8 bytes): about 75 + 4 x 75 + 125 = 500 us on the wire (the WAM user
manual's budget), against microseconds on ``udp_multicast`` or ``virtual`` and none in a lock-step run. A
puck latches its encoder when the request has arrived, one request-frame after the host sent it.

The emulator applies these (``[emulator] bus_timing``): live, it holds the four replies until the last would
have left the wire and applies a torque one torque-frame after it arrived; lock-step, where the host's
computation takes no time, the reading is the encoders at the latch instant and the torque acts
:data:`CYCLE_S` after the cycle began. So a lock-step run predicts a live one and both predict a real bus.
"""

from __future__ import annotations

GET_P_S = 75e-6
"""The position request on the wire, s (the puck latches its encoder when it has arrived)."""
REPLY_S = 75e-6
"""One 3-byte position reply on the wire, s."""
TORQUE_S = 125e-6
"""The 8-byte packed torque frame on the wire, s."""
LATCH_S = GET_P_S
"""Request sent -> encoders latched, s."""
REPLIES_S = GET_P_S + 4 * REPLY_S
"""Request sent -> the fourth reply received, s."""
CYCLE_S = REPLIES_S + TORQUE_S
"""Request sent -> the torque applied, when the host computes in no time (lock-step), s."""
