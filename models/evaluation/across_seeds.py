"""The paper's table across training seeds: means over seeds, the standard error across seeds, "flies" (pure).

One training seed per network cannot tell a ranking from luck. Given one evaluation summary per training seed
(the ``control_eval.json`` contract of :func:`models.evaluation.run.summarise`), each (policy, world) gets the
mean over seeds of the per-seed means, the standard error across seeds (``std(ddof=1) / sqrt(n)`` of the
per-seed means: how far another seed's mean may fall) and the per-seed means themselves. Beside the paper's
measure stands "flies": the mean over the episodes that did not circle (lasted the step limit without leaving
a :data:`~models.evaluation.run.CIRCLE_REACH_M` disc around the start), with the circled episodes counted
apart, so that surviving by turning on the spot does not rank a network.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from models.evaluation.run import CIRCLE_REACH_M


def standard_error(values: Sequence[float]) -> float | None:
    """``std(ddof=1) / sqrt(n)``; None for fewer than two values (one seed says nothing about the spread)."""
    n = len(values)
    if n < 2:
        return None
    mean = sum(values) / n
    return math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1) / n)


def mean_or_none(values: Sequence[float]) -> float | None:
    return sum(values) / len(values) if values else None


def flies(steps: Sequence[int], reach_m: Sequence[float], max_steps: int) -> dict[str, Any]:
    """The episodes that did not circle: their mean steps (None when every episode circled), their count, and
    how many circled (lasted ``max_steps`` without getting :data:`CIRCLE_REACH_M` from the start)."""
    flown = [n for n, r in zip(steps, reach_m, strict=True) if not (n >= max_steps and r < CIRCLE_REACH_M)]
    return {"mean": mean_or_none(flown), "episodes": len(flown), "circled": len(steps) - len(flown)}


def with_flies(summary: Mapping[str, Any], shards: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """A copy of one seed's summary whose cells also carry ``flies`` ``{"mean", "episodes"}``, from the shards'
    per-episode steps and reach (shards of older runs without ``reach_m`` get none)."""
    table = {policy: {world: dict(cell) for world, cell in row.items()}
             for policy, row in summary["steps_until_collision"].items()}
    limit = int(summary["max_episode_steps"])
    for sh in shards:
        cell = table.get(sh["policy"], {}).get(sh["world"])
        if cell is not None and "reach_m" in sh:
            f = flies(sh["steps"], sh["reach_m"], limit)
            cell["flies"] = {"mean": f["mean"], "episodes": f["episodes"]}
    return {**summary, "steps_until_collision": table}


def _spread(per_seed: Mapping[str, float | None]) -> dict[str, Any]:
    """Mean and standard error over the seeds with a value, and the per-seed values (None kept: a seed that
    never reached the hallway goal, or circled in every episode)."""
    values = [v for v in per_seed.values() if v is not None]
    return {"mean": mean_or_none(values), "se": standard_error(values), "seeds": len(values),
            "per_seed": dict(per_seed)}


def across_seeds(per_seed: Mapping[int, Mapping[str, Any]]) -> dict[str, Any]:
    """The combined table from one summary per training seed (as :func:`with_flies` returns them).

    Per (policy, world): ``mean``, ``se``, ``seeds`` (how many had the cell), ``per_seed`` (seed -> mean),
    ``episodes`` (per seed), ``flies`` (the same four over the per-seed "flies" means) and ``circled``
    (``mean`` and ``per_seed`` counts). Per policy: ``energy_wh_per_m`` and ``wobble_count`` with ``mean``,
    ``se``, ``seeds`` and ``per_seed``. Seeds are JSON keys, hence strings.
    """
    seeds = sorted(per_seed)
    policies: list[str] = []
    worlds: dict[str, list[str]] = {}
    for s in seeds:
        for policy, row in per_seed[s]["steps_until_collision"].items():
            if policy not in worlds:
                policies.append(policy)
                worlds[policy] = []
            worlds[policy] += [w for w in row if w not in worlds[policy]]
    table: dict[str, dict[str, Any]] = {}
    for policy in policies:
        for world in worlds[policy]:
            cells = {str(s): per_seed[s]["steps_until_collision"].get(policy, {}).get(world) for s in seeds}
            present = {s: c for s, c in cells.items() if c is not None}
            cell = _spread({s: float(c["mean"]) for s, c in present.items()})
            cell["episodes"] = max(int(c["episodes"]) for c in present.values())
            cell["flies"] = _spread({s: c["flies"]["mean"] for s, c in present.items() if "flies" in c})
            circled = {s: int(c["circled"]) for s, c in present.items() if "circled" in c}
            cell["circled"] = {"mean": mean_or_none(list(circled.values())), "per_seed": circled}
            table.setdefault(policy, {})[world] = cell
    energy: dict[str, Any] = {}
    wobble: dict[str, Any] = {}
    for policy in policies:
        if any(policy in per_seed[s].get("energy_wh_per_m", {}) for s in seeds):
            energy[policy] = _spread({str(s): per_seed[s]["energy_wh_per_m"].get(policy) for s in seeds})
            wobble[policy] = _spread({str(s): per_seed[s]["wobble_count"].get(policy) for s in seeds})
    return {"steps_until_collision": table, "energy_wh_per_m": energy, "wobble_count": wobble}


__all__ = ["across_seeds", "flies", "mean_or_none", "standard_error", "with_flies"]
