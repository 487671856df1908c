"""The training curriculum: which world the next episode flies, and when training moves on to the next world
(pure; the rule is :mod:`models.control.trainer`'s module docstring)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from models.control.train_config import TrainConfig


@dataclass
class CurriculumState:
    """Where the curriculum stands; ``stage == len(curriculum)`` means the final mixing stage."""

    stage: int = 0
    stage_start_step: int = 0
    recent_steps: list[int] = field(default_factory=list)


def promotion(config: TrainConfig, cur: CurriculumState, env_step: int) -> str | None:
    """The reason to leave the current world now (``"threshold"`` / ``"max_steps"``), or None (pure)."""
    if cur.stage >= len(config.curriculum) - (0 if config.mix_after_last else 1):
        return None
    spent = env_step - cur.stage_start_step
    recent = cur.recent_steps[-config.promote_window :]
    if (
        spent >= config.world_min_env_steps
        and len(recent) >= config.promote_window
        and float(np.mean(recent)) >= config.promote_mean_steps
    ):
        return "threshold"
    if spent >= config.world_max_env_steps:
        return "max_steps"
    return None


def episode_world(config: TrainConfig, cur: CurriculumState, rng: np.random.Generator) -> str:
    """The world of the next episode."""
    if cur.stage < len(config.curriculum):
        return config.curriculum[cur.stage]
    return config.curriculum[int(rng.integers(len(config.curriculum)))]
