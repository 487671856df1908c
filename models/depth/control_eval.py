"""The control question: how long does a controller fly when it sees *predicted* depth?

:class:`PredictedDepth` is a wrapper (the environment stays as it is): on an environment made with
``EnvConfig(rgb_size=(320, 240))`` it replaces the ``"depth"`` observation by the estimator's depth
from the rendered RGB frame, scaled exactly as the true one (:func:`flight.observation.depth_to_observation`).
:func:`steps_until_collision` flies a policy in Env-1..6 with true and with predicted depth from the
same reset seeds and reports the mean steps until collision of each (the paper's measure; episodes
that reach the 1000-step truncation count as 1000).

The policy is anything with ``reset()`` and ``act(observation)`` (:class:`flight.policy.Policy`);
with ``history=L`` it sees :class:`sim.wrappers.FrameHistory`'s ``{"frames", "mask"}`` (the DARQN's
input), with ``history=None`` the ``{"depth", "rgb"}`` observation itself.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from flight.observation import depth_to_observation
from flight.policy import Policy
from models.depth.estimator import DepthEstimator
from sim.env import EnvConfig, UavOAEnv
from sim.episodes import fly_episodes
from sim.wrappers import FrameHistory

TEST_WORLDS = ("Env-1", "Env-2", "Env-3", "Env-4", "Env-5", "Env-6")


class PredictedDepth(gym.ObservationWrapper[Any, Any, Any]):
    """``{"depth", "rgb"}`` -> the same, with ``"depth"`` predicted from ``"rgb"`` (true depth discarded)."""

    def __init__(self, env: gym.Env[Any, Any], estimator: DepthEstimator) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or "rgb" not in space.spaces or "depth" not in space.spaces:
            raise TypeError("PredictedDepth needs an environment made with EnvConfig(rgb_size=(w, h)) "
                            f"(a Dict observation with 'rgb' and 'depth'), got {space}")
        self.estimator = estimator
        self._obs_config = getattr(env.unwrapped, "config", None)

    def observation(self, observation: Any) -> Any:
        out = dict(observation)
        depth_m = self.estimator.predict_image(np.asarray(observation["rgb"], dtype=np.uint8))
        obs_cfg = getattr(self._obs_config, "observation", None)
        out["depth"] = depth_to_observation(depth_m, obs_cfg)
        return out


def _fly(env: gym.Env[Any, Any], policy: Policy, episodes: int, seed: int, label: str) -> list[int]:
    return [r.steps for r in fly_episodes(env, policy, episodes, seed, label)]


def steps_until_collision(
    policy: Policy,
    estimator: DepthEstimator,
    worlds: Sequence[str] = TEST_WORLDS,
    episodes: int = 20,
    seed: int = 0,
    history: int | None = 10,
    rgb_size: tuple[int, int] = (320, 240),
) -> dict[str, Any]:
    """Mean (and std) steps until collision per world, with true and with predicted depth."""
    result: dict[str, Any] = {}
    for world in worlds:
        row: dict[str, Any] = {}
        for mode in ("true", "predicted"):
            env: gym.Env[Any, Any] = UavOAEnv(world, EnvConfig(rgb_size=rgb_size))
            if mode == "predicted":
                env = PredictedDepth(env, estimator)
            if history is not None:
                env = FrameHistory(env, history)
            try:
                steps = np.asarray(_fly(env, policy, episodes, seed, f"{mode:>9s} {world}"), dtype=float)
            finally:
                env.close()
            row[mode] = {"mean": float(steps.mean()), "std": float(steps.std(ddof=1)) if len(steps) > 1 else 0.0,
                         "episodes": len(steps), "truncated": int(np.sum(steps >= 1000))}
        row["ratio"] = row["predicted"]["mean"] / max(1e-9, row["true"]["mean"])
        result[world] = row
    return {"steps_until_collision": result, "episodes": episodes, "seed": seed, "history": history}
