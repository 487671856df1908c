"""``uav-oa eval --ray``: the evaluation's episodes as Ray tasks, written back into the same (policy, world) shards
in episode order, so the shards and ``control_eval*.json`` are byte for byte those of a run on one machine.

* A task flies episodes of one (policy, world) with :class:`models.evaluation.run.EpisodeFlyer`, the local loop's
  own per-episode code; a worker builds the world and the agent itself, once per (policy, world), and keeps them
  for its next tasks. Every episode resets from its own seed, so where it flies does not change it; the random
  policy draws its actions from one generator across a shard's episodes
  (:data:`~models.evaluation.run.RNG_ACROSS_EPISODES`), so its shard's episodes fly in order in one task.
* The driver reassembles: each returned episode waits until the ones before it are in, then the shard's partial
  file grows by it (:mod:`models.evaluation.episodes`), and the shard is written when it is whole. A run stopped
  on Ray resumes on one machine after the last finished episode, and the other way round.
* Weights go to the object store once per file (``ray.put`` of its bytes); a worker writes them to its temporary
  folder once, by content hash. Every task checks that its uav-oa version and the hash of the weights it loaded are
  the driver's (:class:`TaskCheck`) and refuses to fly otherwise: one :class:`ClusterError` line on the driver.
* A task that fails, or a worker that dies past Ray's retries, ends the run with one error line; what finished
  stays in the partial files and nothing half-flown is written as a shard.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from models.cluster.errors import ClusterError
from models.cluster.progress import cluster_bar, task_failure, wait_one
from models.cluster.session import RayOptions, import_ray, one_thread_per_task, package_version, ray_session
from models.evaluation.episodes import EpisodeRecord, InOrder
from models.evaluation.paper import BASELINES
from models.evaluation.results import EnergyShard, Fingerprint
from models.evaluation.run import (
    RNG_ACROSS_EPISODES,
    EpisodeFlyer,
    EvalConfig,
    ShardTodo,
    energy_shard,
)
from models.shipped import DEPTH_NAME, shipped_weights

TASK_RETRIES = 2
"""Ray re-runs a task whose worker died this many times before the run fails (an episode is deterministic)."""


@dataclass(frozen=True)
class TaskCheck:
    """What every task must share with the driver: the uav-oa version and, per weights file, its content hash."""

    version: str
    weights: Mapping[str, str | None] = field(default_factory=dict)
    """Per policy (and ``depth`` on predicted depth), the hash the driver flies (:func:`weights_id`)."""


def weights_id(blob: bytes) -> str:
    """A weights file's content hash, as :func:`models.evaluation.run.fingerprint` keeps it (pure)."""
    return hashlib.sha256(blob).hexdigest()[:16]


def check_version(check: TaskCheck, mine: str) -> None:
    """Refuse a task whose uav-oa is not the driver's (pure)."""
    if mine != check.version:
        raise ClusterError(f"a Ray worker (pid {os.getpid()}) runs uav-oa {mine}, the driver {check.version}: "
                           "install the same version on every node, or pass its code with --ray-runtime-env")


def check_weights(what: str, expected: str | None, got: str) -> None:
    """Refuse weights whose hash is not the driver's (pure)."""
    if expected is not None and got != expected:
        raise ClusterError(f"a Ray worker (pid {os.getpid()}) loaded {what} weights {got}, the driver flies "
                           f"{expected}: refusing to fly other weights")


def episode_tasks(todo: Sequence[tuple[str, int, int]], chunk: int = 1) -> list[tuple[int, list[int]]]:
    """The tasks of shards ``(policy, kept, total)``: ``(shard index, episode indices)``, shard by shard in order;
    a shard of a policy in :data:`RNG_ACROSS_EPISODES` is one task (pure)."""
    tasks: list[tuple[int, list[int]]] = []
    for k, (policy, kept, total) in enumerate(todo):
        rest = list(range(kept, total))
        if not rest:
            continue
        step = len(rest) if policy in RNG_ACROSS_EPISODES else max(1, chunk)
        tasks.extend((k, rest[i:i + step]) for i in range(0, len(rest), step))
    return tasks


# ---- in the worker ------------------------------------------------------------------------------------------

