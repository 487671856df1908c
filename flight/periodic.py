"""A fixed-rate loop for the plugin's and the SITL's worker threads.

Each tick runs ``fn``; the schedule keeps the rate without bursting: a tick that comes more than one
period late restarts the schedule instead of running the missed ticks back to back (a watchdog or a
camera must not catch up in a burst after a stall). Exceptions from ``fn`` go to ``on_error`` and the
loop goes on: a worker thread of a flying vehicle never dies of one bad tick.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable


def run_periodic(
    fn: Callable[[], object],
    period_s: float,
    stop: threading.Event,
    on_error: Callable[[Exception], None] | None = None,
    paused: threading.Event | None = None,
) -> None:
    """Call ``fn`` every ``period_s`` seconds until ``stop`` is set (``paused`` set: ticks stall)."""
    next_t = time.monotonic()
    while not stop.is_set():
        while paused is not None and paused.is_set() and not stop.is_set():
            time.sleep(0.01)
        try:
            fn()
        except Exception as err:
            if on_error is not None:
                on_error(err)
        next_t += period_s
        delay = next_t - time.monotonic()
        if delay < -period_s:
            next_t = time.monotonic()
        elif delay > 0:
            stop.wait(delay)
