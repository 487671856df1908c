"""What a training run leaves to read: its ``log.jsonl``, the learning-curve plot and the progress bar.

Kept apart from :mod:`models.control.trainer` so that reading and plotting runs (their cost, the learning
curves of finished runs) needs neither the simulator nor the learner.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm


class JsonlLog:
    """Append-only JSON-lines log; on resume, rows past the checkpoint's env step are dropped."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def truncate_after(self, env_step: int) -> None:
        """Keep the rows up to ``env_step`` (rewritten atomically, so a crash leaves the old log or the new)."""
        if not self.path.exists():
            return
        rows = [r for r in read_log(self.path) if int(r.get("env_step", 0)) <= env_step]
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
        os.replace(tmp, self.path)

    def write(self, row: dict[str, Any]) -> None:
        """Append one row (one line, keys in the order given)."""
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")


def read_log(path: Path) -> list[dict[str, Any]]:
    """Rows of a ``log.jsonl`` (a torn last line is skipped)."""
    rows = []
    for line in path.read_text().splitlines():
        with contextlib.suppress(json.JSONDecodeError):
            rows.append(json.loads(line))
    return rows


STARTS = ("config", "init", "resume")
"""Row kinds a training process writes when it starts: a new run, a new stage, a resume."""


def training_cost(rows: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """The hours a run's episodes took, from its log rows (pure): each process (a start, a stage, a resume) counts
    to its last kept ``episode`` row, so work lost at a stop and flown again counts once. ``cpu_h``: the processes'
    own CPU time (``cpu_s``, ``time.process_time``, all its threads), None where a process logged none (logs
    before 2026-12-21); ``wall_h``: the wall clock, which also counts time paused or shared with other work. A
    later stage's log starts with the earlier stage's rows, so its cost is both stages'."""
    wall = cpu = 0.0
    cpu_known = True
    last: dict[str, Any] | None = None
    for r in [*rows, {"kind": "config"}]:  # a start closes the process before it, and the end closes the last
        if r.get("kind") in STARTS:
            if last is not None:
                wall += float(last["wall_s"])
                cpu_known = cpu_known and last.get("cpu_s") is not None
                cpu += float(last.get("cpu_s") or 0.0)
            last = None
        elif r.get("kind") == "episode" and "wall_s" in r:
            last = r
    return {"wall_h": wall / 3600.0, "cpu_h": cpu / 3600.0 if cpu_known else None}


def plot_learning_curves(runs: Path | Sequence[Path], out: Path, smooth: int = 20) -> Path:
    """Steps until collision vs env steps for every run (a folder with ``log.jsonl``) under ``runs``.

    Evaluation means are drawn as lines with markers; the training episodes (epsilon-greedy) as a
    rolling mean of ``smooth`` episodes, thinner. One line per run, labelled ``algo (run)``.
    """
    import matplotlib  # deferred: 0.34 s of every reader of a log that plots nothing (measured 2026-12-20)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, after its use("Agg")

    logs = sorted(runs.rglob("log.jsonl")) if isinstance(runs, Path) else [Path(r) / "log.jsonl" for r in runs]
    fig, ax = plt.subplots(figsize=(8, 5))
    for i, log in enumerate(p for p in logs if p.exists()):
        rows = read_log(log)
        algo = next((r["config"]["algo"] for r in rows if r.get("kind") == "config"), "?")
        color = f"C{i % 10}"
        label = f"{algo} ({log.parent.name})"
        ev = [r for r in rows if r.get("kind") == "eval"]
        ep = [r for r in rows if r.get("kind") == "episode"]
        if ep:
            x = np.array([r["env_step"] for r in ep])
            y = np.array([r["steps"] for r in ep], dtype=float)
            c = np.concatenate([[0.0], np.cumsum(y)])
            lo = np.maximum(np.arange(len(y)) + 1 - smooth, 0)
            ys = (c[1:] - c[lo]) / (np.arange(len(y)) + 1 - lo)  # trailing mean of up to `smooth` episodes
            ax.plot(x, ys, color=color, lw=0.8, alpha=0.5, label=None if ev else f"{label}, training")
        if ev:
            ax.plot([r["env_step"] for r in ev], [r["mean_steps"] for r in ev], "o-", color=color, label=label)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("steps until collision")
    ax.set_title("Learning curves (evaluation on training worlds; thin: training episodes, rolling mean)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return out


@contextlib.contextmanager
def progress_bar(total: int, initial: int, desc: str, enabled: bool = True) -> Iterator[Any]:
    """A tqdm bar of env steps on stderr (closed however the run ends, so the terminal is left clean)."""
    bar = tqdm(total=total, initial=initial, file=sys.stderr, disable=not enabled, desc=desc, unit="step",
               dynamic_ncols=True)
    try:
        yield bar
    finally:
        bar.close()


__all__ = ["JsonlLog", "plot_learning_curves", "progress_bar", "read_log"]
