"""What ``uav-oa eval`` measures, as typed values: a shard's episodes (:class:`StepsShard`, :class:`EnergyShard`, as
their files hold them), a cell of the table and the table itself (:class:`StepsCell`, :class:`EvalSummary`, as
``control_eval*.json`` holds them), and the pure counts of the episodes that circled. Each ``as_dict`` keeps its
file's keys in their order, so a value read back writes the same bytes."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

Fingerprint = dict[str, str | None]
"""A shard's weights hashes: ``{"weights": ..., "depth_weights": ...}``
(:func:`models.evaluation.run.fingerprint`)."""


@dataclass(frozen=True)
class StepsShard:
    """The episodes of one (policy, world), as its shard file holds them (keys in this order). Shards of
    older runs lack the per-episode flight figures and ``first_episode_seed``: None here, and left out of
    :meth:`as_dict` again, so a shard read back writes the same JSON."""

    policy: str
    world: str
    steps: list[int]
    collided: list[bool]
    distance_m: list[float] | None
    reach_m: list[float] | None
    """Per episode, the farthest the drone got from its start (m)."""
    straight_fraction: list[float] | None
    seed: int
    first_episode_seed: int | None
    noise: bool
    fingerprint: Fingerprint | None

    def as_dict(self) -> dict[str, Any]:
        """The shard's JSON object."""
        d: dict[str, Any] = {"policy": self.policy, "world": self.world, "steps": self.steps,
                             "collided": self.collided}
        _put_present(d, distance_m=self.distance_m, reach_m=self.reach_m, straight_fraction=self.straight_fraction)
        d["seed"] = self.seed
        _put_present(d, first_episode_seed=self.first_episode_seed)
        d["noise"] = self.noise
        _put_present(d, fingerprint=self.fingerprint)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> StepsShard:
        """A shard's JSON object (KeyError when a key every shard has is missing)."""
        return cls(d["policy"], d["world"], list(d["steps"]), list(d["collided"]), d.get("distance_m"),
                   d.get("reach_m"), d.get("straight_fraction"), d["seed"], d.get("first_episode_seed"),
                   d["noise"], d.get("fingerprint"))


@dataclass(frozen=True)
class EnergyRun:
    """One flight of the energy hallway (:mod:`flight.metrics`)."""

    reached_goal: bool
    energy_wh: float | None
    wh_per_m: float | None
    """None when the energy or the distance is too small to divide."""
    wobble_count: int
    path_m: float
    steps: int
    path: list[list[float]]
    """The flown (x, y) points, the start's first (m, 3 decimals)."""

    def as_dict(self) -> dict[str, Any]:
        return {"reached_goal": self.reached_goal, "energy_wh": self.energy_wh, "wh_per_m": self.wh_per_m,
                "wobble_count": self.wobble_count, "path_m": self.path_m, "steps": self.steps, "path": self.path}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EnergyRun:
        return cls(d["reached_goal"], d["energy_wh"], d["wh_per_m"], d["wobble_count"], d["path_m"], d["steps"],
                   d["path"])


@dataclass(frozen=True)
class EnergyShard:
    """One policy's energy-hallway runs, as its shard file holds them (older ones lack ``first_episode_seed``)."""

    policy: str
    runs: list[EnergyRun]
    first_episode_seed: int | None
    fingerprint: Fingerprint | None

    def as_dict(self) -> dict[str, Any]:
        """The shard's JSON object."""
        d: dict[str, Any] = {"policy": self.policy, "runs": [r.as_dict() for r in self.runs]}
        _put_present(d, first_episode_seed=self.first_episode_seed, fingerprint=self.fingerprint)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EnergyShard:
        return cls(d["policy"], [EnergyRun.from_dict(r) for r in d["runs"]], d.get("first_episode_seed"),
                   d.get("fingerprint"))


class Flies(NamedTuple):
    """The episodes of a cell that did not circle (:func:`flies`)."""

    mean: float | None
    """Their mean steps; None when every episode circled."""
    episodes: int
    circled: int


@dataclass(frozen=True)
class StepsCell:
    """One (policy, world) of the table: steps until collision over its episodes, and how they flew (the flight
    figures are None for shards of older runs, and then left out of the JSON)."""

    mean: float
    std: float
    episodes: int
    truncated: int
    """Episodes that reached the step limit."""
    distance_m: float | None = None
    reach_m: float | None = None
    straight_fraction: float | None = None
    circled: int | None = None
    """Episodes that lasted the step limit without leaving a :data:`CIRCLE_REACH_M` disc around the start."""
    flies: Flies | None = None
    """Set by :func:`models.evaluation.across_seeds.with_flies` (``eval --seeds``); written as ``mean`` and
    ``episodes``."""

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"mean": self.mean, "std": self.std, "episodes": self.episodes, "truncated": self.truncated}
        _put_present(d, distance_m=self.distance_m, reach_m=self.reach_m, straight_fraction=self.straight_fraction,
                     circled=self.circled)
        if self.flies is not None:
            d["flies"] = {"mean": self.flies.mean, "episodes": self.flies.episodes}
        return d


@dataclass(frozen=True)
class EvalSummary:
    """What ``uav-oa eval`` reports: ``control_eval*.json`` is :meth:`as_dict` (the module docstring's contract)."""

    steps_until_collision: dict[str, dict[str, StepsCell]]
    """policy -> world -> cell, in the order flown."""
    energy_wh_per_m: dict[str, float | None]
    """Mean Wh/m over the hallway runs that reached the goal; None when none did."""
    wobble_count: dict[str, float | None]
    seed: int
    noise: bool
    """The paper's depth noise was applied (never on predicted depth)."""
    depth: str
    """:func:`models.evaluation.run.depth_tag`."""
    episodes: int
    max_episode_steps: int

    def as_dict(self) -> dict[str, Any]:
        return {"steps_until_collision": {policy: {world: cell.as_dict() for world, cell in row.items()}
                                          for policy, row in self.steps_until_collision.items()},
                "energy_wh_per_m": self.energy_wh_per_m, "wobble_count": self.wobble_count, "seed": self.seed,
                "noise": self.noise, "depth": self.depth, "episodes": self.episodes,
                "max_episode_steps": self.max_episode_steps}


def _put_present(d: dict[str, Any], **values: Any) -> None:
    """Add the ``values`` that are not None to ``d``, in order: keys that files of older runs lack stay absent."""
    d.update((k, v) for k, v in values.items() if v is not None)


CIRCLE_REACH_M = 3.0
"""An episode that lasts to the step limit without ever getting this far from its start circled on the spot."""


def circled_episodes(steps: Sequence[int], reach_m: Sequence[float], max_steps: int) -> int:
    """Episodes that reached the step limit without leaving a :data:`CIRCLE_REACH_M` disc around the start:
    they count as surviving by the paper's measure but avoided nothing (pure)."""
    return sum(1 for n, r in zip(steps, reach_m, strict=True) if n >= max_steps and r < CIRCLE_REACH_M)


def flies(steps: Sequence[int], reach_m: Sequence[float], max_steps: int) -> Flies:
    """The episodes that did not circle: their mean steps (None when every episode circled), their count, and
    how many circled (lasted ``max_steps`` without getting :data:`CIRCLE_REACH_M` from the start; pure)."""
    flown = [n for n, r in zip(steps, reach_m, strict=True) if not (n >= max_steps and r < CIRCLE_REACH_M)]
    return Flies(sum(flown) / len(flown) if flown else None, len(flown), len(steps) - len(flown))
