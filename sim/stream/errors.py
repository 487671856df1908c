"""Errors raised by :mod:`sim.stream`."""

from __future__ import annotations

from sim.errors import SimError


class StreamError(SimError, RuntimeError):
    """A camera stream cannot be started or has failed (ffmpeg missing or exited, bad frame, bad URL)."""
