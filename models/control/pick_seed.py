"""``uav-oa control pick-seed RUN...``: which training seed of each network ships, by a rule fixed in advance.

The rule (docs/training.md, "Which seed ships"): for each network, the seed whose training-world evaluation
(the trainer's ``eval`` rows in ``log.jsonl``: greedy, fixed starts in the training worlds, every 10k env
steps) has the highest mean over its last :data:`LAST_EVALUATIONS` evaluations ships, as its run's newest
checkpoint; a tie goes to the lower seed. The runs of one network must have been evaluated at the same env
steps (the same budget, finished). It reads the training logs only: the test worlds never decide which
weights ship, so the test-world table stays an honest measurement of the shipped network.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from models.control.training_log import read_log

LAST_EVALUATIONS = 5
"""Evaluations averaged: at 10k-step intervals the last 50k env steps of the 200k budget (160k-200k)."""


@dataclass(frozen=True)
class RunEvaluations:
    """One run's training-world evaluations, as its log records them."""

    run: str
    algo: str
    seed: int
    env_steps: tuple[int, ...]
    mean_steps: tuple[float, ...]
    budget: int
    """The env-step budget it trains to (the config's, or as a later stage or resume changed it)."""
    eval_every: int


@dataclass(frozen=True)
class SeedPick:
    """The seed that ships for one network, and the scores it was picked by."""

    algo: str
    seed: int
    run: str
    scores: dict[int, float]
    """Seed -> mean training-world evaluation over the evaluations at ``env_steps``."""
    env_steps: tuple[int, ...]

    def as_dict(self) -> dict[str, Any]:
        return {"seed": self.seed, "run": self.run, "score": self.scores[self.seed],
                "scores": {str(s): v for s, v in self.scores.items()}, "env_steps": list(self.env_steps),
                "ship": f"uav-oa control ship {self.run} --algo {self.algo}"}


def evaluations(rows: Sequence[dict[str, Any]], run: str) -> RunEvaluations:
    """A run's evaluations from its log rows (pure): the network, seed and budget of its ``config`` row (the
    budget as later ``init``/``resume`` rows changed it) and the ``eval`` rows by env step (a step logged twice
    keeps its last row).

    Raises:
        ValueError: no ``config`` row.
    """
    config = next((r for r in rows if r.get("kind") == "config"), None)
    if config is None:
        raise ValueError(f"{run}: its log.jsonl has no config row (not a uav-oa control run?)")
    budget = int(config["config"]["total_env_steps"])
    for r in rows:
        change = r.get("changes", {}).get("total_env_steps") if r.get("kind") in ("init", "resume") else None
        if change is not None:
            budget = int(change[1])
    by_step = {int(r["env_step"]): float(r["mean_steps"]) for r in rows if r.get("kind") == "eval"}
    steps = tuple(sorted(by_step))
    return RunEvaluations(run, str(config["algo"]), int(config["config"]["seed"]), steps,
                          tuple(by_step[s] for s in steps), budget, int(config["config"]["eval_every"]))


def pick_seeds(runs: Sequence[RunEvaluations], last: int = LAST_EVALUATIONS) -> dict[str, SeedPick]:
    """The rule, per network among ``runs`` (pure).

    Raises:
        ValueError: a network with one seed in two runs, a run that has not reached its budget or has fewer
            than ``last`` evaluations, or runs of one network whose last ``last`` evaluations were at different
            env steps.
    """
    if last < 1:
        raise ValueError(f"--last must be >= 1, got {last}")
    by_algo: dict[str, dict[int, RunEvaluations]] = {}
    for r in runs:
        seen = by_algo.setdefault(r.algo, {})
        if r.seed in seen:
            raise ValueError(f"{r.algo} seed {r.seed} is in two runs: {seen[r.seed].run} and {r.run}")
        seen[r.seed] = r
    picks = {}
    for algo, seeds in by_algo.items():
        for r in seeds.values():
            if len(r.env_steps) < last:
                raise ValueError(f"{r.run} has {len(r.env_steps)} training-world evaluations; the rule needs its "
                                 f"last {last} (still training?)")
            if r.env_steps[-1] + r.eval_every <= r.budget:
                raise ValueError(f"{r.run} was last evaluated at {r.env_steps[-1]:,} of its {r.budget:,} env steps "
                                 "(still training?)")
        windows = {s: r.env_steps[-last:] for s, r in seeds.items()}
        if len(set(windows.values())) > 1:
            where = ", ".join(f"seed {s}: {w[0]:,}-{w[-1]:,}" for s, w in sorted(windows.items()))
            raise ValueError(f"the {algo} runs' last {last} evaluations are at different env steps ({where}): "
                             "compare runs of the same budget, finished")
        scores = {s: sum(r.mean_steps[-last:]) / last for s, r in sorted(seeds.items())}
        best = max(scores.values())
        seed = min(s for s, v in scores.items() if v == best)
        picks[algo] = SeedPick(algo, seed, seeds[seed].run, scores, next(iter(windows.values())))
    return picks


def describe(pick: SeedPick) -> str:
    """One line saying which seed ships and why."""
    ranked = sorted(pick.scores.items(), key=lambda kv: (-kv[1], kv[0]))
    scores = ", ".join(f"seed {s} {v:.1f}" for s, v in ranked)
    n = len(pick.env_steps)
    return (f"{pick.algo}: seed {pick.seed} ships ({pick.run}): mean training-world evaluation over the last {n} "
            f"evaluations ({pick.env_steps[0]:,}-{pick.env_steps[-1]:,} env steps): {scores}")


def read_run(run_dir: Path) -> RunEvaluations:
    """A run folder's evaluations, from its ``log.jsonl`` (:func:`~models.control.training_log.read_log`)."""
    log = run_dir / "log.jsonl"
    if not log.is_file():
        raise FileNotFoundError(f"{run_dir} has no log.jsonl (not a training run folder?)")
    return evaluations(read_log(log), str(run_dir))


def main(runs: Sequence[Path], last: int = LAST_EVALUATIONS, as_json: bool = False) -> int:
    """Entry point of ``uav-oa control pick-seed``: the pick per network and the command that ships it."""
    picks = pick_seeds([read_run(r) for r in runs], last)
    if as_json:
        print(json.dumps({algo: p.as_dict() for algo, p in picks.items()}))
        return 0
    for p in picks.values():
        print(describe(p))
        print(f"  {p.as_dict()['ship']}")
    if any(len(p.scores) == 1 for p in picks.values()):
        print("pick-seed: a network with a single run was picked without a comparison", file=sys.stderr)
    return 0


__all__ = ["LAST_EVALUATIONS", "RunEvaluations", "SeedPick", "describe", "evaluations", "main", "pick_seeds",
           "read_run"]
