"""Offboard control as PX4 takes it: the last accepted setpoint, and the stream rule (setpoints at > 2 Hz
for the last 0.5 s before offboard may start; their loss) that the commander judges it by (pure)."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class SetpointKind(enum.Enum):
    BODY_VELOCITY = "body_velocity"
    """forward/right/down m/s in the heading-aligned level frame + yaw speed (deg/s, clockwise)."""
    LOCAL_VELOCITY = "local_velocity"
    """north/east/down m/s + yaw rate (rad/s, clockwise) or yaw (rad, NED heading)."""
    LOCAL_POSITION = "local_position"
    """north/east/down m in the local frame + optional yaw (rad, NED heading)."""


@dataclass(frozen=True)
class OffboardSetpoint:
    """The last accepted offboard setpoint."""

    kind: SetpointKind
    values: tuple[float, float, float]
    """Velocities (m/s) or positions (m) in the kind's frame."""
    yaw_rate_rad_s: float | None = None
    """Yaw rate, positive clockwise seen from above (NED), or None."""
    yaw_ned_rad: float | None = None
    """Yaw (heading, NED) to hold, or None."""


class SetpointStream:
    """Setpoint arrivals: "streaming at > ``min_rate_hz`` for the last ``window_s``" and loss.

    The stream is *healthy* when no gap between setpoints exceeded ``1 / min_rate_hz`` since it
    (re)started, it started at least ``window_s`` ago, and the last setpoint is at most
    ``1 / min_rate_hz`` old.
    """

    def __init__(self, min_rate_hz: float = 2.0, window_s: float = 0.5) -> None:
        self.max_gap_s = 1.0 / min_rate_hz
        self.window_s = window_s
        self.last_s: float | None = None
        self.started_s: float | None = None
        self.count = 0

    def record(self, now: float) -> None:
        if self.last_s is None or now - self.last_s > self.max_gap_s:
            self.started_s = now
        self.last_s = max(now, self.last_s) if self.last_s is not None else now
        self.count += 1

    def healthy(self, now: float) -> bool:
        if self.last_s is None or self.started_s is None:
            return False
        return now - self.last_s <= self.max_gap_s and now - self.started_s >= self.window_s

    def age(self, now: float) -> float:
        """Seconds since the last setpoint (inf if none)."""
        return math.inf if self.last_s is None else max(0.0, now - self.last_s)

    def reset(self) -> None:
        self.last_s = None
        self.started_s = None
