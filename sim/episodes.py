"""Fly whole episodes with a policy: the one loop behind calibration, evaluation and depth checks.

Episode ``i`` of base seed ``s`` resets with :func:`evaluation_episode_seed` ``(s, i) = s * 1_000_000 + i``,
so every policy meets the same start poses, and two base seeds never share one: with ``s + i``, seed 1's
20 episodes were 20 of seed 0's 200, and a "reproduction with another seed" re-flew the same starts.
Seed 0 flies episodes 0, 1, 2, ... as it always did, so results flown with seed 0 stay valid.
"""

from __future__ import annotations

import math
import sys
from typing import Any, NamedTuple, Protocol

EPISODE_SEED_STRIDE = 1_000_000
"""Room for this many episodes per base seed before two base seeds' episode seeds would meet."""


def evaluation_episode_seed(seed: int, index: int) -> int:
    """The env reset seed of episode ``index`` under base seed ``seed`` (pure).

    Raises:
        ValueError: a negative seed, or an index outside ``[0, EPISODE_SEED_STRIDE)``.
    """
    if seed < 0:
        raise ValueError(f"evaluation seed must be >= 0, got {seed}")
    if not 0 <= index < EPISODE_SEED_STRIDE:
        raise ValueError(f"episode index must be in [0, {EPISODE_SEED_STRIDE}), got {index}")
    return seed * EPISODE_SEED_STRIDE + index


class EpisodePolicy(Protocol):
    """Anything with ``reset()`` and ``act(observation) -> action index``."""

    def reset(self) -> None: ...

    def act(self, observation: Any) -> Any: ...


class EpisodeResult(NamedTuple):
    """Steps flown (collision step or the truncation length), whether it collided, and how it flew.

    ``reach_m`` (the farthest the drone got from its start) tells flying from circling on the spot:
    a policy that only turns survives many steps in open space (a turn keeps 0.5 m/s at 45 deg/s, a
    0.64 m circle) yet never gets more than ~1.3 m away.
    """

    steps: int
    collided: bool
    distance_m: float = 0.0
    """Path length flown (m)."""
    reach_m: float = 0.0
    """Largest horizontal distance from the start position (m)."""
    straight_fraction: float = 0.0
    """Share of the steps whose action was "go straight" (action 0)."""


def fly_episodes(
    env: Any, policy: EpisodePolicy, episodes: int, seed: int, label: str = "", progress: bool = True
) -> list[EpisodeResult]:
    """Fly ``episodes`` episodes to their end (collision, goal or truncation)."""
    from tqdm import tqdm

    results = []
    for i in tqdm(range(episodes), desc=label, file=sys.stderr, leave=False, disable=not progress):
        obs, info = env.reset(seed=evaluation_episode_seed(seed, i))
        policy.reset()
        start = info.get("position")
        steps = straight = 0
        reach = 0.0
        while True:
            action = int(policy.act(obs))
            straight += action == 0
            obs, _r, terminated, truncated, info = env.step(action)
            steps += 1
            pos = info.get("position")
            if start is not None and pos is not None:
                reach = max(reach, math.hypot(pos[0] - start[0], pos[1] - start[1]))
            if terminated or truncated:
                results.append(EpisodeResult(steps, bool(info.get("collision", False)),
                                             float(info.get("distance_travelled_m", 0.0)), reach, straight / steps))
                break
    return results
