"""The one-line live status of ``uav-oa fly`` and ``uav-oa demo`` on stderr.

An operator watching a flight wants the state, whether perception keeps up, how stale decisions are,
what the controller just did and how much battery is left, without a scrolling log. On a terminal the
line is redrawn in place (``\\r``, at most ~4 times a second); into a file or a pipe a plain line is
written every 5 s instead, so a log stays readable. :func:`format_status` and :class:`FpsMeter` are
pure; :class:`StatusPrinter` does the writing and :class:`StatusLogHandler` keeps log records from
tearing the line apart.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TextIO

TTY_INTERVAL_S = 0.25
"""Redraw period on a terminal (~4 Hz)."""
PLAIN_INTERVAL_S = 5.0
"""Line period when stderr is not a terminal."""


@dataclass(frozen=True)
class StatusFields:
    """What the status line shows; None where it is not known yet."""

    state: str
    """Flight state: connecting, waiting, arming, taking off, avoiding, hover, landing, landed, ..."""
    elapsed_s: float = 0.0
    """Seconds since the flight command started."""
    fps: float | None = None
    """Perception results per second (frames through depth)."""
    latency_ms: float | None = None
    """Frame receive -> command of the newest decision."""
    action: str | None = None
    """The newest action (STRAIGHT, LEFT, RIGHT)."""
    battery_pct: float | None = None
    """Battery remaining, 0-100."""
    steps: int = 0
    """Decisions made."""


def _num(value: float | None, fmt: str, unit: str) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:{fmt}}{unit}"


def format_status(f: StatusFields) -> str:
    """The status line, e.g. ``avoiding  t 12.3 s | perception 29.8 fps | latency 41 ms | ...``."""
    return (
        f"{f.state:<10} t {f.elapsed_s:5.1f} s"
        f" | perception {_num(f.fps, '4.1f', ' fps')}"
        f" | latency {_num(f.latency_ms, '3.0f', ' ms')}"
        f" | action {f.action or '-'}"
        f" | battery {_num(f.battery_pct, '3.0f', ' %')}"
        f" | steps {f.steps}"
    )


class FpsMeter:
    """Rate of a growing counter over the last ``window_s`` seconds (pure: the caller gives the time)."""

    def __init__(self, window_s: float = 1.0) -> None:
        if not window_s > 0:
            raise ValueError(f"FpsMeter window must be > 0 s, got {window_s}")
        self.window_s = window_s
        self._samples: deque[tuple[float, int]] = deque()

    def update(self, count: int, now: float) -> float | None:
        """Add a sample; the rate (per second) or None until two samples span some time."""
        self._samples.append((now, count))
        while len(self._samples) > 2 and now - self._samples[1][0] >= self.window_s:
            self._samples.popleft()
        t0, c0 = self._samples[0]
        if now - t0 <= 0:
            return None
        return (count - c0) / (now - t0)


class StatusPrinter:
    """Writes the status line to ``stream``: in place on a terminal, a plain line every 5 s otherwise.

    Thread-safe (the flight loop updates it while other threads log).
    """

    def __init__(self, stream: TextIO, tty: bool | None = None, tty_interval_s: float = TTY_INTERVAL_S,
                 plain_interval_s: float = PLAIN_INTERVAL_S) -> None:
        self.stream = stream
        self.tty = bool(stream.isatty()) if tty is None else tty
        self.interval_s = tty_interval_s if self.tty else plain_interval_s
        self._lock = threading.RLock()
        self._last_write: float | None = None
        self._shown = ""
        self._latest: StatusFields | None = None
        self._pending = False
        self._last_state: str | None = None
        self.lines = 0
        """Lines (or redraws) written."""

    def update(self, fields: StatusFields, now: float | None = None) -> bool:
        """Show ``fields`` if the period has passed (on a terminal also when the state changes); True
        when something was written."""
        t = time.monotonic() if now is None else now
        with self._lock:
            self._latest = fields
            state_changed = self.tty and (self._last_state is not None and fields.state != self._last_state)
            self._last_state = fields.state
            if not state_changed and self._last_write is not None and t - self._last_write < self.interval_s:
                self._pending = True
                return False
            self._last_write = t
            self._write(format_status(fields))
            self._pending = False
            return True

    def _write(self, text: str) -> None:
        with contextlib.suppress(OSError, ValueError):  # a closed terminal must not stop the flight
            if self.tty:
                self.stream.write("\r" + text + "\x1b[K")
                self._shown = text
            else:
                self.stream.write(text + "\n")
            self.stream.flush()
            self.lines += 1

    @contextlib.contextmanager
    def aside(self) -> Iterator[None]:
        """Erase the line on a terminal for the duration (a log record is printed), then redraw it."""
        with self._lock:
            shown = self._shown if self.tty else ""
            if shown:
                self._raw("\r\x1b[K")
            try:
                yield
            finally:
                if shown:
                    self._write(shown)

    def _raw(self, text: str) -> None:
        with contextlib.suppress(OSError, ValueError):  # a closed terminal must not stop the flight
            self.stream.write(text)
            self.stream.flush()

    def finish(self) -> None:
        """Show the newest state if the throttle held it back, and end the line on a terminal."""
        with self._lock:
            if self._pending and self._latest is not None:
                self._write(format_status(self._latest))
                self._pending = False
            if self.tty and self._shown:
                self._raw("\n")
                self._shown = ""


class StatusLogHandler(logging.StreamHandler[TextIO]):
    """A stream handler that lifts the status line out of the way of each record and puts it back."""

    def __init__(self, stream: TextIO, printer: StatusPrinter) -> None:
        super().__init__(stream)
        self.printer = printer

    def emit(self, record: logging.LogRecord) -> None:
        with self.printer.aside():
            super().emit(record)
