"""A training run's checkpoints: what they hold of the run (networks, optimiser, counters, curriculum,
generators, replay), writing them atomically, and resuming from one (the layout: :mod:`models.control.trainer`).

The formats, and the loaders that flying shares, are in :mod:`models.control.checkpoints`.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from models.control.checkpoints import (
    CHECKPOINT_FORMAT,
    FORMAT_VERSION,
    checkpoint_dirs,
    load_checkpoint,
    load_network_state,
    load_replay_state,
)
from models.control.curriculum import CurriculumState
from models.control.errors import CheckpointError
from models.control.learner import Learner
from models.control.networks import network_config_to_dict
from models.control.replay import ReplayBuffer
from models.control.train_config import RESUMABLE_CHANGES, TrainConfig


@dataclass
class Progress:
    """Counters that a checkpoint restores."""

    env_step: int = 0
    episode: int = 0
    next_checkpoint: int = 0
    curriculum: CurriculumState = field(default_factory=CurriculumState)


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """The run's numpy generator and torch's (CPU and CUDA) states, as a checkpoint holds them."""
    state: dict[str, Any] = {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}
    state["cuda"] = torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []
    return state


def restore_rng(rng: np.random.Generator, state: dict[str, Any]) -> None:
    """Put back what :func:`rng_state` recorded."""
    rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def save_checkpoint(run_dir: Path, config: TrainConfig, learner: Learner, replay: ReplayBuffer,
                    progress: Progress, rng: np.random.Generator, extra: dict[str, Any] | None = None) -> Path:
    """Write ``checkpoints/step_<env_step>/`` (``state.pt``, and ``replay.pt`` with ``checkpoint_replay``) into
    a temporary folder renamed into place, so a checkpoint is complete or absent; keep the newest
    ``keep_checkpoints``. ``extra`` (plain values) joins ``state.pt``'s keys (the actor trainer's ``actors``)."""
    root = run_dir / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    final = root / f"step_{progress.env_step:010d}"
    tmp = root / f".tmp_{final.name}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    state = {
        "format": CHECKPOINT_FORMAT,
        "version": FORMAT_VERSION,
        "algo": config.algo,
        "network_config": network_config_to_dict(learner.online.config),
        "train_config": config.to_dict(),
        "online": learner.online.state_dict(),
        "target": learner.target.state_dict(),
        "optimizer": learner.optimizer.state_dict(),
        "updates": learner.updates,
        "progress": {
            "env_step": progress.env_step,
            "episode": progress.episode,
            "next_checkpoint": progress.next_checkpoint,
            "curriculum": dataclasses.asdict(progress.curriculum),
        },
        "rng": rng_state(rng),
        "replay": "replay.pt" if config.checkpoint_replay else None,
    }
    if extra:
        state.update(extra)
    torch.save(state, tmp / "state.pt")
    if config.checkpoint_replay:
        torch.save(replay.state_dict(), tmp / "replay.pt")
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    for old in checkpoint_dirs(run_dir)[: -config.keep_checkpoints]:
        shutil.rmtree(old)
    return final


def config_changes(saved: dict[str, Any], config: TrainConfig) -> dict[str, tuple[Any, Any]]:
    """Fields where ``config`` differs from a checkpoint's ``train_config`` (fields the checkpoint predates
    count as their defaults): ``{name: (saved, now)}``."""
    try:
        before = TrainConfig.from_dict(saved).to_dict()
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"the checkpoint's train_config is not one this version reads: {exc}") from exc
    now = config.to_dict()
    return {k: (before.get(k), now[k]) for k in now if before.get(k) != now[k]}


def check_resumable(saved: dict[str, Any], config: TrainConfig, source: Path,
                    allowed: frozenset[str] = RESUMABLE_CHANGES) -> dict[str, tuple[Any, Any]]:
    """:func:`config_changes`, refused with a :class:`CheckpointError` when a field outside ``allowed`` changed."""
    changes = config_changes(saved, config)
    diff = [f"{k}: checkpoint {a!r} vs now {b!r}" for k, (a, b) in changes.items() if k not in allowed]
    if diff:
        raise CheckpointError(f"{source} was written by a run with another config; use a new run_dir or the same "
                              "config (only " + ", ".join(sorted(allowed)) + " may change). Differences: "
                              + "; ".join(diff))
    return changes


def init_source(init_from: Path) -> Path:
    """The checkpoint folder that ``init_from`` names (itself, or the newest of a run folder)."""
    if (init_from / "state.pt").is_file():
        return init_from
    found = checkpoint_dirs(init_from)
    if not found:
        raise CheckpointError(f"--init-from {init_from}: neither a checkpoint folder (with state.pt) nor a run "
                              "folder with checkpoints/step_*")
    return found[-1]


class Restored(NamedTuple):
    """What :func:`restore_checkpoint` put back besides the learner and the generator."""

    progress: Progress
    changes: dict[str, tuple[Any, Any]]
    """The config fields that differ from the checkpoint's (:func:`config_changes`)."""
    replay_restored: bool
    """The replay came from the checkpoint; False: it is refilled, and learning waits ``learning_starts``."""


def restore_checkpoint(source: Path, config: TrainConfig, learner: Learner, replay: ReplayBuffer,
                       rng: np.random.Generator, allowed: frozenset[str]) -> Restored:
    """Load the checkpoint folder ``source`` into ``learner``, ``replay`` and ``rng``, after checking that
    ``config`` differs from the checkpoint's only in ``allowed`` fields."""
    ckpt = load_checkpoint(source)
    changes = check_resumable(ckpt["train_config"], config, source, allowed)
    load_network_state(learner.online, ckpt["online"], str(source), ckpt["algo"])
    load_network_state(learner.target, ckpt["target"], str(source), ckpt["algo"])
    learner.optimizer.load_state_dict(ckpt["optimizer"])
    learner.updates = int(ckpt["updates"])
    p = ckpt["progress"]
    progress = Progress(int(p["env_step"]), int(p["episode"]), int(p["next_checkpoint"]),
                        CurriculumState(**p["curriculum"]))
    restore_rng(rng, ckpt["rng"])
    if ckpt["replay"] is not None:
        replay.load_state_dict(load_replay_state(source / str(ckpt["replay"])))
    return Restored(progress, changes, ckpt["replay"] is not None)
