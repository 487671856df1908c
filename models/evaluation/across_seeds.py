"""The paper's table across training seeds: means over seeds, the standard error across seeds, "flies" (pure).

One training seed per network cannot tell a ranking from luck. Given one evaluation summary per training seed
(:class:`models.evaluation.results.EvalSummary`, the ``control_eval.json`` contract), each (policy, world) gets the
mean over seeds of the per-seed means, the standard error across seeds (``std(ddof=1) / sqrt(n)`` of the
per-seed means: how far another seed's mean may fall) and the per-seed means themselves. Beside the paper's
measure stands "flies": the mean over the episodes that did not circle (lasted the step limit without leaving
a :data:`~models.evaluation.results.CIRCLE_REACH_M` disc around the start), with the circled episodes counted
apart, so that surviving by turning on the spot does not rank a network.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from models.evaluation.results import EvalSummary, StepsShard, flies


def standard_error(values: Sequence[float]) -> float | None:
    """``std(ddof=1) / sqrt(n)``; None for fewer than two values (one seed says nothing about the spread)."""
    n = len(values)
    if n < 2:
        return None
    mean = sum(values) / n
    return math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1) / n)


def mean_or_none(values: Sequence[float]) -> float | None:
    return sum(values) / len(values) if values else None


def with_flies(summary: EvalSummary, shards: Sequence[StepsShard]) -> EvalSummary:
    """One seed's summary whose cells also carry :func:`~models.evaluation.results.flies`, from the shards'
    per-episode steps and reach (shards of older runs without ``reach_m`` get none)."""
    table = {policy: dict(row) for policy, row in summary.steps_until_collision.items()}
    for sh in shards:
        cell = table.get(sh.policy, {}).get(sh.world)
        if cell is not None and sh.reach_m is not None:
            f = flies(sh.steps, sh.reach_m, summary.max_episode_steps)
            table[sh.policy][sh.world] = dataclasses.replace(cell, flies=f)
    return dataclasses.replace(summary, steps_until_collision=table)


@dataclass(frozen=True)
class Spread:
    """One figure over the training seeds: the mean and standard error over the seeds that have a value, how many
    did, and each seed's value (None kept: a seed that never reached the hallway goal, or circled in every
    episode). Seeds are JSON keys, hence strings."""

    mean: float | None
    se: float | None
    seeds: int
    per_seed: dict[str, float | None]

    def as_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "se": self.se, "seeds": self.seeds, "per_seed": dict(self.per_seed)}


@dataclass(frozen=True)
class CircledSpread:
    """How many episodes circled, per seed and their mean."""

    mean: float | None
    per_seed: dict[str, int]

    def as_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "per_seed": dict(self.per_seed)}


@dataclass(frozen=True)
class SeedsCell:
    """One (policy, world) across the seeds; its JSON is ``steps``' four keys, then ``episodes``, ``flies`` and
    ``circled``."""

    steps: Spread
    """The per-seed mean steps until collision."""
    episodes: int
    """Episodes per seed."""
    flies: Spread
    """The per-seed "flies" means (:func:`~models.evaluation.results.flies`)."""
    circled: CircledSpread

    def as_dict(self) -> dict[str, Any]:
        return {**self.steps.as_dict(), "episodes": self.episodes, "flies": self.flies.as_dict(),
                "circled": self.circled.as_dict()}


@dataclass(frozen=True)
class SeedsTable:
    """The paper's table across training seeds (:func:`across_seeds`)."""

    steps_until_collision: dict[str, dict[str, SeedsCell]]
    """policy -> world -> cell, in the order the seeds' summaries list them."""
    energy_wh_per_m: dict[str, Spread]
    wobble_count: dict[str, Spread]

    def as_dict(self) -> dict[str, Any]:
        return {"steps_until_collision": {p: {w: c.as_dict() for w, c in row.items()}
                                          for p, row in self.steps_until_collision.items()},
                "energy_wh_per_m": {p: e.as_dict() for p, e in self.energy_wh_per_m.items()},
                "wobble_count": {p: e.as_dict() for p, e in self.wobble_count.items()}}


def _spread(per_seed: Mapping[str, float | None]) -> Spread:
    values = [v for v in per_seed.values() if v is not None]
    return Spread(mean_or_none(values), standard_error(values), len(values), dict(per_seed))


def across_seeds(per_seed: Mapping[int, EvalSummary]) -> SeedsTable:
    """The combined table from one summary per training seed (as :func:`with_flies` returns them): per (policy,
    world) a :class:`SeedsCell`, per policy the hallway's energy and wobbles as :class:`Spread`."""
    seeds = sorted(per_seed)
    policies: list[str] = []
    worlds: dict[str, list[str]] = {}
    for s in seeds:
        for policy, row in per_seed[s].steps_until_collision.items():
            if policy not in worlds:
                policies.append(policy)
                worlds[policy] = []
            worlds[policy] += [w for w in row if w not in worlds[policy]]
    table: dict[str, dict[str, SeedsCell]] = {}
    for policy in policies:
        for world in worlds[policy]:
            cells = {str(s): per_seed[s].steps_until_collision.get(policy, {}).get(world) for s in seeds}
            present = {s: c for s, c in cells.items() if c is not None}
            circled = {s: int(c.circled) for s, c in present.items() if c.circled is not None}
            table.setdefault(policy, {})[world] = SeedsCell(
                steps=_spread({s: float(c.mean) for s, c in present.items()}),
                episodes=max(int(c.episodes) for c in present.values()),
                flies=_spread({s: c.flies.mean for s, c in present.items() if c.flies is not None}),
                circled=CircledSpread(mean_or_none(list(circled.values())), circled))
    energy: dict[str, Spread] = {}
    wobble: dict[str, Spread] = {}
    for policy in policies:
        if any(policy in per_seed[s].energy_wh_per_m for s in seeds):
            energy[policy] = _spread({str(s): per_seed[s].energy_wh_per_m.get(policy) for s in seeds})
            wobble[policy] = _spread({str(s): per_seed[s].wobble_count.get(policy) for s in seeds})
    return SeedsTable(table, energy, wobble)


__all__ = ["CircledSpread", "SeedsCell", "SeedsTable", "Spread", "across_seeds", "flies", "mean_or_none",
           "standard_error", "with_flies"]
