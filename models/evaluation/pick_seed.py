"""``uav-oa control pick-seed``: which training seed of each network ships, by a rule fixed in advance.

The rule (docs/training.md, "Which seed ships"): every seed's weights, as they would ship (fp16), fly the
training worlds Train-01..12 greedily, :data:`EPISODES_PER_WORLD` episodes each from fixed starts (the trainer's
evaluation seeds, so every seed flies the same episodes), on the paper's noisy depth with its 1000-step limit;
the seed with the highest mean steps until collision ships, a tie to the lower seed. The weights are the ones
``uav-oa eval --seeds`` flies (:func:`models.evaluation.seeds.resolve_weights`: the shipped file where it
records the seed, else the finished stall-stage run). Only training worlds decide: the test worlds never do,
so the test-world table stays a measurement of the shipped network, not a tuned number.

Why not the training logs: the seed-0 runs' logs were not kept (the shipped files record only their weights),
so a rule that reads logs cannot treat seed 0 as it treats seeds 1 and 2; and this flies the very weights
that ship, 120 episodes, where the logs' last five evaluations were 45 episodes of earlier checkpoints.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from models.control.checkpoints import load_policy
from models.control.networks import QNetwork
from models.control.train_config import TRAIN_WORLDS, TrainConfig
from models.control.trainer import evaluate
from models.evaluation.seeds import DEFAULT_SEEDS, SeedWeights, check_seeds, parse_seed_runs, resolve_weights

EPISODES_PER_WORLD = 10
"""Episodes per training world (120 in all), from the trainer's fixed evaluation starts."""


@dataclass(frozen=True)
class SeedScore:
    """One seed's weights flown in the training worlds."""

    weights: SeedWeights
    mean: float
    """Mean steps until collision over every episode (the rule's score)."""
    worlds: dict[str, float]
    """World -> mean steps there."""
    episodes: int
    seconds: float


@dataclass(frozen=True)
class SeedPick:
    """The seed that ships for one network, and the scores it was picked by."""

    algo: str
    seed: int
    scores: dict[int, SeedScore]

    def ship_command(self) -> str | None:
        """The command that ships the pick (None: it is the shipped file already): a training checkpoint is
        shipped by ``uav-oa control ship``, a policy file (one shipped to a file first) is copied as it is."""
        w = self.scores[self.seed].weights
        if w.origin == "shipped":
            return None
        if w.file.name == "state.pt":
            return f"uav-oa control ship {w.file} --algo {self.algo}"
        return f"cp {w.file} models/weights/{self.algo}.pt"

    def as_dict(self) -> dict[str, Any]:
        best = self.scores[self.seed]
        return {"seed": self.seed, "path": str(best.weights.file), "origin": best.weights.origin,
                "score": best.mean, "scores": {str(s): v.mean for s, v in self.scores.items()},
                "worlds": {str(s): v.worlds for s, v in self.scores.items()},
                "env_steps": {str(s): v.weights.env_steps for s, v in self.scores.items()},
                "ship": self.ship_command()}


def best_seed(scores: Mapping[int, float]) -> int:
    """The seed with the highest score; a tie goes to the lower seed (pure)."""
    if not scores:
        raise ValueError("no seed to pick from")
    top = max(scores.values())
    return min(s for s, v in scores.items() if v == top)


def pick_config(episodes: int = EPISODES_PER_WORLD, max_steps: int | None = None) -> TrainConfig:
    """The trainer's evaluation, over every training world and ``episodes`` starts each (pure)."""
    base = TrainConfig()
    return dataclasses.replace(base, eval_worlds=TRAIN_WORLDS, eval_episodes=episodes,
                               max_episode_steps=base.max_episode_steps if max_steps is None else max_steps)


def as_shipped(network: QNetwork) -> QNetwork:
    """The network with its floating-point weights rounded to fp16 and back, as ``control ship`` stores them."""
    with torch.no_grad():
        for t in network.state_dict().values():
            if t.is_floating_point():
                t.copy_(t.half().float())
    return network