_FLYERS: dict[tuple[Any, ...], EpisodeFlyer] = {}
"""A worker's agents and worlds, by (policy, world, weights, config): built by its first task, kept for the next."""


def _weights_file(blob_ref: list[Any], digest: str) -> Path:
    """The weights of hash ``digest`` as a file in this worker's temporary folder (fetched once)."""
    folder = Path(tempfile.gettempdir()) / "uav-oa-ray-weights"
    path = folder / f"{digest}.pt"
    if not path.is_file():
        blob = import_ray().get(blob_ref[0])
        got = weights_id(blob)
        if got != digest:
            raise ClusterError(f"the object store handed weights {got} for {digest}")
        folder.mkdir(parents=True, exist_ok=True)
        tmp = folder / f".{digest}.{os.getpid()}.tmp"
        tmp.write_bytes(blob)
        os.replace(tmp, path)
    return path


def _worker_config(cfg: EvalConfig, policy: str, blobs: Mapping[str, tuple[str, list[Any]]],
                   check: TaskCheck) -> EvalConfig:
    """``cfg`` on this worker: the weights from the object store, hash-checked; no progress bars."""
    check_version(check, package_version())
    checkpoints: dict[str, Path] = {}
    depth = cfg.depth_checkpoint
    for what, (digest, ref) in blobs.items():
        path = _weights_file(ref, digest)
        check_weights(what, check.weights.get(what), weights_id(path.read_bytes()))
        if what == "depth":
            depth = path
        else:
            checkpoints[what] = path
    return dataclasses.replace(cfg, checkpoints=checkpoints, depth_checkpoint=depth, progress=False)


def fly_task(cfg: EvalConfig, policy: str, world: str, indices: Sequence[int], kept: Sequence[EpisodeRecord],
             blobs: Mapping[str, tuple[str, list[Any]]],
             check: TaskCheck) -> tuple[int, list[tuple[int, EpisodeRecord]]]:
    """Episodes ``indices`` of (policy, world) in this worker: ``(pid, [(index, record)])``. ``kept``: the
    shard's episodes before ``indices[0]``, for a policy whose episodes depend on the ones before."""
    one_thread_per_task()
    wcfg = _worker_config(cfg, policy, blobs, check)
    if policy in RNG_ACROSS_EPISODES:
        flyer = EpisodeFlyer(policy, world, wcfg)  # its generator starts at the shard's start: never reused
        try:
            flyer.skip(kept)
            return os.getpid(), [(i, flyer.fly(i)) for i in indices]
        finally:
            flyer.close()
    key = (policy, world, tuple(sorted((k, v[0]) for k, v in blobs.items())), repr(wcfg))
    if key not in _FLYERS:
        _FLYERS[key] = EpisodeFlyer(policy, world, wcfg)
    kept_flyer = _FLYERS[key]
    return os.getpid(), [(i, kept_flyer.fly(i)) for i in indices]


def energy_task(cfg: EvalConfig, policy: str, weights: Fingerprint, blobs: Mapping[str, tuple[str, list[Any]]],
                check: TaskCheck) -> tuple[int, EnergyShard]:
    """One policy's energy-hallway shard in this worker: ``(pid, shard)``."""
    one_thread_per_task()
    return os.getpid(), energy_shard(policy, _worker_config(cfg, policy, blobs, check), weights)


# ---- on the driver ------------------------------------------------------------------------------------------


