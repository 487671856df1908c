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


def record_episode(config: TrainConfig, cur: CurriculumState, steps: int, env_step: int) -> tuple[str, str] | None:
    """Count a finished training episode of ``steps`` steps on the current world; when :func:`promotion` says to
    move on, move ``cur`` to the next stage and return ``(reason, next world or "mix")``, else None."""
    if cur.stage >= len(config.curriculum):
        return None
    cur.recent_steps = [*cur.recent_steps, steps][-config.promote_window :]
    reason = promotion(config, cur, env_step)
    if reason is None:
        return None
    nxt = config.curriculum[cur.stage + 1] if cur.stage + 1 < len(config.curriculum) else "mix"
    cur.stage += 1
    cur.stage_start_step = env_step
    cur.recent_steps = []
    return reason, nxt


def episode_world(config: TrainConfig, cur: CurriculumState, rng: np.random.Generator) -> str:
    """The world of the next episode."""
    if cur.stage < len(config.curriculum):
        return config.curriculum[cur.stage]
    return config.curriculum[int(rng.integers(len(config.curriculum)))]
