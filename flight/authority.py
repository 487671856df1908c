"""Who flies the vehicle: the plugin, or the pilot (or PX4 itself). Pure logic, no I/O.

PX4 reports its flight mode only in the 1 Hz HEARTBEAT, so a COMMAND_ACK for a mode change arrives up
to a second before any telemetry shows the new mode (measured on PX4 v1.15.3 SITL). A mode seen right
after a command therefore says nothing about who changed it. :class:`ModeAuthority` keeps the plugin's
own mode commands apart from everyone else's:

* after the plugin commands a mode, a grace period (``grace_s``, >= 1.5 s) ends when telemetry shows
  one of the commanded modes (the plugin now *holds* the vehicle in it); if no telemetry shows it by
  then, PX4 refused the change (:attr:`Authority.REFUSED`);
* while the plugin holds the vehicle, a mode outside the ones its last command allows means the pilot
  (RC switch, a ground station) or PX4's own failsafe took the vehicle: :attr:`Authority.TAKEN`, for
  good. From then on the plugin sends nothing to the vehicle.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from flight.errors import ConfigError

MODE_GRACE_S = 1.5
"""Longest wait after a mode command for telemetry to show the mode: PX4's 1 Hz HEARTBEAT plus margin."""

UNKNOWN_MODE = "UNKNOWN"


class Authority(enum.Enum):
    """The plugin's hold on the vehicle."""

    IDLE = "idle"
    """The plugin has commanded no mode yet: nothing to judge."""
    PENDING = "pending"
    """A mode was commanded; its grace period runs."""
    HELD = "held"
    """Telemetry shows a mode the plugin commanded."""
    REFUSED = "refused"
    """The grace period passed without telemetry showing the commanded mode."""
    TAKEN = "taken"
    """Someone else changed the mode: the pilot or PX4 has the vehicle (final)."""


@dataclass(frozen=True)
class ModeCommand:
    """One mode change the plugin asked for."""

    time: float
    targets: frozenset[str]
    """Modes that show the command took effect (e.g. ``OFFBOARD``)."""
    allowed: frozenset[str]
    """Modes the vehicle may go through on its own after that without anyone else acting (a take-off
    ends in HOLD, an RTL in LAND)."""
    what: str


class ModeAuthority:
    """Judges each telemetry mode against the plugin's last mode command."""

    def __init__(self, grace_s: float = MODE_GRACE_S) -> None:
        if not (isinstance(grace_s, int | float) and math.isfinite(grace_s) and grace_s >= 1.0):
            raise ConfigError(f"the mode grace period must be >= 1 s (PX4 reports modes at 1 Hz), got {grace_s!r}")
        self.grace_s = float(grace_s)
        self.state = Authority.IDLE
        self.command: ModeCommand | None = None
        self._previous: ModeCommand | None = None
        self.reason = ""
        """Why the state is what it is, in words (for the log and the summary)."""

    def commanded(self, now: float, what: str, targets: set[str] | frozenset[str],
                  allowed: set[str] | frozenset[str] = frozenset()) -> None:
        """The plugin has just asked for one of ``targets`` (a no-op once the vehicle was taken)."""
        if self.state is Authority.TAKEN:
            return
        self._previous = self.command if self.state is Authority.HELD else None
        self.command = ModeCommand(now, frozenset(targets), frozenset(targets) | frozenset(allowed), what)
        self.state = Authority.PENDING
        self.reason = f"{what}: waiting up to {self.grace_s:g} s for telemetry to show {'/'.join(sorted(targets))}"

    def observe(self, now: float, mode: str, armed: bool = True) -> Authority:
        """Judge the mode telemetry shows at ``now`` (also call it without news, to end the grace period).

        A disarmed vehicle is flown by no one: its mode changes (PX4 goes back to Hold after a landing's
        disarm) take nothing from the plugin.
        """
        cmd = self.command
        if cmd is None or self.state in (Authority.TAKEN, Authority.IDLE):
            return self.state
        if not armed and self.state is not Authority.PENDING:
            return self.state
        if self.state is Authority.PENDING:
            if mode in cmd.targets:
                self.state = Authority.HELD
                self.reason = f"{cmd.what}: telemetry shows {mode} after {now - cmd.time:.2f} s"
            elif now - cmd.time > self.grace_s:
                self.state = Authority.REFUSED
                self.reason = (f"{cmd.what}: refused: telemetry still shows {mode} {now - cmd.time:.1f} s after "
                               f"the command (grace {self.grace_s:g} s)")
            return self.state
        if self.state is Authority.REFUSED:  # the vehicle stays in the mode the plugin held before, if any
            held = self._previous
            if held is not None and mode != UNKNOWN_MODE and mode not in held.allowed | cmd.targets:
                self.state = Authority.TAKEN
                self.reason = f"mode changed to {mode} by the pilot or PX4 (the plugin had {held.what})"
            return self.state
        if self.state is Authority.HELD and mode != UNKNOWN_MODE and mode not in cmd.allowed:
            self.state = Authority.TAKEN
            self.reason = f"mode changed to {mode} by the pilot or PX4 (the plugin had {cmd.what})"
        return self.state

    @property
    def taken(self) -> bool:
        return self.state is Authority.TAKEN
