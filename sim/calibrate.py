"""``uav-oa sim calibrate``: are our test worlds about as hard as the paper's?

Flies the paper's two network-free baselines (straight, random) in Env-1..Env-6 and compares the
mean steps until collision with the paper's Table ("Results indicating the average number of
steps"). The target is each mean within about +-50 % of the paper's. Episodes that reach the
1000-step truncation count as 1000 (as in the paper) and are reported.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from flight.policy import make_baseline
from sim.env import UavOAEnv
from sim.episodes import fly_episodes

PAPER_STEPS: dict[str, dict[str, float]] = {
    "straight": {"Env-1": 61, "Env-2": 58, "Env-3": 76, "Env-4": 65, "Env-5": 42, "Env-6": 27},
    "random": {"Env-1": 125, "Env-2": 176, "Env-3": 113, "Env-4": 162, "Env-5": 121, "Env-6": 42},
}
"""Mean steps until collision of the baselines in the paper's test worlds."""
TEST_WORLDS = ("Env-1", "Env-2", "Env-3", "Env-4", "Env-5", "Env-6")


@dataclass(frozen=True)
class CalibrateConfig:
    """What ``sim calibrate`` flies."""

    episodes: int = 50
    """Episodes per (policy, world)."""
    seed: int = 0
    """Base seed: episode i of a world is reset with :func:`sim.episodes.evaluation_episode_seed` ``(seed, i)``;
    the random policy uses ``seed``."""
    worlds: tuple[str, ...] = TEST_WORLDS
    policies: tuple[str, ...] = ("straight", "random")
    tolerance: float = 0.5
    """Accepted relative deviation from the paper's mean."""


def steps_until_collision(world: str, policy_name: str, episodes: int, seed: int) -> list[int]:
    """Steps of each episode (collision step, or the truncation length)."""
    env = UavOAEnv(world)
    try:
        results = fly_episodes(env, make_baseline(policy_name, seed=seed), episodes, seed, f"{policy_name:>8s} {world}")
    finally:
        env.close()
    return [r.steps for r in results]


@dataclass(frozen=True)
class CalibrationCell:
    """One (policy, world): our steps until collision beside the paper's (keys of the JSON in this order)."""

    mean: float
    std: float
    episodes: int
    truncated: int
    paper: float | None
    """The paper's mean (None where it gives none)."""
    ratio_to_paper: float | None
    within_tolerance: bool | None

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Calibration:
    """``uav-oa sim calibrate``'s result: policy -> world -> cell, and what it was run with."""

    steps_until_collision: dict[str, dict[str, CalibrationCell]]
    seed: int
    episodes: int
    tolerance: float

    def as_dict(self) -> dict[str, Any]:
        return {"steps_until_collision": {p: {w: c.as_dict() for w, c in row.items()}
                                          for p, row in self.steps_until_collision.items()},
                "seed": self.seed, "episodes": self.episodes, "tolerance": self.tolerance}


def run(cfg: CalibrateConfig) -> Calibration:
    """Every (policy, world); summary with the paper's figure and the ratio beside each mean."""
    table: dict[str, dict[str, CalibrationCell]] = {}
    for policy in cfg.policies:
        table[policy] = {}
        for world in cfg.worlds:
            steps = np.asarray(steps_until_collision(world, policy, cfg.episodes, cfg.seed), dtype=float)
            paper = PAPER_STEPS.get(policy, {}).get(world)
            mean = float(steps.mean())
            table[policy][world] = CalibrationCell(
                mean=mean,
                std=float(steps.std(ddof=1)) if len(steps) > 1 else 0.0,
                episodes=len(steps),
                truncated=int(np.sum(steps >= 1000)),
                paper=paper,
                ratio_to_paper=None if paper is None else mean / paper,
                within_tolerance=None if paper is None else abs(mean / paper - 1.0) <= cfg.tolerance,
            )
    return Calibration(table, seed=cfg.seed, episodes=cfg.episodes, tolerance=cfg.tolerance)


def markdown(result: Calibration) -> str:
    """The calibration table (ours / paper) as Markdown."""
    table = result.steps_until_collision
    worlds = list(next(iter(table.values())))
    lines = ["| policy | " + " | ".join(worlds) + " |", "|---|" + "---|" * len(worlds)]
    for policy, row in table.items():
        cells = []
        for w in worlds:
            r = row[w]
            paper = "" if r.paper is None else f" / {r.paper:.0f}"
            cells.append(f"{r.mean:.0f} +- {r.std:.0f}{paper} (x{r.ratio_to_paper:.2f})")
        lines.append(f"| {policy} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(cfg: CalibrateConfig, as_json: bool = False) -> int:
    """Entry point of ``uav-oa sim calibrate``."""
    result = run(cfg)
    print(markdown(result), file=sys.stderr if as_json else sys.stdout)
    if as_json:
        print(json.dumps(result.as_dict()))
    return 0
