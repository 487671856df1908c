"""The flight supervisor: pure logic that decides when the controller may not fly the drone.

MAVSDK keeps re-sending the last setpoint from its own thread forever, so a stalled pipeline would
keep the drone flying its last command blind. The supervisor is evaluated at a fixed rate, outside
the asyncio loop, from the freshest facts (:class:`SupervisorInputs`), and returns what to send
(:class:`Decision`):

* ``FLY``: the controller's command goes through.
* ``HOVER``: zero velocity at once, when the newest camera frame is older than ``stale_frame_s``
  or the controller has not produced a command for ``slow_inference_s``. It recovers by itself
  when both are fresh again, unless it lasted longer than ``hover_to_land_s``: then ``LAND``.
* ``LAND`` (latched): a hover that lasted, the operator's stop, the flight-time limit, the battery
  floor, a vehicle fault (e.g. a collision reported by the autopilot).
* ``RTL`` (latched): outside the geofence (``max_distance_m`` from home).

Latched decisions never go back to ``FLY``; ``LAND`` wins over ``RTL`` if both apply. Every change
is a :class:`Transition` with the time and a human-readable reason.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from flight.errors import ConfigError


class Decision(enum.Enum):
    """What the supervisor lets through."""

    FLY = "fly"
    HOVER = "hover"
    LAND = "land"
    RTL = "rtl"

    @property
    def latched(self) -> bool:
        """LAND and RTL never return to FLY."""
        return self in (Decision.LAND, Decision.RTL)


@dataclass(frozen=True)
class SupervisorConfig:
    """Deadlines and limits (seconds, metres, fraction). These are functional safety requirements."""

    stale_frame_s: float = 0.3
    """Hover when the newest camera frame is older than this."""
    slow_inference_s: float = 0.3
    """Hover when the controller has produced no command for this long."""
    hover_to_land_s: float = 5.0
    """Land when a hover has lasted this long."""
    max_flight_time_s: float = 300.0
    """Land after this long in avoidance."""
    max_distance_m: float = 50.0
    """Geofence radius around home; outside it: RTL."""
    battery_floor: float = 0.2
    """Land below this remaining battery fraction (0..1)."""

    def __post_init__(self) -> None:
        for name in ("stale_frame_s", "slow_inference_s", "hover_to_land_s", "max_flight_time_s", "max_distance_m"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"SupervisorConfig.{name} must be a finite number > 0, got {value!r}")
        if not 0.0 <= self.battery_floor < 1.0:
            raise ConfigError(f"SupervisorConfig.battery_floor must be in [0, 1), got {self.battery_floor!r}")


@dataclass(frozen=True)
class SupervisorInputs:
    """The facts at time ``now`` (monotonic seconds). ``None`` means 'never happened / unknown'."""

    now: float
    last_frame_time: float | None
    """Receive time of the newest camera frame."""
    last_command_time: float | None
    """When the controller last produced a command."""
    flight_start_time: float | None = None
    """When avoidance started (None: not yet)."""
    distance_from_home_m: float | None = None
    battery_remaining: float | None = None
    """0..1, None when the vehicle does not report it."""
    operator_stop: bool = False
    vehicle_fault: str | None = None
    """A reason from the vehicle (collision, failsafe) that ends the flight."""


@dataclass(frozen=True)
class Transition:
    """One change of decision."""

    time: float
    previous: Decision
    decision: Decision
    reason: str


class Supervisor:
    """Evaluates :class:`SupervisorInputs` into a :class:`Decision`, remembering hovers and latches."""

    def __init__(self, config: SupervisorConfig | None = None) -> None:
        self.config = config or SupervisorConfig()
        self.decision = Decision.FLY
        self.reason = "start"
        self.transitions: list[Transition] = []
        self._hover_since: float | None = None

    def _go(self, now: float, decision: Decision, reason: str) -> Decision:
        if decision is not self.decision:
            self.transitions.append(Transition(now, self.decision, decision, reason))
        self.decision, self.reason = decision, reason
        return decision

    def update(self, inputs: SupervisorInputs) -> Decision:
        """The decision for now; call it at a fixed rate (e.g. 50 Hz)."""
        cfg = self.config
        now = inputs.now
        if self.decision is Decision.LAND:
            return self.decision
        land_reason = self._land_reason(inputs)
        if land_reason is not None:
            return self._go(now, Decision.LAND, land_reason)
        if self.decision is Decision.RTL:
            return self.decision
        if inputs.distance_from_home_m is not None and inputs.distance_from_home_m > cfg.max_distance_m:
            return self._go(now, Decision.RTL,
                            f"geofence: {inputs.distance_from_home_m:.1f} m from home > {cfg.max_distance_m:g} m")
        hover_reason = self._hover_reason(inputs)
        if hover_reason is None:
            self._hover_since = None
            return self._go(now, Decision.FLY, "frames and commands fresh")
        if self._hover_since is None:
            self._hover_since = now
        if now - self._hover_since >= cfg.hover_to_land_s:
            return self._go(now, Decision.LAND, f"hover lasted {now - self._hover_since:.1f} s ({hover_reason})")
        return self._go(now, Decision.HOVER, hover_reason)

    def _land_reason(self, inputs: SupervisorInputs) -> str | None:
        cfg = self.config
        if inputs.operator_stop:
            return "operator stop"
        if inputs.vehicle_fault:
            return f"vehicle: {inputs.vehicle_fault}"
        if inputs.flight_start_time is not None and inputs.now - inputs.flight_start_time >= cfg.max_flight_time_s:
            return f"flight time limit {cfg.max_flight_time_s:g} s reached"
        if inputs.battery_remaining is not None and inputs.battery_remaining < cfg.battery_floor:
            return f"battery {100 * inputs.battery_remaining:.0f} % below the floor {100 * cfg.battery_floor:.0f} %"
        return None

    def _hover_reason(self, inputs: SupervisorInputs) -> str | None:
        cfg = self.config
        now = inputs.now
        if inputs.last_frame_time is None:
            return "no camera frame yet"
        frame_age = now - inputs.last_frame_time
        if frame_age > cfg.stale_frame_s:
            return f"stale camera frame ({frame_age:.2f} s old > {cfg.stale_frame_s:g} s)"
        if inputs.last_command_time is None:
            return "no command from the controller yet"
        command_age = now - inputs.last_command_time
        if command_age > cfg.slow_inference_s:
            return f"slow inference (no command for {command_age:.2f} s > {cfg.slow_inference_s:g} s)"
        return None