def score_weights(weights: SeedWeights, config: TrainConfig, progress: bool = False) -> SeedScore:
    """Fly ``weights`` (as shipped) in ``config.eval_worlds``, ``config.eval_episodes`` episodes each (a bar over
    the worlds with ``progress``)."""
    t0 = time.perf_counter()
    net = as_shipped(load_policy(weights.file, algo=weights.algo))
    worlds = {}
    for world in tqdm(config.eval_worlds, desc=f"{weights.algo} seed {weights.seed}", unit="world", file=sys.stderr,
                      leave=False, disable=not progress):
        worlds.update(evaluate(net, dataclasses.replace(config, eval_worlds=(world,))))
    steps = [s for w in worlds.values() for s in w.steps]
    return SeedScore(weights, sum(steps) / len(steps), {name: w.mean for name, w in worlds.items()}, len(steps),
                     time.perf_counter() - t0)


def pick_seeds(found: Mapping[str, Mapping[int, SeedWeights]], config: TrainConfig,
               progress: bool = True) -> dict[str, SeedPick]:
    """The rule, per network, over the seeds' weights in ``found``."""
    picks: dict[str, SeedPick] = {}
    for algo, by_seed in found.items():
        scores: dict[int, SeedScore] = {}
        for seed, weights in sorted(by_seed.items()):
            scores[seed] = score_weights(weights, config, progress)
            if progress:
                s = scores[seed]
                print(f"pick-seed: {algo} seed {seed} ({weights.origin}, {weights.file}): {s.mean:.1f} mean steps "
                      f"over {s.episodes} episodes, {s.seconds:.0f} s", file=sys.stderr, flush=True)
        picks[algo] = SeedPick(algo, best_seed({s: v.mean for s, v in scores.items()}), scores)
    return picks


def describe(pick: SeedPick) -> str:
    """One line saying which seed ships and why."""
    ranked = sorted(pick.scores.items(), key=lambda kv: (-kv[1].mean, kv[0]))
    scores = ", ".join(f"seed {s} {v.mean:.1f}" for s, v in ranked)
    n = pick.scores[pick.seed].episodes
    return f"{pick.algo}: seed {pick.seed} ships: mean steps in the training worlds over {n} episodes: {scores}"


def main(networks: Sequence[str], seeds: Sequence[int] = DEFAULT_SEEDS, runs_root: Path = Path("runs/control"),
         seed_runs: Sequence[str] = (), episodes: int = EPISODES_PER_WORLD, max_steps: int | None = None,
         as_json: bool = False, progress: bool = True) -> int:
    """Entry point of ``uav-oa control pick-seed``: the pick per network and the command that ships it."""
    seeds = check_seeds(seeds)
    if episodes < 1 or (max_steps is not None and max_steps < 1):
        raise ValueError(f"--episodes and --max-steps must be >= 1, got {episodes} and {max_steps}")
    config = pick_config(episodes, max_steps)
    found = resolve_weights(networks, seeds, runs_root, parse_seed_runs(seed_runs, networks, seeds))
    torch.set_num_threads(1)
    picks = pick_seeds(found, config, progress)
    if as_json:
        print(json.dumps({algo: {**p.as_dict(), "episodes_per_world": config.eval_episodes,
                                 "max_episode_steps": config.max_episode_steps} for algo, p in picks.items()}))
        return 0
    rule = (episodes, config.max_episode_steps) == (EPISODES_PER_WORLD, TrainConfig().max_episode_steps)
    for p in picks.values():
        print(describe(p))
        print(f"  {p.ship_command() or 'already shipped: models/weights/' + p.algo + '.pt'}")
    if not rule:
        print(f"pick-seed: {episodes} episodes a world at {config.max_episode_steps} steps is not the rule's "
              f"setting ({EPISODES_PER_WORLD} at {TrainConfig().max_episode_steps})", file=sys.stderr)
    if len(seeds) == 1:
        print("pick-seed: one seed was picked without a comparison", file=sys.stderr)
    return 0


__all__ = ["EPISODES_PER_WORLD", "SeedPick", "SeedScore", "as_shipped", "best_seed", "describe", "main",
           "pick_config", "pick_seeds", "score_weights"]
