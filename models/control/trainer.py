"""Training the control networks on the UavOA worlds: epsilon-greedy rollouts, replay, (double) Q-learning.

Usage::

    from models.control.trainer import TrainConfig, train
    train(TrainConfig(algo="darqn", total_env_steps=200_000, seed=0), Path("runs/darqn-s0"))

Calling :func:`train` again on the same ``run_dir`` resumes from its newest checkpoint.

The loop (this file, top to bottom): each episode picks a world from the curriculum, resets the env with a
seed derived from ``(seed, episode index)``, and flies it with the epsilon-greedy
:class:`~models.control.networks.IncrementalPolicy` on the noisy depth (:class:`sim.wrappers.DepthNoise`);
every transition goes to the :class:`~models.control.replay.ReplayBuffer`; after ``learning_starts``
environment steps, every ``train_frequency`` steps the :class:`Learner` does one Adam step on
``batch_size`` TD targets (double-Q for D3QN/DRQN/DARQN, the paper's max target for DQN, see
:mod:`models.control.targets`), and the target network is synced every ``target_sync_every`` updates.
The episodes are flown by :func:`sim.episodes.fly_episode`, the one episode loop; the replay, the updates
and the evaluations happen in its step hook, after each env step, so the run's generator is drawn in the
order behaviour action, env step, replay sample, as in a loop written out. The parts it joins have modules
of their own: the config (:mod:`models.control.train_config`), the TD update (:mod:`models.control.learner`),
the curriculum (:mod:`models.control.curriculum`), the checkpoints (:mod:`models.control.train_checkpoint`),
the log and the learning curves (:mod:`models.control.training_log`).

Defaults are the paper's where it gives them (gamma 0.99, mini-batch 32, Adam lr 1e-4, target network
update frequency 400, epsilon linear 1 -> 0.05, 84x84 input, episodes of at most 1000 steps, the training
depth noise); the rest are ours and documented per field.

Batches of the recurrent networks: ``batch_size`` counts TD targets, as for DQN; they come as
``batch_size / seq_targets`` stored sequences of ``seq_targets`` consecutive transitions each, with L + K
frames per sequence encoded once (DQN/D3QN: ``batch_size`` independent transitions). With the defaults
(32 targets, K = 4, L = 10) a DARQN update encodes 8 x 14 = 112 frames instead of the 32 x 11 = 352 of
independent windows.

Curriculum (``curriculum``, Train-01 .. Train-12 in order: wide empty hallways, narrower, rooms, denser,
a maze, poles, a cafe with people, a dense room): training stays on one world until, at an episode end,
either (a) at least ``world_min_env_steps`` steps were spent on it and the mean steps-until-collision of
its last ``promote_window`` training episodes is >= ``promote_mean_steps``, or (b) ``world_max_env_steps``
steps were spent on it; then it moves to the next world. After the last world (``mix_after_last``) every
episode draws a world uniformly from the whole curriculum, so the early worlds are not forgotten.
Every algorithm gets the same ``total_env_steps``.

Evaluation: every ``eval_every`` environment steps, the greedy policy flies ``eval_episodes`` episodes
(fixed seeds, noisy depth) in each of ``eval_worlds`` -- training worlds only; the test worlds Env-1..6
are never touched here. Steps until collision per episode (an episode that reaches the step limit counts
as the limit) go to the log and to the learning curve.

Logged metrics (``run_dir/log.jsonl``, one JSON object per line, ``kind`` says which): ``config``;
``episode`` (env_step, episode, world, steps, return, collision, epsilon, stall, updates, loss, q_mean,
wall_s and cpu_s: this process's wall and CPU seconds so far, summed over processes by
:func:`models.control.training_log.training_cost`); ``eval`` (env_step, per-world mean/std/episodes/steps,
mean_steps); ``promote`` (from, to, reason); ``checkpoint``; ``resume`` and ``init`` (with the config ``changes``).
``run_dir/learning_curve.png``: steps until collision vs env steps.

Stages: ``train(config, new_run_dir, init_from=old_run)`` continues another run's newest checkpoint in a
new folder with a changed training rule (:data:`INIT_CHANGES`: the budget and the stall rule), leaving the
old run as it was; the new log starts with the old one's rows.

Checkpoints (``run_dir/checkpoints/step_<env_step>/``, written into a temporary folder and renamed, so a
checkpoint is complete or absent; the newest ``keep_checkpoints`` are kept): ``state.pt`` with the
format tag, algorithm, network and train configs (plain dicts), online and target state dicts, Adam
state, progress counters (env step, updates, episode, curriculum position and statistics, schedule
position = env step), the numpy/torch(/CUDA) RNG states; ``replay.pt`` with the replay contents
(``checkpoint_replay``). Both load with ``torch.load(..., weights_only=True)``. Checkpoints are taken only
at episode boundaries (every episode starts from ``reset(seed=...)``), so a resumed run continues
bit-identically on the same device and thread count. A run also ends at the first episode boundary at or
after ``total_env_steps``, so resuming a finished run with a larger budget equals a longer run from
scratch. Without ``checkpoint_replay`` the replay is refilled on resume: learning pauses for
``learning_starts`` new steps (documented, not exact). ``run_dir/policy.pt`` holds the final online
network alone (:func:`load_policy`).

Where this differs from the paper: Huber loss by default (``loss="mse"`` is the paper's squared residual);
gradient-norm clipping at 10; double-Q targets for the recurrent networks; the recurrent networks see a
window of L = 10 frames with a zero LSTM start (see :mod:`models.control.networks`); our worlds, not the
paper's Gazebo worlds; optionally (``stall_steps``) training episodes end when the drone circles on the
spot (:mod:`sim.stall`).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor

from models.control.checkpoints import (
    checkpoint_dirs,
    export_policy,
    load_checkpoint,
    load_network_state,
    load_policy,
)
from models.control.curriculum import CurriculumState, episode_world, promotion, record_episode
from models.control.incremental import IncrementalPolicy
from models.control.learner import Learner, window_q
from models.control.networks import QNetwork, make_network
from models.control.replay import ReplayBuffer, ReplayConfig
from models.control.schedule import EpsilonSchedule
from models.control.train_checkpoint import Progress, init_source, restore_checkpoint, save_checkpoint
from models.control.train_config import (
    INIT_CHANGES,
    RESUMABLE_CHANGES,
    TRAIN_WORLDS,
    TrainConfig,
    resolve_device,
)
from models.control.training_log import JsonlLog, plot_learning_curves, progress_bar, read_log
from sim.env import EnvConfig, UavOAEnv
from sim.episodes import Step, fly_episode
from sim.stall import StallConfig
from sim.wrappers import DepthNoise, StallTermination


def episode_seed(seed: int, episode: int) -> int:
    """The env seed of training episode ``episode`` (independent of everything else)."""
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


# ---- environments and evaluation -----------------------------------------------------------------
def make_env(world: str, config: TrainConfig, noise: bool | None = None, stall: bool = False) -> Any:
    """``UavOAEnv(world)`` with the run's step limit, wrapped in :class:`sim.wrappers.DepthNoise`, and with
    ``stall`` (training rollouts only) in the run's :class:`sim.wrappers.StallTermination`."""
    env: Any = UavOAEnv(world, EnvConfig(max_episode_steps=config.max_episode_steps))
    if config.depth_noise if noise is None else noise:
        env = DepthNoise(env)
    if stall and config.stall_steps:
        env = StallTermination(env, StallConfig(config.stall_steps, config.stall_radius_m))
    return env


