"""The action contract and the velocity command that crosses into MAVSDK.

The index contract (0 = STRAIGHT, 1 = LEFT, 2 = RIGHT) is shared by the environment, the networks'
Q-heads, the recorder and bag analysis: never reorder it.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple


class Action(enum.IntEnum):
    """Discrete actions of the paper: go straight, turn left, turn right."""

    STRAIGHT = 0
    LEFT = 1
    RIGHT = 2


class VelocityCommand(NamedTuple):
    """A body-frame velocity and yaw-rate setpoint, exactly as MAVSDK's ``VelocityBodyYawspeed``.

    Body frame is FRD (forward, right, down); a positive yaw speed turns clockwise seen from above,
    i.e. to the right, so LEFT is a negative yaw speed.
    """

    forward_m_s: float
    right_m_s: float
    down_m_s: float
    yawspeed_deg_s: float

    @staticmethod
    def zero() -> VelocityCommand:
        """The hover command: zero velocity, zero yaw rate."""
        return VelocityCommand(0.0, 0.0, 0.0, 0.0)

    def is_finite(self) -> bool:
        """True when every component is a finite number (no NaN/inf may reach a vehicle)."""
        return all(math.isfinite(v) for v in self)
