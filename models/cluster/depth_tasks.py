"""``uav-oa dataset depth --ray`` and ``uav-oa depth evaluate --ray``.

The export: a split's worlds (cut into runs of at most :data:`PAIRS_PER_TASK` views) as Ray
tasks, rendered by :func:`models.depth.export.world_views_of`, the local export's own code, and written by the
driver through the same :class:`~models.depth.dataset.SplitWriter` in the split's order, so the shards are byte for
byte a local export's (and the manifest too, but for ``elapsed_s``). A run stopped half-way resumes either way
(the writer's ``progress.json``). View ``k`` of a world depends on the seed, the split, the world and ``k`` alone,
so a task starting at view ``k`` replays the viewpoints before it unrendered and renders the same pairs.

The evaluation: each :func:`models.depth.evaluate.score` call (a table row, a test world, ``all``) is a task, on the
split and the checkpoint the driver put in the object store once; the report is the local one's (with the default
``--threads 1``, which is what every task runs with)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from models.cluster.errors import ClusterError
from models.cluster.eval_tasks import TaskCheck, _weights_file, check_version, check_weights, weights_id
from models.cluster.progress import cluster_bar, task_failure, wait_one
from models.cluster.session import RayOptions, import_ray, one_thread_per_task, package_version, ray_session
from models.depth.dataset import SplitWriter
from models.depth.evaluate import EvalConfig as DepthEvalConfig
from models.depth.evaluate import ScoreJob
from models.depth.export import ExportConfig, SplitSpec, world_views_of, write_view
from models.depth.views import View

PAIRS_PER_TASK = 250
"""A task renders at most this many views (its result, ~130 kB a pair at 128 px, travels through the store)."""
IN_FLIGHT_PER_CPU = 2
"""Tasks submitted ahead per cluster CPU: the driver holds at most this many results waiting for their turn."""


def view_tasks(worlds: int, per_world: int, start: int, chunk: int = PAIRS_PER_TASK) -> list[tuple[int, int, int]]:
    """``(world index, first view, end view)`` of the pairs after the split's first ``start``, in the split's order
    (pure)."""
    tasks = []
    for wi in range(worlds):
        first = max(0, start - wi * per_world)
        for a in range(first, per_world, max(1, chunk)):
            tasks.append((wi, a, min(per_world, a + chunk)))
    return tasks


def render_task(cfg: ExportConfig, spec: SplitSpec, wi: int, start: int, stop: int,
                check: TaskCheck) -> tuple[int, list[View]]:
    """Views ``start .. stop-1`` of world ``wi`` in this worker: ``(pid, views)``."""
    one_thread_per_task()
    check_version(check, package_version())
    return os.getpid(), list(world_views_of(cfg, spec, wi, start, stop))


class RaySplitRunner:
    """Renders a split's pairs on the Ray this process is connected to (:class:`models.depth.export.SplitRunner`);
    ``pids`` counts the pairs per worker process."""

    def __init__(self, progress: bool = True, check: TaskCheck | None = None, chunk: int = PAIRS_PER_TASK) -> None:
        self.ray = import_ray()
        if not self.ray.is_initialized():
            raise ClusterError("RaySplitRunner needs a connected Ray (models.cluster.session.ray_session)")
        self.progress, self.chunk = progress, chunk
        self.check = check or TaskCheck(package_version())
        self.pids: dict[int, int] = {}
        self._render = self.ray.remote(num_cpus=1, max_retries=2, retry_exceptions=False)(render_task)

    def export_split(self, cfg: ExportConfig, spec: SplitSpec, writer: SplitWriter, start: int, bar: Any) -> None:
        ahead = max(2, IN_FLIGHT_PER_CPU * int(self.ray.cluster_resources().get("CPU", 1)))
        queue: list[tuple[Any, int, int]] = []  # (ref, world index, pairs), in the split's order
        counted: set[Any] = set()
        todo = iter(view_tasks(len(spec.worlds), spec.per_world, start, self.chunk))

        def submit() -> None:
            while len(queue) < ahead:
                task = next(todo, None)
                if task is None:
                    return
                wi, a, b = task
                queue.append((self._render.remote(cfg, spec, wi, a, b, self.check), wi, b - a))

        submit()
        try:
            while queue:
                ref, wi, _ = queue[0]
                while ref not in counted:  # the bar counts every finished task, in whatever order they finish
                    ready = wait_one(self.ray, [r for r, _, _ in queue if r not in counted])
                    for r in ready:
                        counted.add(r)
                        bar.update(next(n for x, _, n in queue if x == r))
                queue.pop(0)
                counted.discard(ref)
                try:
                    pid, views = self.ray.get(ref)
                except self.ray.exceptions.RayError as err:
                    raise ClusterError(f"a Ray task failed: {task_failure(err)} (the shards written so far are "
                                       "kept; run again to resume)") from err
                self.pids[pid] = self.pids.get(pid, 0) + len(views)
                for view in views:
                    write_view(writer, wi, view)
                submit()
        finally:
            for r, _, _ in queue:
                self.ray.cancel(r)


# ---- depth evaluate --ray -----------------------------------------------------------------------------------

_MODELS: dict[str, Any] = {}
"""A worker's loaded networks, by the checkpoint's content hash."""


def score_task(cfg: DepthEvalConfig, job: ScoreJob, split: Any, model: tuple[str, list[Any]],
               check: TaskCheck) -> tuple[int, dict[str, Any]]:
    """One scoring job of ``depth evaluate`` in this worker: ``(pid, result)``; ``split`` is the whole split from
    the object store, ``model`` the checkpoint's ``(hash, [ref])``."""
    # deferred: models.depth.evaluate imports this module for --ray (a cycle at the top), and torch loads only
    # in the worker that scores
    import torch

    from models.depth.evaluate import _load_model, score

    one_thread_per_task()
    torch.set_num_threads(cfg.threads)
    check_version(check, package_version())
    digest, ref = model
    if digest not in _MODELS:
        path = _weights_file(ref, digest)
        check_weights("depth", check.weights.get(job.model, digest), weights_id(path.read_bytes()))
        _MODELS[digest] = _load_model(str(path))
    return os.getpid(), score(_MODELS[digest], split, job, cfg.batch)