def run_episode(env: Any, policy: IncrementalPolicy, seed: int) -> tuple[int, bool]:
    """Fly one greedy episode; returns (steps until collision or the limit, collided)."""
    info = fly_episode(env, policy, seed).info
    return int(info["steps"]), bool(info["collision"])


@dataclass(frozen=True)
class WorldEval:
    """Greedy steps until collision in one evaluation world: a log ``eval`` row's ``worlds`` entry."""

    mean: float
    std: float
    episodes: int
    steps: list[int]
    """Per episode (one that reaches the step limit counts as the limit)."""

    def as_dict(self) -> dict[str, Any]:
        return {"mean": self.mean, "std": self.std, "episodes": self.episodes, "steps": self.steps}


def evaluate(network: QNetwork, config: TrainConfig, envs: dict[str, Any] | None = None) -> dict[str, WorldEval]:
    """Greedy steps until collision in each evaluation world (fixed seeds)."""
    policy = IncrementalPolicy(network)
    was_training = network.training
    network.eval()
    out: dict[str, WorldEval] = {}
    try:
        for world in config.eval_worlds:
            if envs is None:
                env = make_env(world, config)
            else:
                if world not in envs:
                    envs[world] = make_env(world, config)
                env = envs[world]
            steps = [run_episode(env, policy, config.eval_seed + i)[0] for i in range(config.eval_episodes)]
            out[world] = WorldEval(float(np.mean(steps)), float(np.std(steps)), len(steps), steps)
            if envs is None:
                env.close()
    finally:
        network.train(was_training)
    return out


