"""Fly whole episodes with a policy: the one loop behind calibration, evaluation and depth checks.

Episode ``i`` resets with seed ``seed + i``, so every policy meets the same start poses.
"""

from __future__ import annotations

import sys
from typing import Any, NamedTuple, Protocol


class EpisodePolicy(Protocol):
    """Anything with ``reset()`` and ``act(observation) -> action index``."""

    def reset(self) -> None: ...

    def act(self, observation: Any) -> Any: ...


class EpisodeResult(NamedTuple):
    """Steps flown (collision step or the truncation length) and whether it collided."""

    steps: int
    collided: bool


def fly_episodes(
    env: Any, policy: EpisodePolicy, episodes: int, seed: int, label: str = "", progress: bool = True
) -> list[EpisodeResult]:
    """Fly ``episodes`` episodes to their end (collision, goal or truncation)."""
    from tqdm import tqdm

    results = []
    for i in tqdm(range(episodes), desc=label, file=sys.stderr, leave=False, disable=not progress):
        obs, _ = env.reset(seed=seed + i)
        policy.reset()
        steps = 0
        while True:
            obs, _r, terminated, truncated, info = env.step(int(policy.act(obs)))
            steps += 1
            if terminated or truncated:
                results.append(EpisodeResult(steps, bool(info.get("collision", False))))
                break
    return results
