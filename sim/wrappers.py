"""Wrappers: the paper's depth noise, the frame history and the training-only stall rule, kept outside
the environment.

The first two work on the plain depth observation and on the Dict observation (``{"depth", "rgb"}``),
where they touch only ``"depth"``.
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from flight.observation import HISTORY_LENGTH, History
from sim.noise import DepthNoiseConfig, degrade_depth
from sim.stall import StallConfig, StallDetector


def _depth_space(space: spaces.Space[Any]) -> spaces.Box:
    sub = space["depth"] if isinstance(space, spaces.Dict) else space
    if not isinstance(sub, spaces.Box) or len(sub.shape) != 2:
        raise TypeError(f"expected a (H, W) depth Box observation (or a Dict with 'depth'), got {space}")
    return sub


class DepthNoise(gym.ObservationWrapper[Any, Any, Any]):
    """Degrade every depth observation with :func:`sim.noise.degrade_depth` (training and eval)."""

    def __init__(self, env: gym.Env[Any, Any], config: DepthNoiseConfig | None = None) -> None:
        super().__init__(env)
        _depth_space(env.observation_space)
        self.noise_config = config or DepthNoiseConfig()

    def observation(self, observation: Any) -> Any:
        if isinstance(observation, dict):
            out = dict(observation)
            out["depth"] = degrade_depth(observation["depth"], self.np_random, self.noise_config)
            return out
        return degrade_depth(observation, self.np_random, self.noise_config)


class FrameHistory(gym.Wrapper[dict[str, Any], Any, Any, Any]):
    """Observation becomes ``{"frames": (L, H, W), "mask": (L,)}``: the last L depth observations.

    Oldest first; zero-padded at the start of an episode, where ``mask`` is 0.
    """

    def __init__(self, env: gym.Env[Any, Any], length: int = HISTORY_LENGTH) -> None:
        super().__init__(env)
        depth = _depth_space(env.observation_space)
        shape = (int(depth.shape[0]), int(depth.shape[1]))
        self._history = History(length, shape)
        low = float(np.min(depth.low))
        self.observation_space = spaces.Dict(
            {
                "frames": spaces.Box(
                    min(0.0, low), float(np.max(depth.high)), shape=(length, *shape), dtype=np.float32
                ),
                "mask": spaces.MultiBinary(length),
            }
        )

    def _stack(self, observation: Any) -> dict[str, Any]:
        depth = observation["depth"] if isinstance(observation, dict) else observation
        self._history.push(depth)
        return {"frames": self._history.frames, "mask": self._history.mask.astype(np.int8)}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._history.reset()
        return self._stack(obs), info

    def step(self, action: Any) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._stack(obs), reward, terminated, truncated, info


class StallTermination(gym.Wrapper[Any, Any, Any, Any]):
    """End an episode (``terminated``, ``info["stall"] = True``) when the drone stalls (:mod:`sim.stall`).

    The reward is left as the environment gives it; only the episode ends, as at a collision, so a
    Q-learner gets no future value from circling on the spot. Training only: evaluation measures
    steps until collision without it, as the paper does.
    """

    def __init__(self, env: gym.Env[Any, Any], config: StallConfig | None = None) -> None:
        super().__init__(env)
        self.stall_config = config or StallConfig()
        self._detector = StallDetector(self.stall_config)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._detector.reset(info["position"])
        info["stall"] = False
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        stalled = self._detector.update(info["position"])
        info["stall"] = bool(stalled and not terminated)
        return obs, reward, bool(terminated or info["stall"]), bool(truncated and not info["stall"]), info
