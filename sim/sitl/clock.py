"""Clocks of the SITL vehicle: the simulated clock it runs on, and a fake clock for tests.

The vehicle keeps **one** time base, the simulated time of the world (seconds since the vehicle
started).  Everything the vehicle decides runs on it: the physics steps, the offboard-stream rule
and the offboard-loss timeout (``COM_OF_LOSS_T``), the hold-then-land failsafe delay, the landing
detector, the auto-disarm timers (``COM_DISARM_LAND``, ``COM_DISARM_PRFLT``), the data-link-loss
timeout (``COM_DL_LOSS_T``) and the ``time_boot_ms`` / ``time_usec`` fields it sends.
:class:`SimClock` paces that simulated time against the wall clock: with ``speedup = K`` one wall
second is ``K`` simulated seconds, so the world *and* every one of those timers run ``K`` times faster.

What does **not** speed up (it stays on the wall clock):

* the telemetry streams (HEARTBEAT 1 Hz, ATTITUDE 50 Hz, ...): they are paced on the wall clock, so a
  client sees the same message rates whatever the speedup (a ``SET_MESSAGE_INTERVAL`` is wall time too);
* forgetting a silent peer address (10 s);
* everything inside MAVSDK, which knows nothing of our clock: its connection timeout (no
  HEARTBEAT for about 3 s), its command retries and timeout (resent every 0.5 s, fails after about
  2 s without COMMAND_ACK), its parameter timeouts, ``first_autopilot(timeout_s=...)``, its
  HOME_POSITION re-requests, and above all its offboard setpoint stream (the last setpoint
  re-sent at 20 Hz *wall*).  At speedup ``K`` the vehicle therefore sees MAVSDK's stream at
  ``20 / K`` Hz of simulated time: the offboard rule (> 2 Hz, no gap over 0.5 s) needs ``K < 10``,
  and with the jitter of a loaded machine ``K <= 4`` is the safe range for offboard flying
  (``COM_OF_LOSS_T = 1 s`` simulated is only ``1 / K`` s of wall time).  MAVSDK's 1 Hz HEARTBEAT
  also looks ``K`` times slower to ``COM_DL_LOSS_T``.

If the machine cannot keep up (the world lags the pace by more than ``max_lag_s``), the clock
*slips*: simulated time falls behind the ideal ``K x wall`` instead of the physics bursting to
catch up; :attr:`SimClock.slipped_s` counts it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Protocol

__all__ = ["Clock", "FakeClock", "SimClock"]


class Clock(Protocol):
    """Anything that tells the simulated time (seconds)."""

    def now(self) -> float:
        """Simulated seconds since the clock started."""
        ...


class SimClock:
    """Simulated time = ``speedup x`` wall time since :meth:`start`, minus any slip.

    ``wall`` is the wall-clock source (``time.monotonic`` by default; tests pass a fake).
    """

    def __init__(self, speedup: float = 1.0, wall: Callable[[], float] = time.monotonic) -> None:
        if not (isinstance(speedup, int | float) and math.isfinite(speedup) and 0.01 <= speedup <= 1000.0):
            raise ValueError(f"speedup must be in [0.01, 1000], got {speedup!r}")
        self.speedup = float(speedup)
        self._wall = wall
        self._t0 = wall()
        self.slipped_s = 0.0
        """Simulated seconds lost because the machine could not keep the pace."""

    def start(self) -> None:
        """Restart at simulated time 0 now."""
        self._t0 = self._wall()
        self.slipped_s = 0.0

    def now(self) -> float:
        """Simulated seconds since :meth:`start`."""
        return (self._wall() - self._t0) * self.speedup - self.slipped_s

    def wall_time_of(self, sim_time_s: float) -> float:
        """The wall-clock instant (same base as ``wall``) at which simulated time reaches ``sim_time_s``."""
        return self._t0 + (sim_time_s + self.slipped_s) / self.speedup

    def slip_to(self, sim_time_s: float) -> None:
        """Let the simulated time fall back to ``sim_time_s`` (no-op if it is not ahead of it)."""
        ahead = self.now() - sim_time_s
        if ahead > 0.0:
            self.slipped_s += ahead


class FakeClock:
    """A clock that moves only when told (unit tests of the pure logic)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)

    def now(self) -> float:
        """The current fake time."""
        return self._t

    def advance(self, dt_s: float) -> float:
        """Move forward by ``dt_s`` (>= 0) and return the new time."""
        if not dt_s >= 0.0:
            raise ValueError(f"FakeClock cannot go backwards ({dt_s!r})")
        self._t += dt_s
        return self._t

    def set(self, t_s: float) -> None:
        """Jump to ``t_s`` (not before the current time)."""
        if t_s < self._t:
            raise ValueError(f"FakeClock cannot go backwards ({t_s!r} < {self._t!r})")
        self._t = float(t_s)
