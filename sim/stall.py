"""Stall detection: a drone that has not left a small disc for a while is not flying (pure logic).

Why it exists: with the paper's reward, a turn in open space earns 1.0 per step and "go straight" 1.5,
and our turns keep 0.5 m/s at 45 deg/s, so circling on the spot (a 1.3 m circle) is collision-free
forever. A Q-learner that sees any risk in flying on prefers the circle; our 100k-step DARQN did
exactly that in the open rooms. The paper calls motion without displacement wobbling and counts it as
waste (its "energy" section); training can end such an episode, as it ends one at a collision, so
that circling stops paying. The reward itself stays the paper's. Evaluation never uses this rule.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class StallConfig:
    """When a flight counts as stalled."""

    window_steps: int = 50
    """Decision steps looked back (50 x 0.2 s = 10 s)."""
    radius_m: float = 2.0
    """Stalled when every position of the window lies within this horizontal distance of its first one.
    A circle of turns (diameter ~1.3 m) stays inside; 10 s of flight at >= 0.5 m/s in any one direction
    leaves it."""

    def __post_init__(self) -> None:
        if self.window_steps < 1:
            raise ValueError(f"StallConfig.window_steps must be >= 1, got {self.window_steps}")
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise ValueError(f"StallConfig.radius_m must be a positive finite number, got {self.radius_m}")


class StallDetector:
    """Feed one position per decision step; says when the last ``window_steps`` steps stayed in the disc."""

    def __init__(self, config: StallConfig | None = None) -> None:
        self.config = config or StallConfig()
        self._xy: deque[tuple[float, float]] = deque(maxlen=self.config.window_steps + 1)

    def reset(self, position: Sequence[float]) -> None:
        """Start a new episode at ``position`` (x, y[, z]; z is ignored)."""
        self._xy.clear()
        self._xy.append((float(position[0]), float(position[1])))

    def update(self, position: Sequence[float]) -> bool:
        """Record the position after a step; True when the drone is stalled."""
        self._xy.append((float(position[0]), float(position[1])))
        if len(self._xy) < self._xy.maxlen:  # type: ignore[operator]
            return False
        x0, y0 = self._xy[0]
        r = self.config.radius_m
        return all(math.hypot(x - x0, y - y0) < r for x, y in self._xy)
