"""What a flight tells its listeners, so that none of them can stop it: the phase and the live status
fields for ``FlightHooks.on_progress``, and one decision listener fanned out to several.

Apart from :mod:`gcs_plugin.fly` because it is bookkeeping, not flying: a failing listener is logged and
the flight (and its landing) goes on.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from flight.phases import FlightPhases, IllegalPhaseChangeError, Phase
from flight.safety import Decision
from gcs_plugin.link import VehicleLink
from gcs_plugin.pipeline import DecisionRecord
from gcs_plugin.status_line import FpsMeter, StatusFields

if TYPE_CHECKING:  # types only: gcs_plugin.fly imports this module
    from gcs_plugin.fly import FlightRun

log = logging.getLogger(__name__)

_GATE_STATES = {Decision.FLY: "avoiding", Decision.HOVER: "hover", Decision.LAND: "landing", Decision.RTL: "rtl"}


class LiveFeed:
    """Builds :class:`StatusFields` for ``FlightHooks.on_progress``; a failing hook is logged once."""

    def __init__(self, hook: Callable[[StatusFields], None] | None) -> None:
        self.hook = hook
        self.t0 = time.monotonic()
        self.phases = FlightPhases(Phase.VIDEO, self.t0)
        self.link: VehicleLink | None = None
        self.run: FlightRun | None = None
        self._fps = FpsMeter(window_s=1.0)
        self._failed = False

    def go(self, phase: Phase) -> None:
        """The flight moves to ``phase`` (checked against :data:`flight.phases.NEXT`). A move the table refuses
        is a bug here, logged: bookkeeping never stands between the vehicle and its landing."""
        try:
            self.phases.go(phase, time.monotonic())
        except IllegalPhaseChangeError as err:
            log.error("%s", err)
        self.push()

    def end(self, *, pilot: bool, disarmed: bool) -> None:
        """The flight's way out from the phase it stopped in (:meth:`FlightPhases.end`)."""
        try:
            self.phases.end(pilot=pilot, disarmed=disarmed, now=time.monotonic())
        except IllegalPhaseChangeError as err:
            log.error("%s", err)
        self.push()

    def push(self) -> None:
        if self.hook is None:
            return
        try:
            self.hook(self._fields())
        except Exception as err:  # the status line must never stop the flight (nor its landing)
            if not self._failed:
                self._failed = True
                log.warning("live status failed: %s", err)

    def _fields(self) -> StatusFields:
        now = time.monotonic()
        state, fps, latency, action, steps, battery = self.phases.phase.value, None, None, None, 0, None
        if self.link is not None and self.link.snapshot.battery_remaining is not None:
            battery = 100.0 * self.link.snapshot.battery_remaining
        run = self.run
        if run is not None:
            fps = self._fps.update(run.perception.frames, now)
            last = run.decisions.last
            if last is not None:
                latency, action = last.latency_s * 1e3, last.decision.action.name
            steps = run.decisions.decisions
            if self.phases.phase is Phase.AVOIDING:
                state = _GATE_STATES.get(run.gate.decision, state)
        return StatusFields(state, now - self.t0, fps, latency, action, battery, steps)


def fan_out(*listeners: Callable[[DecisionRecord], None] | None) -> Callable[[DecisionRecord], None] | None:
    """One decision listener calling each of ``listeners``; one failing does not starve the next."""
    active = [f for f in listeners if f is not None]
    if not active:
        return None

    def call(record: DecisionRecord) -> None:
        for f in active:
            try:
                f(record)
            except Exception as err:
                log.warning("decision listener failed: %s", err)

    return call
