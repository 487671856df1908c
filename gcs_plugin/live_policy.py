"""What the live stream leaves out, so that watching a flight never costs a decision.

Two pure parts, each with its own test:

* :class:`RateCap`: images at most ``hz`` per second (a 30 fps camera at 10 Hz: every third frame), on
  a fixed schedule, so the average is the cap even with jittery frame times and a stall does not
  release a burst afterwards.
* :class:`DropQueue`: the hand-over from the flight's threads to the live server's thread. ``put`` never
  blocks and never waits for the consumer: a full queue drops its **oldest** item (the newest data is
  what a live view wants), counted per key. Only the lock around a deque append is shared with the
  consumer.
"""

from __future__ import annotations

import collections
import math
import threading
from collections.abc import Hashable
from typing import Generic, NamedTuple, TypeVar

T = TypeVar("T")


class RateCap:
    """Lets through at most ``hz`` events per second (``allow`` says yes or no; it is not thread-safe)."""

    def __init__(self, hz: float) -> None:
        if not (math.isfinite(hz) and hz > 0):
            raise ValueError(f"the rate cap must be a number of Hz > 0, got {hz!r}")
        self.period_s = 1.0 / hz
        self._next: float | None = None

    def allow(self, now: float) -> bool:
        """True when an event at ``now`` (seconds, monotonic) fits under the cap; it then counts."""
        if self._next is not None and now < self._next - 1e-6:  # a microsecond of slack for rounding
            return False
        if self._next is None or now - self._next >= self.period_s:  # the first, or after a gap: restart
            self._next = now + self.period_s
        else:
            self._next += self.period_s
        return True


class QueueStats(NamedTuple):
    """What a :class:`DropQueue` did so far."""

    accepted: int
    """Items put (including those dropped later)."""
    dropped: dict[str, int]
    """Items evicted unread, per key."""
    high_water: int
    """Most items waiting at once."""


class DropQueue(Generic[T]):
    """A bounded FIFO of ``(key, item)`` whose ``put`` evicts the oldest item when full (thread-safe)."""

    def __init__(self, max_items: int) -> None:
        if max_items < 1:
            raise ValueError(f"the live queue must hold at least 1 item, got {max_items}")
        self.max_items = max_items
        self._items: collections.deque[tuple[Hashable, T]] = collections.deque()
        self._cond = threading.Condition()
        self._accepted = 0
        self._dropped: dict[str, int] = {}
        self._high_water = 0
        self._closed = False

    def put(self, key: Hashable, item: T) -> bool:
        """Queue ``item``; False (and nothing queued) once closed. Never blocks on the consumer."""
        with self._cond:
            if self._closed:
                return False
            if len(self._items) >= self.max_items:
                old_key, _ = self._items.popleft()
                self._dropped[str(old_key)] = self._dropped.get(str(old_key), 0) + 1
            self._items.append((key, item))
            self._accepted += 1
            self._high_water = max(self._high_water, len(self._items))
            self._cond.notify()
        return True

    def get(self, timeout_s: float) -> tuple[Hashable, T] | None:
        """The oldest item, waiting up to ``timeout_s``; None on time-out or once closed and empty."""
        with self._cond:
            if not self._items and not self._closed:
                self._cond.wait(timeout_s)
            if not self._items:
                return None
            return self._items.popleft()

    def close(self) -> None:
        """No more items are accepted; the consumer still gets what is queued, then None."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)

    @property
    def stats(self) -> QueueStats:
        with self._cond:
            return QueueStats(self._accepted, dict(self._dropped), self._high_water)
