"""Fly whole episodes with a policy: the one loop behind training, calibration, evaluation and depth checks.

:func:`fly_episode` is the loop: reset with a seed, ask the policy, step the env, until the env ends the
episode. What the callers do besides (store transitions and learn, log positions and energy, stop at an
attention moment) they do in a step hook (:data:`StepHook`), which sees every transition as a
:class:`Step`; a policy that must look at the world when it decides does so in its own ``act``.

Episode ``i`` of base seed ``s`` resets with :func:`evaluation_episode_seed` ``(s, i) = s * 1_000_000 + i``,
so every policy meets the same start poses, and two base seeds never share one: with ``s + i``, seed 1's
20 episodes were 20 of seed 0's 200, and a "reproduction with another seed" re-flew the same starts.
Seed 0 flies episodes 0, 1, 2, ... as it always did, so results flown with seed 0 stay valid.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, NamedTuple, Protocol

from tqdm import tqdm

EPISODE_SEED_STRIDE = 1_000_000
"""Room for this many episodes per base seed before two base seeds' episode seeds would meet."""

_NO_INFO: Mapping[str, Any] = MappingProxyType({})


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


@dataclass(frozen=True)
class Step:
    """One transition as a step hook sees it: what the policy saw, what it chose and what came of it."""

    seed: int
    """The episode's reset seed."""
    index: int
    """0 for the episode's first step."""
    observation: Any
    """The observation the action was chosen on (the reset observation at index 0)."""
    info_before: Mapping[str, Any]
    """The info that came with ``observation`` (reset's at index 0)."""
    action: int
    reward: float
    next_observation: Any
    terminated: bool
    truncated: bool
    info: Mapping[str, Any]
    """The env's info after the step."""


StepHook = Callable[[Step], "bool | None"]
"""Called after every env step; returning True ends the flight there (this episode and, in
:func:`fly_episodes`, the ones after it), so a search can stop at what it was looking for."""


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
    info: Mapping[str, Any] = _NO_INFO
    """The env's info after the last step (energy, goal, stall, the env's own step count)."""
    stopped: bool = False
    """A step hook ended the flight at this episode's last step (which the env may not have ended)."""


def fly_episode(env: Any, policy: EpisodePolicy, seed: int, on_step: StepHook | None = None) -> EpisodeResult:
    """Fly one episode from ``env.reset(seed=seed)`` to its end (collision, goal, truncation or ``on_step``)."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    start = info.get("position")
    steps = straight = 0
    reach = 0.0
    while True:
        action = int(policy.act(obs))
        straight += action == 0
        before = info
        next_obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        pos = info.get("position")
        if start is not None and pos is not None:
            reach = max(reach, math.hypot(pos[0] - start[0], pos[1] - start[1]))
        stop = False
        if on_step is not None:
            stop = bool(on_step(Step(seed, steps - 1, obs, before, action, reward, next_obs, bool(terminated),
                                     bool(truncated), info)))
        obs = next_obs
        if terminated or truncated or stop:
            return EpisodeResult(steps, bool(info.get("collision", False)),
                                 float(info.get("distance_travelled_m", 0.0)), reach, straight / steps, info, stop)


def fly_episodes(
    env: Any, policy: EpisodePolicy, episodes: int, seed: int, label: str = "", progress: bool = True,
    on_step: StepHook | None = None,
) -> list[EpisodeResult]:
    """Fly episodes ``0 .. episodes-1`` of base ``seed`` (:func:`evaluation_episode_seed`) to their end; when
    ``on_step`` stops an episode, that episode (``stopped``) is the last result."""
    results = []
    for i in tqdm(range(episodes), desc=label, file=sys.stderr, leave=False, disable=not progress):
        results.append(fly_episode(env, policy, evaluation_episode_seed(seed, i), on_step))
        if results[-1].stopped:
            break
    return results
