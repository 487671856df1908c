"""The paper's reward, exactly (Singla et al., "Control Network and Simulation Settings").

``R = min(1, (d - r_drone) / (sigma - r_drone))`` plus 0.5 for "go straight"; a collision
(``d <= r_drone``) gives exactly -10 with nothing added and ends the episode. ``d`` is the distance
from the drone's centre to the nearest obstacle surface after the step (floor and ceiling excluded).
"""

from __future__ import annotations

import math

from flight.actions import Action

DRONE_RADIUS_M = 0.292
"""r_drone of the paper (m)."""
SIGMA_M = 1.5
"""sigma, the distance beyond which the distance term saturates at 1 (m)."""
COLLISION_REWARD = -10.0
"""Reward of a collision step."""
STRAIGHT_BONUS = 0.5
"""Extra reward for choosing STRAIGHT."""
MAX_EPISODE_STEPS = 1000
"""Episodes are truncated after this many steps (paper: 1000)."""


def is_collision(distance_m: float, radius_m: float = DRONE_RADIUS_M) -> bool:
    """Collision is exactly ``d <= r_drone``; a non-finite distance is treated as a collision."""
    return not math.isfinite(distance_m) or distance_m <= radius_m


def step_reward(action: Action | int, distance_m: float) -> float:
    """Reward of one step that ended at ``distance_m`` from the nearest obstacle."""
    if is_collision(distance_m):
        return COLLISION_REWARD
    shaped = min(1.0, (distance_m - DRONE_RADIUS_M) / (SIGMA_M - DRONE_RADIUS_M))
    bonus = STRAIGHT_BONUS if Action(int(action)) is Action.STRAIGHT else 0.0
    return shaped + bonus