# ---- the training loop ----------------------------------------------------------------------------
class TrainResult(NamedTuple):
    """What :func:`train` returns."""

    run_dir: Path
    env_steps: int
    updates: int
    episodes: int
    final_checkpoint: Path
    policy_path: Path


class _Behaviour:
    """The epsilon-greedy behaviour policy: a uniform action with probability epsilon (the schedule at the
    current env step), else the online network's greedy one; the network steps either way."""

    def __init__(self, policy: IncrementalPolicy, schedule: EpsilonSchedule, rng: np.random.Generator,
                 progress: Progress) -> None:
        self.policy = policy
        self.schedule = schedule
        self.rng = rng
        self.progress = progress
        self.epsilon = schedule(progress.env_step)
        """Epsilon of the latest action (the episode row logs its last step's)."""

    def reset(self) -> None:
        """A new episode: the network's window starts empty."""
        self.policy.reset()

    def act(self, observation: Any) -> int:
        """The action at ``observation``; draws one or two numbers from the run's generator."""
        self.epsilon = self.schedule(self.progress.env_step)
        out = self.policy.step(observation)  # always: keeps the incremental state current
        if self.rng.random() < self.epsilon:
            return int(self.rng.integers(out.q.shape[-1]))
        return int(out.q.argmax(dim=-1).item())


class _Learning:
    """The step hook of a training episode: store the transition, count the step, learn and evaluate on
    schedule, and keep the episode's return, losses and Q means for its log row."""

    def __init__(self, config: TrainConfig, learner: Learner, replay: ReplayBuffer, progress: Progress,
                 rng: np.random.Generator, log: JsonlLog, bar: Any, eval_envs: dict[str, Any],
                 learning_from: int) -> None:
        self.config = config
        self.learner = learner
        self.replay = replay
        self.progress = progress
        self.rng = rng
        self.log = log
        self.bar = bar
        self.eval_envs = eval_envs
        self.learning_from = learning_from
        self.start("")

    def start(self, world: str) -> None:
        """A new episode in ``world``: its sums start at zero."""
        self.world = world
        self.ep_return = 0.0
        self.losses: list[Tensor] = []
        self.qs: list[Tensor] = []

    def __call__(self, step: Step) -> None:
        """After each env step (the episode's first observation enters the replay with its first step)."""
        config, progress, learner = self.config, self.progress, self.learner
        if step.index == 0:
            self.replay.start_episode(step.observation)
        self.replay.add(step.action, float(step.reward), step.terminated, step.truncated, step.next_observation)
        self.ep_return += float(step.reward)
        progress.env_step += 1
        self.bar.update(1)
        if progress.env_step >= self.learning_from and progress.env_step % config.train_frequency == 0:
            stats = learner.update(learner.sample(self.replay, self.rng))
            self.losses.append(stats.loss)
            self.qs.append(stats.q_mean)
        if config.eval_every and progress.env_step % config.eval_every == 0:
            res = evaluate(learner.online, config, self.eval_envs)
            mean_steps = float(np.mean([r.mean for r in res.values()]))
            self.log.write({"kind": "eval", "env_step": progress.env_step,
                            "worlds": {w: r.as_dict() for w, r in res.items()}, "mean_steps": mean_steps})
            self.bar.set_postfix(eval=f"{mean_steps:.0f}", world=self.world)


