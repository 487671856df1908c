"""The actor trainer against today's single-process trainer, measured in one call (``uav-oa bench ray`` reads it).

Both train the paper-sized DARQN from scratch on the same config and seed at the same replay ratio (4 env steps
per update, the default), with learning from ``env_steps // 5`` on, episodes of at most 300 steps, the stall
rule at 50 steps (so an untrained network's circling ends), no evaluation and no replay in the checkpoint, the
learner at one torch thread. ``single`` is :func:`models.control.trainer.train`, timed over the whole call;
``actors2`` is :func:`models.cluster.actor_training.train_with_actors` with 2 actors on the Ray this process is
connected to (else a local one with 2 CPUs, not timed), timed from the moment both actors have reported once
(their start-up, ~5 s of imports, is left out) to the end. Env steps count steps of finished episodes (what the
replay received); updates are the learner's.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from models.cluster.actor_ladder import updates_owed
from models.cluster.actor_training import ActorOptions, train_with_actors
from models.cluster.session import RayOptions, import_ray, ray_session
from models.control.train_config import TrainConfig
from models.control.trainer import train

KEYS = ("train_env_steps_per_s_single", "train_env_steps_per_s_actors2", "train_updates_per_s_single",
        "train_updates_per_s_actors2")


def bench_config(env_steps: int, seed: int) -> TrainConfig:
    """The config both trainers run (module docstring)."""
    return TrainConfig(algo="darqn", seed=seed, total_env_steps=env_steps, learning_starts=env_steps // 5,
                       max_episode_steps=300, stall_steps=50, replay_capacity=max(2_000, 2 * env_steps),
                       eval_every=0, checkpoint_every=10 * env_steps, checkpoint_replay=False, keep_checkpoints=1,
                       progress=False, device="cpu", torch_threads=1)


def _single(config: TrainConfig, root: Path) -> tuple[float, float]:
    t0 = time.perf_counter()
    res = train(config, root / "single")
    wall = time.perf_counter() - t0
    return res.env_steps / wall, res.updates / wall


def _actors(config: TrainConfig, root: Path) -> tuple[float, float]:
    mark: dict[str, Any] = {}
    seen: set[int] = set()

    def on_chunk(event: dict[str, Any]) -> None:
        seen.add(int(event["slot"]))
        if len(seen) == 2 and not mark:
            mark.update(t=time.perf_counter(), env_step=int(event["env_step"]))

    res = train_with_actors(config, root / "actors2", ActorOptions(actors=2, on_chunk=on_chunk))
    end = time.perf_counter()
    if not mark:  # the budget came before both had reported: the whole run
        mark.update(t=end - res.wall_s, env_step=0)
    wall = end - float(mark["t"])
    steps = res.result.env_steps - int(mark["env_step"])
    # the updates done after the mark: those the replay ratio owed for the steps after it
    updates = res.result.updates - _updates_at(config, int(mark["env_step"]))
    return steps / wall, updates / wall


def _updates_at(config: TrainConfig, env_step: int) -> int:
    return updates_owed(env_step, config.learning_starts, config.train_frequency)


def measure_training(env_steps: int = 600, seed: int = 0) -> dict[str, float]:
    """Env steps/s and updates/s of the single-process trainer and of 2 actors, same config (module docstring)."""
    config = bench_config(env_steps, seed)
    ray = import_ray()
    with tempfile.TemporaryDirectory(prefix="uav-oa-train-bench-") as tmp:
        root = Path(tmp)
        single_steps, single_updates = _single(config, root)
        if ray.is_initialized():
            actor_steps, actor_updates = _actors(config, root)
        else:
            with ray_session(RayOptions(num_cpus=2)):
                actor_steps, actor_updates = _actors(config, root)
    values = (single_steps, actor_steps, single_updates, actor_updates)
    return {k: round(float(v), 2) for k, v in zip(KEYS, values, strict=True)}


__all__ = ["KEYS", "bench_config", "measure_training"]
