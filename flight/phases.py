"""The phases of one flight and the only ways between them (pure; ``gcs_plugin.fly`` drives it).

connect -> ready -> arm -> take off -> offboard -> avoid, then either the plugin makes the vehicle safe
(hold, land, disarm) or the pilot has it. The rule the table encodes: once the arming command may have been
sent, a flight ends only through :attr:`Phase.MAKING_SAFE` or :attr:`Phase.PILOT`; before it, there is
nothing to land and a flight may simply end (:attr:`Phase.NOT_FLOWN`).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Phase(Enum):
    """A phase of the flight; the value is what the live status line shows."""

    VIDEO = "video"
    """Waiting for the first camera frame and running it through depth and observation once."""
    CONNECTING = "connecting"
    WAITING = "waiting"
    """Connected; waiting until PX4 reports healthy and armable."""
    ARMING = "arming"
    TAKING_OFF = "taking off"
    OFFBOARD = "offboard"
    """Streaming zero setpoints and asking PX4 for OFFBOARD."""
    AVOIDING = "avoiding"
    MAKING_SAFE = "landing"
    """Hold, land, wait for the disarm: the one way out of an armed flight that the plugin commands."""
    PILOT = "pilot"
    """The pilot or PX4 took the vehicle out of offboard: the plugin commands nothing and records."""
    LANDED = "landed"
    STILL_ARMED = "armed"
    """Ended without seeing the disarm (vehicle lost, or the pilot still flying when recording stopped)."""
    NOT_FLOWN = "not flown"
    """Ended before arming (an error or the operator's stop): nothing to land."""

    @property
    def armed(self) -> bool:
        """The vehicle may be armed: from the arming command until the flight ends."""
        return self in _ARMED

    @property
    def final(self) -> bool:
        return self in _FINAL


_ARMED = frozenset({Phase.ARMING, Phase.TAKING_OFF, Phase.OFFBOARD, Phase.AVOIDING, Phase.MAKING_SAFE, Phase.PILOT})
_FINAL = frozenset({Phase.LANDED, Phase.STILL_ARMED, Phase.NOT_FLOWN})
_ENDS_ARMED = frozenset({Phase.MAKING_SAFE, Phase.PILOT})

NEXT: dict[Phase, frozenset[Phase]] = {
    Phase.VIDEO: frozenset({Phase.CONNECTING, Phase.NOT_FLOWN}),
    Phase.CONNECTING: frozenset({Phase.WAITING, Phase.NOT_FLOWN}),
    Phase.WAITING: frozenset({Phase.ARMING, Phase.NOT_FLOWN}),
    Phase.ARMING: frozenset({Phase.TAKING_OFF} | _ENDS_ARMED),
    Phase.TAKING_OFF: frozenset({Phase.OFFBOARD} | _ENDS_ARMED),
    Phase.OFFBOARD: frozenset({Phase.AVOIDING} | _ENDS_ARMED),
    Phase.AVOIDING: _ENDS_ARMED,
    Phase.MAKING_SAFE: frozenset({Phase.LANDED, Phase.STILL_ARMED}),
    Phase.PILOT: frozenset({Phase.LANDED, Phase.STILL_ARMED}),
    Phase.LANDED: frozenset(),
    Phase.STILL_ARMED: frozenset(),
    Phase.NOT_FLOWN: frozenset(),
}
"""Where each phase may go. Every armed phase leads only on, or to making safe, or to the pilot."""


class IllegalPhaseChangeError(RuntimeError):
    """A move the table does not allow: a bug in the flight code, never a vehicle or user problem."""


@dataclass(frozen=True)
class PhaseChange:
    previous: Phase
    phase: Phase
    time: float


class FlightPhases:
    """The current phase and every change, checked against :data:`NEXT`."""

    def __init__(self, start: Phase = Phase.VIDEO, now: float = 0.0) -> None:
        self.phase = start
        self.history: list[PhaseChange] = [PhaseChange(start, start, now)]

    def go(self, phase: Phase, now: float) -> PhaseChange:
        """Move to ``phase``; :class:`IllegalPhaseChangeError` if :data:`NEXT` does not allow it."""
        if phase not in NEXT[self.phase]:
            raise IllegalPhaseChangeError(f"flight phase {self.phase.value!r} cannot go to {phase.value!r}")
        change = PhaseChange(self.phase, phase, now)
        self.phase = phase
        self.history.append(change)
        return change

    def end(self, *, pilot: bool, disarmed: bool, now: float) -> PhaseChange:
        """The way out from wherever the flight stopped: before arming nothing is left to do; once armed, the
        flight passes through making safe (or the pilot's phase) to landed or still armed."""
        if not self.phase.armed:
            return self.go(Phase.NOT_FLOWN, now)
        if self.phase not in _ENDS_ARMED:
            self.go(Phase.PILOT if pilot else Phase.MAKING_SAFE, now)
        return self.go(Phase.LANDED if disarmed else Phase.STILL_ARMED, now)


__all__ = ["NEXT", "FlightPhases", "IllegalPhaseChangeError", "Phase", "PhaseChange"]