def train(config: TrainConfig, run_dir: Path, init_from: Path | None = None) -> TrainResult:
    """Train (or resume, when ``run_dir`` holds a checkpoint) until ``total_env_steps``; see the module.

    ``init_from`` (a run folder or one of its ``checkpoints/step_*``) starts a new ``run_dir`` from that
    checkpoint: networks, optimiser, replay, schedule and curriculum as they were, with the fields of
    :data:`INIT_CHANGES` allowed to differ (a later training stage). Its log up to that step is copied, so
    the learning curve stays whole. Ignored once ``run_dir`` has checkpoints of its own (plain resume).
    """
    threads = torch.get_num_threads()
    if config.torch_threads:
        torch.set_num_threads(config.torch_threads)
    try:
        return _train(config, Path(run_dir), None if init_from is None else Path(init_from))
    finally:
        torch.set_num_threads(threads)


def _copy_log(source_run: Path, log: JsonlLog, env_step: int) -> None:
    """The source run's log rows up to ``env_step`` (the config row included), so one log tells the story."""
    src = source_run / "log.jsonl"
    if not src.is_file():
        return
    for row in read_log(src):
        if int(row.get("env_step", 0)) <= env_step and row.get("kind") != "checkpoint":
            log.write(row)


class RunStart(NamedTuple):
    """A run set up by :func:`prepare_run`: fresh, resumed from its newest checkpoint, or staged (``init_from``)."""

    device: torch.device
    rng: np.random.Generator
    learner: Learner
    replay: ReplayBuffer
    progress: Progress
    log: JsonlLog
    learning_from: int
    """The env step of the first update (later on a resume that refills the replay)."""
    found: list[Path]
    """The checkpoint the run continues from (empty for a fresh run)."""


def prepare_run(config: TrainConfig, run_dir: Path, init_from: Path | None = None) -> RunStart:
    """Seed, build the networks, the learner and the replay, and resume (or stage) from a checkpoint, writing
    the log's ``config``, ``resume`` or ``init`` row: the start that the single-process trainer and the actor
    trainer (:mod:`models.cluster.actor_training`) share."""
    run_dir.mkdir(parents=True, exist_ok=True)
    device = resolve_device(config.device)
    if device.type == "cuda":  # same code on a GPU; deterministic kernels so a seed means one run
        torch.backends.cudnn.deterministic = True
        torch.backends.cudnn.benchmark = False
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    network = make_network(config.algo, config.network_config())
    learner = Learner(network, config, device)
    replay = ReplayBuffer(ReplayConfig(config.replay_capacity, (network.config.encoder.obs_size,) * 2,
                                       config.frame_dtype))
    progress = Progress(next_checkpoint=config.checkpoint_every)
    log = JsonlLog(run_dir / "log.jsonl")
    learning_from = config.learning_starts

    found = checkpoint_dirs(run_dir)
    source = staged_from = None
    if found:
        source = found[-1]
    elif init_from is not None:
        source = staged_from = init_source(init_from)
    if source is not None:
        restored = restore_checkpoint(source, config, learner, replay, rng,
                                      INIT_CHANGES if staged_from is not None else RESUMABLE_CHANGES)
        found = [source]
        progress, changes = restored.progress, restored.changes
        if not restored.replay_restored:
            learning_from = progress.env_step + config.learning_starts
        replay_how = "restored" if restored.replay_restored else "refill"
        if staged_from is not None:
            log.truncate_after(-1)
            _copy_log(staged_from.parent.parent, log, progress.env_step)
            log.write({"kind": "init", "env_step": progress.env_step, "from": str(staged_from),
                       "replay": replay_how, "changes": {k: list(v) for k, v in changes.items()}})
        else:
            log.truncate_after(progress.env_step)
            log.write({"kind": "resume", "env_step": progress.env_step, "checkpoint": found[-1].name,
                       "replay": replay_how, "changes": {k: list(v) for k, v in changes.items()}})
    else:
        log.truncate_after(-1)
        log.write({"kind": "config", "env_step": 0, "algo": config.algo, "config": config.to_dict(),
                   "device": str(device), "torch_threads": torch.get_num_threads()})

    return RunStart(device, rng, learner, replay, progress, log, learning_from, found)


