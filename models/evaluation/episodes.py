"""One evaluation episode as a record, and a (policy, world) shard that is half flown.

The steps shard of :mod:`models.evaluation.run` is written when all its episodes are flown; until then its
finished episodes, in episode order, are kept beside it in ``<policy>__<world>.partial.json``
(:func:`write_partial`), so an evaluation stopped in the middle of a shard, on this machine or on a Ray
cluster (:mod:`models.cluster.eval_tasks`), resumes after the last finished episode either way. A partial
file is never a shard: :func:`models.evaluation.run.fly_shards` reads only the complete ``.json`` as done,
and a partial file of other weights, other start poses or other code (:mod:`models.evaluation.source`) is flown
again from its first episode.

Everything here is pure but for the file reading and writing (and :func:`models.evaluation.source.source_id`,
which hashes this code's files once per process).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from models.evaluation.results import Fingerprint
from models.evaluation.source import partial_fingerprint
from sim.episodes import EpisodeResult

EpisodeRecord = dict[str, Any]
"""One episode as its shard's lists hold it: ``steps``, ``collided``, ``distance_m``, ``reach_m``,
``straight_fraction`` (rounded as the shard writes them)."""
RECORD_KEYS = ("steps", "collided", "distance_m", "reach_m", "straight_fraction")
PARTIAL_SUFFIX = ".partial.json"


def episode_record(result: EpisodeResult) -> EpisodeRecord:
    """The figures of one flown episode that its shard keeps (pure)."""
    return {"steps": result.steps, "collided": result.collided, "distance_m": round(result.distance_m, 3),
            "reach_m": round(result.reach_m, 3), "straight_fraction": round(result.straight_fraction, 4)}


def partial_path(shard: Path) -> Path:
    """``<policy>__<world>.partial.json`` beside ``<policy>__<world>.json`` (pure)."""
    return shard.with_name(shard.stem + PARTIAL_SUFFIX)


def partial_dict(policy: str, world: str, seed: int, first_episode_seed: int, weights: Fingerprint,
                 records: Sequence[EpisodeRecord], code: str | None = None) -> dict[str, Any]:
    """The partial file's JSON object: ``weights`` (the shard's fingerprint) recorded with the code that flew the
    ``records`` (None: this code; see :mod:`models.evaluation.source`)."""
    return {"policy": policy, "world": world, "seed": seed, "first_episode_seed": first_episode_seed,
            "fingerprint": partial_fingerprint(weights, code), "episodes": [dict(r) for r in records]}


def kept_records(data: Mapping[str, Any], policy: str, world: str, first_episode_seed: int,
                 weights: Fingerprint, episodes: int, code: str | None = None) -> list[EpisodeRecord] | None:
    """The finished episodes a partial file's ``data`` may keep: its records, at most ``episodes`` of them, when it
    is of this policy, world, start poses, weights and code (None: this code); None when it is of something
    else."""
    if (data.get("policy"), data.get("world")) != (policy, world):
        return None
    if (data.get("first_episode_seed") != first_episode_seed
            or data.get("fingerprint") != partial_fingerprint(weights, code)):
        return None
    records = data.get("episodes")
    if not isinstance(records, list):
        return None
    kept: list[EpisodeRecord] = []
    for r in records[:episodes]:
        if not isinstance(r, dict) or any(k not in r for k in RECORD_KEYS):
            break  # a damaged record and everything after it are flown again
        kept.append({k: r[k] for k in RECORD_KEYS})
    return kept


def read_partial(shard: Path, policy: str, world: str, first_episode_seed: int, weights: Fingerprint,
                 episodes: int) -> list[EpisodeRecord]:
    """The finished episodes of ``shard``'s partial file ([] when there is none or it cannot be kept: of other
    weights, start poses or code)."""
    path = partial_path(shard)
    if not path.is_file():
        return []
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        print(f"eval: {path} is unreadable ({exc}); flying its episodes again", file=sys.stderr)
        return []
    kept = kept_records(data, policy, world, first_episode_seed, weights, episodes) if isinstance(data, dict) else None
    if kept is None:
        print(f"eval: {path.name} was flown with other weights, start poses or code; flying its episodes again",
              file=sys.stderr)
        return []
    return kept


def write_partial(shard: Path, obj: Mapping[str, Any]) -> None:
    """The partial file, atomically (a reader sees the old one or the new one, never half of one)."""
    path = partial_path(shard)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj))
    os.replace(tmp, path)


def columns(records: Sequence[EpisodeRecord]) -> dict[str, list[Any]]:
    """The shard's per-episode lists from the records, in episode order (pure)."""
    return {k: [r[k] for r in records] for k in RECORD_KEYS}


class InOrder:
    """Episode records of one shard arriving in any order, handed on in episode order (pure).

    ``start`` records are already kept; :meth:`add` takes episode ``index`` and returns the records that are now
    next in line (possibly none, possibly several)."""

    def __init__(self, start: int, total: int) -> None:
        self.next = start
        self.total = total
        self._waiting: dict[int, EpisodeRecord] = {}

    def add(self, index: int, record: EpisodeRecord) -> list[EpisodeRecord]:
        if not self.next <= index < self.total or index in self._waiting:
            raise ValueError(f"episode {index} is not awaited (next {self.next}, total {self.total})")
        self._waiting[index] = record
        ready = []
        while self.next in self._waiting:
            ready.append(self._waiting.pop(self.next))
            self.next += 1
        return ready

    @property
    def done(self) -> bool:
        return self.next >= self.total
