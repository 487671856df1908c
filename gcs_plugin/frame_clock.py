"""How late a frame is, from the sender's own clock: pure logic, no I/O.

A frame's arrival time says nothing about when it was taken: after a stall the network or a decoder can
hand over a buffered frame a second late, and judged by arrival it looks fresh. Where the stream carries
a sender time (the JPEG/UDP header's capture time; for RTP/H.264 the presentation time FFmpeg recovers
from the RTP timestamps), ``arrival - sender_time`` is the transit time plus the offset between the two
clocks. The offset is unknown (a drone's clock is not ours) but constant, so the smallest value over a
recent window is the offset plus the fastest transit, and what a frame shows beyond it is its extra delay.
"""

from __future__ import annotations

import math
from collections import deque

RESTART_JUMP_S = 2.0
"""A sender time that goes back by more than this is a restarted stream: forget the window."""


class TransportDelay:
    """Per frame: the delay beyond the fastest frame of the last ``window_s`` seconds (>= 0)."""

    def __init__(self, window_s: float = 30.0) -> None:
        self.window_s = window_s
        self._offsets: deque[tuple[float, float]] = deque()
        self._last_sender: float | None = None

    def reset(self) -> None:
        """A new stream (a reconnect): the old offsets do not apply."""
        self._offsets.clear()
        self._last_sender = None

    def update(self, sender_time: float | None, arrival_time: float) -> float:
        """The extra delay of a frame sent at ``sender_time`` (any clock) that arrived at ``arrival_time``."""
        if sender_time is None or not math.isfinite(sender_time):
            return 0.0
        if self._last_sender is not None and sender_time < self._last_sender - RESTART_JUMP_S:
            self.reset()
        self._last_sender = sender_time
        offset = arrival_time - sender_time
        q = self._offsets
        while q and q[0][0] < arrival_time - self.window_s:
            q.popleft()
        while q and q[-1][1] >= offset:  # a monotonic deque: its head is the window's minimum
            q.pop()
        q.append((arrival_time, offset))
        return max(0.0, offset - q[0][1])