def _train(config: TrainConfig, run_dir: Path, init_from: Path | None = None) -> TrainResult:
    _device, rng, learner, replay, progress, log, learning_from, found = prepare_run(config, run_dir, init_from)
    behaviour = _Behaviour(IncrementalPolicy(learner.online), config.epsilon(), rng, progress)
    envs: dict[str, Any] = {}
    eval_envs: dict[str, Any] = {}
    cur = progress.curriculum
    final_ckpt = found[-1] if found else run_dir
    t_start, cpu_start = time.perf_counter(), time.process_time()
    try:
        with progress_bar(config.total_env_steps, progress.env_step, config.algo, config.progress) as bar:
            learning = _Learning(config, learner, replay, progress, rng, log, bar, eval_envs, learning_from)
            while progress.env_step < config.total_env_steps:
                world = episode_world(config, cur, rng)
                if world not in envs:
                    envs[world] = make_env(world, config, stall=True)
                learning.start(world)
                info = fly_episode(envs[world], behaviour, episode_seed(config.seed, progress.episode), learning).info
                steps = int(info["steps"])
                log.write({
                    "kind": "episode", "env_step": progress.env_step, "episode": progress.episode, "world": world,
                    "steps": steps, "return": learning.ep_return, "collision": bool(info["collision"]),
                    "epsilon": behaviour.epsilon, "stall": bool(info.get("stall", False)), "updates": learner.updates,
                    "loss": float(torch.stack(learning.losses).mean()) if learning.losses else None,
                    "q_mean": float(torch.stack(learning.qs).mean()) if learning.qs else None,
                    "wall_s": round(time.perf_counter() - t_start, 3),
                    "cpu_s": round(time.process_time() - cpu_start, 3),
                })
                progress.episode += 1
                promoted = record_episode(config, cur, steps, progress.env_step)
                if promoted is not None:
                    log.write({"kind": "promote", "env_step": progress.env_step, "from": world, "to": promoted[1],
                               "reason": promoted[0]})
                if progress.env_step >= progress.next_checkpoint or progress.env_step >= config.total_env_steps:
                    while progress.next_checkpoint <= progress.env_step:
                        progress.next_checkpoint += config.checkpoint_every
                    final_ckpt = save_checkpoint(run_dir, config, learner, replay, progress, rng)
                    log.write({"kind": "checkpoint", "env_step": progress.env_step, "path": final_ckpt.name,
                               "updates": learner.updates})
    finally:
        for e in (*envs.values(), *eval_envs.values()):
            e.close()
    policy_path = run_dir / "policy.pt"
    export_policy(learner.online, policy_path, extra={"env_steps": progress.env_step, "seed": config.seed})
    plot_learning_curves([run_dir], run_dir / "learning_curve.png")
    return TrainResult(run_dir, progress.env_step, learner.updates, progress.episode, final_ckpt, policy_path)


def main(config: TrainConfig, run_dir: Path, init_from: Path | None = None) -> int:
    """Entry point for a CLI: train, print a one-line summary, return 0."""
    res = train(config, run_dir, init_from)
    print(json.dumps({"run_dir": str(res.run_dir), "env_steps": res.env_steps, "updates": res.updates,
                      "episodes": res.episodes, "checkpoint": str(res.final_checkpoint),
                      "policy": str(res.policy_path)}))
    return 0


__all__ = [
    "INIT_CHANGES",
    "RESUMABLE_CHANGES",
    "TRAIN_WORLDS",
    "CurriculumState",
    "JsonlLog",
    "Learner",
    "TrainConfig",
    "TrainResult",
    "WorldEval",
    "checkpoint_dirs",
    "evaluate",
    "export_policy",
    "load_checkpoint",
    "load_network_state",
    "load_policy",
    "main",
    "plot_learning_curves",
    "promotion",
    "read_log",
    "resolve_device",
    "train",
    "window_q",
]
