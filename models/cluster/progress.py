"""The driver's progress bar over a whole cluster: finished episodes, pairs or steps of every task, with the
rate and the ETA (tqdm's), on stderr."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from tqdm import tqdm

from models.cluster.errors import ClusterError

POLL_S = 5.0
"""How often a waiting driver looks whether the cluster still has CPUs."""
NO_CPUS_S = 60.0
"""How long a cluster may have no CPU at all (every node lost) before the run stops with one error line."""


def cluster_bar(total: int, unit: str, desc: str, enabled: bool = True, initial: int = 0) -> Any:
    """A bar counting ``unit`` (episode, pair, step) finished anywhere on the cluster."""
    return tqdm(total=total, initial=initial, unit=unit, desc=desc, file=sys.stderr, dynamic_ncols=True,
                disable=not enabled, smoothing=0.1)


def task_failure(err: BaseException) -> str:
    """One line for a failed task: the task's own error where Ray wraps one (a :class:`ClusterError` of a
    version or weights check reads as it was raised), else the first line of what Ray says (a worker that died)."""
    cause = getattr(err, "cause", None)
    source = cause if isinstance(cause, BaseException) else err
    lines = str(source).strip().splitlines()
    return lines[0] if lines else type(source).__name__


def wait_one(ray: Any, refs: Sequence[Any], poll_s: float = POLL_S, no_cpus_s: float = NO_CPUS_S,
             clock: Callable[[], float] = time.monotonic) -> list[Any]:
    """``ray.wait(refs, num_returns=1)`` that never waits for ever: Ray retries a dead worker's task, but a cluster
    that has lost every node would leave it pending for good. After ``no_cpus_s`` without any CPU it stops
    with one line (what finished is kept: run the same command again)."""
    without_cpus_since: float | None = None
    while True:
        ready, _ = ray.wait(list(refs), num_returns=1, timeout=poll_s)
        if ready:
            return list(ready)
        if ray.cluster_resources().get("CPU", 0) > 0:
            without_cpus_since = None
            continue
        now = clock()
        without_cpus_since = now if without_cpus_since is None else without_cpus_since
        if now - without_cpus_since >= no_cpus_s:
            raise ClusterError(f"the Ray cluster has had no CPU for {no_cpus_s:g} s (every node lost): stopped; "
                               "what finished is kept, run the same command again to resume")