class RayShardRunner:
    """Flies :func:`models.evaluation.run.fly_shards`' missing shards on the Ray this process is connected to
    (:class:`models.evaluation.run.ShardRunner`). ``pids`` counts the episodes per worker process."""

    def __init__(self, progress: bool = True, check: TaskCheck | None = None, chunk: int = 1) -> None:
        self.ray = import_ray()
        if not self.ray.is_initialized():
            raise ClusterError("RayShardRunner needs a connected Ray (models.cluster.session.ray_session)")
        self.progress, self.chunk = progress, chunk
        self.check = check
        self.pids: dict[int, int] = {}
        self._blobs: dict[str, tuple[str, list[Any]]] = {}
        opts = {"num_cpus": 1, "max_retries": TASK_RETRIES, "retry_exceptions": False}
        self._fly = self.ray.remote(**opts)(fly_task)
        self._energy = self.ray.remote(**opts)(energy_task)

    def _blob(self, key: str, path: Path) -> tuple[str, list[Any]]:
        """A weights file in the object store, once: ``(hash, [ref])`` (the list keeps Ray from fetching it into
        every task; a worker fetches it once)."""
        if key not in self._blobs:
            if not path.is_file():
                raise FileNotFoundError(f"eval --ray: no weights at {path}")
            blob = path.read_bytes()
            self._blobs[key] = (weights_id(blob), [self.ray.put(blob)])
        return self._blobs[key]

    def _policy_blobs(self, cfg: EvalConfig, policy: str) -> dict[str, tuple[str, list[Any]]]:
        blobs: dict[str, tuple[str, list[Any]]] = {}
        if policy not in BASELINES:
            path = cfg.checkpoints.get(policy) or shipped_weights(policy)
            blobs[policy] = self._blob(str(path), path)
        if cfg.predicted_depth:
            path = cfg.depth_checkpoint or shipped_weights(DEPTH_NAME)
            blobs["depth"] = self._blob(str(path), path)
        return blobs

    def _check(self, cfg: EvalConfig, policies: Sequence[str]) -> TaskCheck:
        if self.check is not None:
            return self.check
        expected: dict[str, str | None] = {}
        for policy in policies:
            for what, (digest, _) in self._policy_blobs(cfg, policy).items():
                expected[what] = digest
        return TaskCheck(package_version(), expected)

    def _get(self, ref: Any) -> Any:
        try:
            return self.ray.get(ref)
        except self.ray.exceptions.RayError as err:
            raise ClusterError(f"a Ray task failed: {task_failure(err)} (finished episodes are kept; run again "
                               "to resume)") from err

    def steps_shards(self, cfg: EvalConfig, todo: Sequence[ShardTodo], label: str) -> None:
        check = self._check(cfg, sorted({t.policy for t in todo}))
        tasks = episode_tasks([(t.policy, len(t.records), cfg.episodes) for t in todo], self.chunk)
        order = [InOrder(len(t.records), cfg.episodes) for t in todo]
        pending: dict[Any, int] = {}
        for k, indices in tasks:
            t = todo[k]
            kept = t.records if t.policy in RNG_ACROSS_EPISODES else []
            ref = self._fly.remote(cfg, t.policy, t.world, indices, kept, self._policy_blobs(cfg, t.policy), check)
            pending[ref] = k
        total = len(todo) * cfg.episodes
        bar = cluster_bar(total, "episode", f"eval{label} on Ray", self.progress,
                          initial=sum(len(t.records) for t in todo))
        try:
            while pending:
                ready = wait_one(self.ray, list(pending))
                for ref in ready:
                    k = pending.pop(ref)
                    pid, results = self._get(ref)
                    self.pids[pid] = self.pids.get(pid, 0) + len(results)
                    for index, record in results:
                        todo[k].add(order[k].add(index, record), cfg)
                    if order[k].done:
                        todo[k].finish(cfg)
                    bar.update(len(results))
        finally:
            bar.close()
            for ref in pending:
                self.ray.cancel(ref)

    def energy_shards(self, cfg: EvalConfig, policies: Sequence[str],
                      prints: Mapping[str, Fingerprint]) -> dict[str, EnergyShard]:
        check = self._check(cfg, policies)
        refs = {p: self._energy.remote(cfg, p, prints[p], self._policy_blobs(cfg, p), check) for p in policies}
        out: dict[str, EnergyShard] = {}
        bar = cluster_bar(len(policies) * cfg.energy_episodes, "episode", "energy on Ray", self.progress)
        try:
            for policy, ref in refs.items():
                pid, shard = self._get(ref)
                self.pids[pid] = self.pids.get(pid, 0) + len(shard.runs)
                out[policy] = shard
                bar.update(cfg.energy_episodes)
        finally:
            bar.close()
        return out


@contextmanager
def ray_runner(options: RayOptions, progress: bool = True) -> Iterator[RayShardRunner]:
    """A runner on the cluster of ``options`` (joined, or a local Ray started) for the block."""
    with ray_session(options) as info:
        print(f"eval: on Ray {info.ray_version} at {info.address}, {info.cpus} CPUs", file=sys.stderr)
        yield RayShardRunner(progress=progress)
