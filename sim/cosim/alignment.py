"""PX4's local frame onto the world's: fixed at arming. Pure logic.

PX4's local origin is its estimator's (not the floor, drifting on the ground), its yaw is its own. At
arming the vehicle stands on the world's spawn pose, so the frame is fixed there: the autopilot's
position and yaw at that moment become the spawn's (x, y, yaw) on the floor, and every later pose is
that rigid transform of the autopilot's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from flight.frames import ned_yaw_to_enu


@dataclass(frozen=True)
class WorldPose:
    """The drone in the world (ENU metres, yaw from +x counter-clockwise) and its attitude."""

    x: float
    y: float
    z: float
    roll: float
    pitch: float
    yaw: float


@dataclass(frozen=True)
class FrameAlignment:
    """The rigid map from the autopilot's local NED frame to the world, fixed at arming."""

    origin_ned: tuple[float, float, float]
    """The autopilot's local position at arming."""
    yaw_ned: float
    """Its heading at arming (rad, NED)."""
    spawn: tuple[float, float, float]
    """The world pose it stood on: (x, y, yaw) ENU, on the floor."""
    rest_z_m: float = 0.0
    """World z of the body's reference point when standing on the floor."""

    @property
    def rotation(self) -> float:
        """World yaw minus autopilot yaw (ENU)."""
        return self.spawn[2] - ned_yaw_to_enu(self.yaw_ned)

    def to_world(self, ned: tuple[float, float, float], roll: float, pitch: float, yaw_ned: float) -> WorldPose:
        n0, e0, d0 = self.origin_ned
        dx, dy, dz = ned[1] - e0, ned[0] - n0, -(ned[2] - d0)  # ENU offsets from the arming point
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        yaw = ned_yaw_to_enu(yaw_ned) + self.rotation
        return WorldPose(self.spawn[0] + c * dx - s * dy, self.spawn[1] + s * dx + c * dy, self.rest_z_m + dz,
                         roll, pitch, math.atan2(math.sin(yaw), math.cos(yaw)))


NedPose = tuple[tuple[float, float, float], float]
"""A local NED position and heading (rad) as the autopilot reports them."""


def arming_origin(ground: Sequence[NedPose]) -> NedPose:
    """The autopilot's local pose at arming, from its poses of the last seconds on the ground (oldest first):
    across and in yaw the newest, in height the lowest. Why: an estimator that jumps before it settles (a stock
    PX4's before it is armable, our SITL's 5 m jumps of its first 2 s) must not move the frame, so no older
    horizontal position may stand for the arming one; the arming HEARTBEAT can come after the climb began, so the
    height is the lowest of the last seconds."""
    if not ground:
        raise ValueError("arming_origin needs at least one pose on the ground")
    (north, east, _), yaw = ground[-1]
    return (north, east, max(ned[2] for ned, _ in ground)), yaw