class RayScorer:
    """Scores ``depth evaluate``'s jobs on the Ray this process is connected to
    (:class:`models.depth.evaluate.Scorer`): each split and each checkpoint goes to the object store once, each job
    is a task, the results come back in the jobs' order. ``pids`` counts the jobs per worker process."""

    def __init__(self, progress: bool = True, check: TaskCheck | None = None) -> None:
        self.ray = import_ray()
        if not self.ray.is_initialized():
            raise ClusterError("RayScorer needs a connected Ray (models.cluster.session.ray_session)")
        self.progress, self.check = progress, check
        self.pids: dict[int, int] = {}
        self._score = self.ray.remote(num_cpus=1, max_retries=2, retry_exceptions=False)(score_task)

    def score(self, cfg: DepthEvalConfig, jobs: Sequence[ScoreJob],
              splits: Mapping[str, Any]) -> list[dict[str, Any]]:
        split_refs = {name: self.ray.put(split) for name, split in splits.items() if any(j.split == name for j in jobs)}
        models: dict[str, tuple[str, list[Any]]] = {}
        for job in jobs:
            if job.model not in models:
                blob = Path(job.model).read_bytes()
                models[job.model] = (weights_id(blob), [self.ray.put(blob)])
        check = self.check or TaskCheck(package_version(), {m: d for m, (d, _) in models.items()})
        refs = [self._score.remote(cfg, job, split_refs[job.split], models[job.model], check) for job in jobs]
        bar = cluster_bar(sum(_pairs(splits[j.split], j) for j in jobs), "pair", "depth evaluate on Ray",
                          self.progress)
        results: dict[Any, dict[str, Any]] = {}
        try:
            pending = list(refs)
            while pending:
                ready = wait_one(self.ray, pending)
                pending = [r for r in pending if r not in ready]
                for ref in ready:
                    try:
                        pid, result = self.ray.get(ref)
                    except self.ray.exceptions.RayError as err:
                        raise ClusterError(f"a Ray task failed: {task_failure(err)}") from err
                    self.pids[pid] = self.pids.get(pid, 0) + 1
                    results[ref] = result
                    bar.update(result.get("n_images", 0))
        finally:
            bar.close()
        return [results[ref] for ref in refs]


def _pairs(split: Any, job: ScoreJob) -> int:
    return len(split.rgb) if job.world is None else int((split.world == job.world).sum())


@contextmanager
def scorer(options: RayOptions, progress: bool = True) -> Iterator[RayScorer]:
    """A scorer on the cluster of ``options`` (joined, or a local Ray started) for the block."""
    with ray_session(options) as info:
        print(f"depth evaluate: on Ray {info.ray_version} at {info.address}, {info.cpus} CPUs", file=sys.stderr)
        yield RayScorer(progress=progress)


@contextmanager
def split_runner(options: RayOptions, progress: bool = True) -> Iterator[RaySplitRunner]:
    """A runner on the cluster of ``options`` (joined, or a local Ray started) for the block."""
    with ray_session(options) as info:
        print(f"depth data: on Ray {info.ray_version} at {info.address}, {info.cpus} CPUs", file=sys.stderr)
        yield RaySplitRunner(progress=progress)
