"""Action -> velocity command mapping, with an altitude-hold term.

Pure logic: the environment, SITL and the ground-station plugin all call :func:`action_to_command`
so the same action means the same motion everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flight.actions import Action, VelocityCommand
from flight.errors import ConfigError


@dataclass(frozen=True)
class CommandConfig:
    """How an action becomes a velocity command. Defaults are the ones the shipped networks use."""

    forward_speed_m_s: float = 1.0
    """Forward speed of STRAIGHT (m/s)."""
    turn_forward_speed_m_s: float = 0.5
    """Forward speed kept while turning (m/s); > 0 so a turn is an arc, not a spin in place."""
    turn_rate_deg_s: float = 45.0
    """Magnitude of the yaw rate of LEFT (negative) and RIGHT (positive), deg/s."""
    decision_period_s: float = 0.2
    """Time between decisions; the controller was trained with this period."""
    altitude_m: float = 1.2
    """Avoidance altitude above the floor (m), held by the altitude term."""
    altitude_gain_per_s: float = 1.0
    """Down speed per metre of altitude error (1/s)."""
    max_vertical_speed_m_s: float = 0.5
    """Clamp of the altitude-hold down speed (m/s)."""

    def __post_init__(self) -> None:
        for name in ("forward_speed_m_s", "turn_forward_speed_m_s", "turn_rate_deg_s", "altitude_gain_per_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ConfigError(f"CommandConfig.{name} must be a finite number >= 0, got {value!r}")
        for name in ("decision_period_s", "altitude_m", "max_vertical_speed_m_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ConfigError(f"CommandConfig.{name} must be a finite number > 0, got {value!r}")


def altitude_hold_down_speed(altitude_m: float, config: CommandConfig) -> float:
    """Down speed (m/s, FRD: positive descends) that brings the vehicle back to ``config.altitude_m``."""
    if not math.isfinite(altitude_m):
        return 0.0
    down = config.altitude_gain_per_s * (altitude_m - config.altitude_m)
    limit = config.max_vertical_speed_m_s
    return max(-limit, min(limit, down))


def action_to_command(action: Action | int, altitude_m: float, config: CommandConfig) -> VelocityCommand:
    """The velocity command for ``action`` at the current altitude above the floor."""
    act = Action(int(action))
    down = altitude_hold_down_speed(altitude_m, config)
    if act is Action.STRAIGHT:
        return VelocityCommand(config.forward_speed_m_s, 0.0, down, 0.0)
    yaw = -config.turn_rate_deg_s if act is Action.LEFT else config.turn_rate_deg_s
    return VelocityCommand(config.turn_forward_speed_m_s, 0.0, down, yaw)
