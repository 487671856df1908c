"""The exploration schedule of the paper: epsilon annealed linearly from 1 to 0.05 (pure)."""

from __future__ import annotations

from dataclasses import dataclass


def linear_schedule(start: float, end: float, duration: int, t: int) -> float:
    """``start`` at ``t = 0``, linearly to ``end`` at ``t = duration``, then ``end`` (as CleanRL's)."""
    if duration < 0:
        raise ValueError(f"duration must be >= 0, got {duration}")
    if duration == 0 or t >= duration:
        return end
    if t <= 0:
        return start
    return start + (end - start) * (t / duration)


@dataclass(frozen=True)
class EpsilonSchedule:
    """Epsilon of the epsilon-greedy behaviour policy as a function of the environment step."""

    start: float = 1.0
    """Epsilon at step 0 (paper: 1)."""
    end: float = 0.05
    """Final epsilon (paper: 0.05)."""
    decay_steps: int = 100_000
    """Environment steps over which epsilon falls from ``start`` to ``end`` (the paper gives no number)."""

    def __post_init__(self) -> None:
        if not (0.0 <= self.end <= 1.0 and 0.0 <= self.start <= 1.0):
            raise ValueError(f"EpsilonSchedule start/end must lie in [0, 1], got {self.start}, {self.end}")
        if self.decay_steps < 0:
            raise ValueError(f"EpsilonSchedule.decay_steps must be >= 0, got {self.decay_steps}")

    def __call__(self, step: int) -> float:
        return linear_schedule(self.start, self.end, self.decay_steps, step)
