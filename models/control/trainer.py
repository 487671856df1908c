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
order behaviour action, env step, replay sample, as in a loop written out. The log and the learning
curves are :mod:`models.control.training_log`'s.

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
wall_s); ``eval`` (env_step, per-world mean/std/episodes/steps, mean_steps); ``promote`` (from, to,
reason); ``checkpoint``; ``resume`` and ``init`` (with the config ``changes``).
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

import copy
import dataclasses
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import Tensor

from flight.reward import MAX_EPISODE_STEPS
from models.control.checkpoints import (
    CHECKPOINT_FORMAT,
    FORMAT_VERSION,
    checkpoint_dirs,
    export_policy,
    load_checkpoint,
    load_network_state,
    load_policy,
    load_replay_state,
)
from models.control.errors import CheckpointError
from models.control.incremental import IncrementalPolicy
from models.control.networks import (
    NetworkConfig,
    QNetwork,
    default_config,
    make_network,
    network_config_from_dict,
    network_config_to_dict,
)
from models.control.replay import ReplayBuffer, ReplayConfig, ReplaySamples, decode_frames
from models.control.schedule import EpsilonSchedule
from models.control.serde import from_dict, to_dict
from models.control.targets import GAMMA, TARGET_KINDS, td_loss, td_target
from models.control.training_log import JsonlLog, plot_learning_curves, progress_bar, read_log
from sim.env import EnvConfig, UavOAEnv
from sim.episodes import Step, fly_episode
from sim.stall import StallConfig
from sim.wrappers import DepthNoise, StallTermination

TRAIN_WORLDS: tuple[str, ...] = tuple(f"Train-{i:02d}" for i in range(1, 13))
"""The training worlds, in curriculum order."""
RESUMABLE_CHANGES = frozenset({"total_env_steps", "progress", "device", "keep_checkpoints", "torch_threads"})
"""TrainConfig fields that may differ between a run and its resumption (bit-identical continuation needs the
same device and thread count)."""
INIT_CHANGES = RESUMABLE_CHANGES | {"stall_steps", "stall_radius_m"}
"""Fields that may also differ when a new run starts from another run's checkpoint (``init_from``): a
training-rule stage on top of an earlier run, recorded in the new run's log."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (the paper's values where it gives them)."""

    algo: str = "darqn"
    """Network: ``dqn``, ``d3qn``, ``drqn`` or ``darqn``."""
    network: NetworkConfig | None = None
    """Network sizes; None = the default (paper-sized) config of ``algo``."""
    seed: int = 0
    """Seeds the network init, the behaviour policy, replay sampling and every episode's env seed."""
    total_env_steps: int = 200_000
    """Environment-step budget (the same for every algorithm); the run ends at the first episode end after it."""
    gamma: float = GAMMA
    """Discount factor (paper: 0.99)."""
    batch_size: int = 32
    """TD targets per update (paper: mini-batch 32)."""
    seq_targets: int = 4
    """Recurrent nets: consecutive targets per sampled sequence (K); must divide ``batch_size``."""
    learning_rate: float = 1e-4
    """Adam learning rate (paper: 0.0001); PyTorch's default betas and eps."""
    target_sync_every: int = 400
    """Updates between target-network syncs (paper: 400)."""
    loss: str = "huber"
    """``huber`` (DQN's error clipping) or ``mse`` (the paper's squared Bellman residual)."""
    max_grad_norm: float = 10.0
    """Gradient-norm clip; 0 disables."""
    epsilon_start: float = 1.0
    """Initial epsilon (paper: 1)."""
    epsilon_end: float = 0.05
    """Final epsilon (paper: 0.05)."""
    epsilon_decay_steps: int = 100_000
    """Env steps of the linear decay (not given in the paper; half the default budget)."""
    learning_starts: int = 5_000
    """Env steps of pure epsilon-greedy collection before the first update."""
    train_frequency: int = 4
    """Env steps per update (as DQN)."""
    replay_capacity: int = 100_000
    """Replay slots (frames); must exceed ``max_episode_steps`` + L + K."""
    frame_dtype: str = "uint8"
    """Replay storage of frames: ``uint8`` or ``float16``."""
    max_episode_steps: int = MAX_EPISODE_STEPS
    """Episode step limit (paper: 1000)."""
    depth_noise: bool = True
    """Degrade training observations with the paper's noise (:class:`sim.wrappers.DepthNoise`)."""
    stall_steps: int = 0
    """Training episodes end (terminal, reward untouched) when the drone has stayed within ``stall_radius_m``
    for this many steps (:mod:`sim.stall`); 0 = off, the paper's rule. Not in the paper: without it the
    100k-step policies learned to circle on the spot in open rooms (see ``sim/stall.py``)."""
    stall_radius_m: float = 2.0
    """Radius of the stall disc (m)."""
    curriculum: tuple[str, ...] = TRAIN_WORLDS
    """Worlds in curriculum order (training worlds only)."""
    promote_mean_steps: float = 300.0
    """Promotion threshold: mean steps until collision of the last ``promote_window`` episodes on a world."""
    promote_window: int = 10
    """Episodes averaged for the promotion rule."""
    world_min_env_steps: int = 2_000
    """Env steps on a world before the threshold can promote."""
    world_max_env_steps: int = 15_000
    """Env steps after which a world is left regardless."""
    mix_after_last: bool = True
    """After the last world, draw each episode's world uniformly from the curriculum."""
    eval_every: int = 10_000
    """Env steps between evaluations (0 = never)."""
    eval_episodes: int = 3
    """Greedy episodes per evaluation world."""
    eval_worlds: tuple[str, ...] = ("Train-02", "Train-06", "Train-11")
    """Evaluation worlds (training worlds only)."""
    eval_seed: int = 10_000
    """Seed of the first evaluation episode (episode i uses ``eval_seed + i``, the same at every evaluation)."""
    checkpoint_every: int = 10_000
    """Env steps between checkpoints (taken at the next episode end)."""
    keep_checkpoints: int = 2
    """Newest checkpoints kept."""
    checkpoint_replay: bool = True
    """Store the replay in checkpoints (exact resume) or refill it on resume."""
    device: str = "auto"
    """``auto`` (CUDA when available, else CPU), ``cpu`` or ``cuda[:i]``."""
    torch_threads: int = 0
    """PyTorch intra-op threads during the run (0 = PyTorch's default, one per core). Use 1 when other
    processes share the cores: 2 OpenMP threads on 2 busy cores made steps up to ~50x slower here."""
    progress: bool = True
    """Show a tqdm progress bar on stderr."""

    def __post_init__(self) -> None:
        if self.algo not in TARGET_KINDS:
            raise ValueError(f"TrainConfig.algo must be one of {sorted(TARGET_KINDS)}, got {self.algo!r}")
        if self.batch_size < 1 or self.seq_targets < 1 or self.batch_size % self.seq_targets:
            raise ValueError(
                f"TrainConfig.batch_size ({self.batch_size}) must be a positive multiple of seq_targets "
                f"({self.seq_targets})"
            )
        for name in ("total_env_steps", "learning_starts", "eval_every", "epsilon_decay_steps", "torch_threads"):
            if getattr(self, name) < 0:
                raise ValueError(f"TrainConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("train_frequency", "target_sync_every", "max_episode_steps", "checkpoint_every",
                     "keep_checkpoints", "promote_window", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not self.curriculum:
            raise ValueError("TrainConfig.curriculum must name at least one world")
        for w in (*self.curriculum, *self.eval_worlds):
            if not w.startswith("Train-"):
                raise ValueError(f"TrainConfig: {w!r} is not a training world; training and evaluation here use "
                                 "Train-NN worlds only (the test worlds Env-N are for the final evaluation)")
        if self.replay_capacity <= self.max_episode_steps + 64:
            raise ValueError(f"TrainConfig.replay_capacity ({self.replay_capacity}) must exceed max_episode_steps "
                             f"({self.max_episode_steps}) + 64")
        if self.stall_steps < 0:
            raise ValueError(f"TrainConfig.stall_steps must be >= 0 (0 = off), got {self.stall_steps}")
        if self.stall_steps:
            StallConfig(self.stall_steps, self.stall_radius_m)
        if self.loss not in ("huber", "mse"):
            raise ValueError(f"TrainConfig.loss must be 'huber' or 'mse', got {self.loss!r}")
        EpsilonSchedule(self.epsilon_start, self.epsilon_end, self.epsilon_decay_steps)

    def network_config(self) -> NetworkConfig:
        """The network config in effect."""
        return self.network if self.network is not None else default_config(self.algo)

    def epsilon(self) -> EpsilonSchedule:
        """The behaviour policy's schedule."""
        return EpsilonSchedule(self.epsilon_start, self.epsilon_end, self.epsilon_decay_steps)

    def to_dict(self) -> dict[str, Any]:
        """Plain-dict form (checkpoints, the log)."""
        d = to_dict(dataclasses.replace(self, network=None))
        d["network"] = network_config_to_dict(self.network_config())
        return d

    @staticmethod
    def from_dict(data: dict[str, Any]) -> TrainConfig:
        """Inverse of :meth:`to_dict`."""
        d = dict(data)
        net = d.pop("network", None)
        cfg = from_dict(TrainConfig, d)
        if net is not None:
            cfg = dataclasses.replace(cfg, network=network_config_from_dict(cfg.algo, net))
        return cfg


def resolve_device(name: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


# ---- the learner ----------------------------------------------------------------------------------
def window_q(net: QNetwork, features: Tensor, mask: Tensor, window: int) -> Tensor:
    """Q for every window of ``window`` consecutive frames: features (n, T, m), mask (n, T) -> (n, T-L+1, A).

    The features were computed once per frame; the windows are views into them (``unfold``).
    """
    n, T, m = features.shape
    W = T - window + 1
    if W < 1:
        raise ValueError(f"window_q needs at least {window} frames, got {T}")
    if not net.recurrent:
        return net.head(features.reshape(n * T, 1, m), mask.reshape(n * T, 1)).q.reshape(n, T, -1)
    fw = features.unfold(1, window, 1).permute(0, 1, 3, 2).reshape(n * W, window, m)  # (n*W, L, m)
    mw = mask.unfold(1, window, 1).reshape(n * W, window)  # (n*W, L)
    return net.head(fw, mw).q.reshape(n, W, -1)  # (n, W, A)


class UpdateStats(NamedTuple):
    """Detached statistics of one update (tensors, so no device sync is forced)."""

    loss: Tensor
    q_mean: Tensor


class Learner:
    """Online and target networks, Adam, and the TD update on replay samples."""

    def __init__(self, network: QNetwork, config: TrainConfig, device: torch.device) -> None:
        self.config = config
        self.device = device
        self.online = network.to(device)
        self.target = copy.deepcopy(self.online).eval()
        for p in self.target.parameters():
            p.requires_grad_(False)
        # the fused kernel (CPU and CUDA) is the same Adam, ~6x faster than the per-tensor loop on CPU
        fused = device.type in ("cpu", "cuda")
        self.optimizer = torch.optim.Adam(self.online.parameters(), lr=config.learning_rate, fused=fused)
        self.updates = 0
        self.kind = TARGET_KINDS[network.name]
        self.window = network.window
        self.seq_targets = config.seq_targets if network.recurrent else 1

    @property
    def sequences_per_batch(self) -> int:
        """Stored sequences sampled per update."""
        return self.config.batch_size // self.seq_targets

    def sample(self, replay: ReplayBuffer, rng: np.random.Generator) -> ReplaySamples:
        """One batch from the replay for this learner's window and sequence length."""
        return replay.sample(self.sequences_per_batch, self.window, self.seq_targets, rng)

    def update(self, s: ReplaySamples) -> UpdateStats:
        """One Adam step on the batch; syncs the target network every ``target_sync_every`` updates."""
        dev, L = self.device, self.window
        K = s.actions.shape[1]
        frames = decode_frames(torch.from_numpy(s.frames).to(dev))  # (n, L+K, H, W)
        fmask = torch.from_numpy(s.frame_mask).to(dev)  # (n, L+K)
        actions = torch.from_numpy(s.actions).to(dev)  # (n, K)
        rewards = torch.from_numpy(s.rewards).to(dev)
        terminated = torch.from_numpy(s.terminated).to(dev)
        tmask = torch.from_numpy(s.target_mask).to(dev)
        # online: one encoder pass per frame; windows ending at frames L-1 .. L+K-2 (states) and, for
        # double-Q, L .. L+K-1 (next states)
        n_online = L + K if self.kind == "double" else L + K - 1
        feats = self.online.encode(frames[:, :n_online])  # (n, n_online, m)
        q = window_q(self.online, feats, fmask[:, :n_online], L)  # (n, K or K+1, A)
        q_taken = q[:, :K].gather(-1, actions.unsqueeze(-1)).squeeze(-1)  # (n, K)
        with torch.no_grad():
            tfeats = self.target.encode(frames[:, 1:])  # (n, L+K-1, m)
            next_target = window_q(self.target, tfeats, fmask[:, 1:], L)  # (n, K, A)
            next_online = q[:, 1:].detach() if self.kind == "double" else next_target
            y = td_target(self.kind, rewards, terminated, next_online, next_target, self.config.gamma)
        loss = td_loss(q_taken, y, self.config.loss, tmask)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if self.config.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.online.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        self.updates += 1
        if self.updates % self.config.target_sync_every == 0:
            self.sync_target()
        return UpdateStats(loss.detach(), q_taken.detach().mean())

    def sync_target(self) -> None:
        """Copy the online weights into the target network."""
        self.target.load_state_dict(self.online.state_dict())


# ---- curriculum (pure) ----------------------------------------------------------------------------
@dataclass
class CurriculumState:
    """Where the curriculum stands; ``stage == len(curriculum)`` means the final mixing stage."""

    stage: int = 0
    stage_start_step: int = 0
    recent_steps: list[int] = field(default_factory=list)


def promotion(config: TrainConfig, cur: CurriculumState, env_step: int) -> str | None:
    """The reason to leave the current world now (``"threshold"`` / ``"max_steps"``), or None (pure)."""
    if cur.stage >= len(config.curriculum) - (0 if config.mix_after_last else 1):
        return None
    spent = env_step - cur.stage_start_step
    recent = cur.recent_steps[-config.promote_window :]
    if (
        spent >= config.world_min_env_steps
        and len(recent) >= config.promote_window
        and float(np.mean(recent)) >= config.promote_mean_steps
    ):
        return "threshold"
    if spent >= config.world_max_env_steps:
        return "max_steps"
    return None


def episode_world(config: TrainConfig, cur: CurriculumState, rng: np.random.Generator) -> str:
    """The world of the next episode."""
    if cur.stage < len(config.curriculum):
        return config.curriculum[cur.stage]
    return config.curriculum[int(rng.integers(len(config.curriculum)))]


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


def evaluate(network: QNetwork, config: TrainConfig, envs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Greedy steps until collision in each evaluation world (fixed seeds)."""
    policy = IncrementalPolicy(network)
    was_training = network.training
    network.eval()
    out: dict[str, Any] = {}
    try:
        for world in config.eval_worlds:
            if envs is None:
                env = make_env(world, config)
            else:
                if world not in envs:
                    envs[world] = make_env(world, config)
                env = envs[world]
            steps = [run_episode(env, policy, config.eval_seed + i)[0] for i in range(config.eval_episodes)]
            out[world] = {"mean": float(np.mean(steps)), "std": float(np.std(steps)), "episodes": len(steps),
                          "steps": steps}
            if envs is None:
                env.close()
    finally:
        network.train(was_training)
    return out


# ---- the training loop ----------------------------------------------------------------------------
@dataclass
class Progress:
    """Counters that a checkpoint restores."""

    env_step: int = 0
    episode: int = 0
    next_checkpoint: int = 0
    curriculum: CurriculumState = field(default_factory=CurriculumState)


class TrainResult(NamedTuple):
    """What :func:`train` returns."""

    run_dir: Path
    env_steps: int
    updates: int
    episodes: int
    final_checkpoint: Path
    policy_path: Path


def _rng_state(rng: np.random.Generator) -> dict[str, Any]:
    state: dict[str, Any] = {"numpy": rng.bit_generator.state, "torch": torch.get_rng_state()}
    state["cuda"] = torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []
    return state


def _restore_rng(rng: np.random.Generator, state: dict[str, Any]) -> None:
    rng.bit_generator.state = state["numpy"]
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _save_checkpoint(run_dir: Path, config: TrainConfig, learner: Learner, replay: ReplayBuffer,
                     progress: Progress, rng: np.random.Generator) -> Path:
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
        "rng": _rng_state(rng),
        "replay": "replay.pt" if config.checkpoint_replay else None,
    }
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


def _check_resumable(saved: dict[str, Any], config: TrainConfig, source: Path,
                     allowed: frozenset[str] = RESUMABLE_CHANGES) -> dict[str, tuple[Any, Any]]:
    changes = config_changes(saved, config)
    diff = [f"{k}: checkpoint {a!r} vs now {b!r}" for k, (a, b) in changes.items() if k not in allowed]
    if diff:
        raise CheckpointError(f"{source} was written by a run with another config; use a new run_dir or the same "
                              "config (only " + ", ".join(sorted(allowed)) + " may change). Differences: "
                              + "; ".join(diff))
    return changes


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
            mean_steps = float(np.mean([r["mean"] for r in res.values()]))
            self.log.write({"kind": "eval", "env_step": progress.env_step, "worlds": res, "mean_steps": mean_steps})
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


def _init_source(init_from: Path) -> Path:
    """The checkpoint folder that ``init_from`` names (itself, or the newest of a run folder)."""
    if (init_from / "state.pt").is_file():
        return init_from
    found = checkpoint_dirs(init_from)
    if not found:
        raise CheckpointError(f"--init-from {init_from}: neither a checkpoint folder (with state.pt) nor a run "
                              "folder with checkpoints/step_*")
    return found[-1]


def _copy_log(source_run: Path, log: JsonlLog, env_step: int) -> None:
    """The source run's log rows up to ``env_step`` (the config row included), so one log tells the story."""
    src = source_run / "log.jsonl"
    if not src.is_file():
        return
    for row in read_log(src):
        if int(row.get("env_step", 0)) <= env_step and row.get("kind") != "checkpoint":
            log.write(row)


def _train(config: TrainConfig, run_dir: Path, init_from: Path | None = None) -> TrainResult:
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
    source = init_source = None
    if found:
        source = found[-1]
    elif init_from is not None:
        source = init_source = _init_source(init_from)
    if source is not None:
        ckpt = load_checkpoint(source)
        changes = _check_resumable(ckpt["train_config"], config, source,
                                   INIT_CHANGES if init_source is not None else RESUMABLE_CHANGES)
        found = [source]
        load_network_state(learner.online, ckpt["online"], str(found[-1]), ckpt["algo"])
        load_network_state(learner.target, ckpt["target"], str(found[-1]), ckpt["algo"])
        learner.optimizer.load_state_dict(ckpt["optimizer"])
        learner.updates = int(ckpt["updates"])
        p = ckpt["progress"]
        progress = Progress(int(p["env_step"]), int(p["episode"]), int(p["next_checkpoint"]),
                            CurriculumState(**p["curriculum"]))
        _restore_rng(rng, ckpt["rng"])
        if ckpt["replay"] is not None:
            replay.load_state_dict(load_replay_state(found[-1] / str(ckpt["replay"])))
        else:
            learning_from = progress.env_step + config.learning_starts
        replay_how = "restored" if ckpt["replay"] is not None else "refill"
        if init_source is not None:
            log.truncate_after(-1)
            _copy_log(init_source.parent.parent, log, progress.env_step)
            log.write({"kind": "init", "env_step": progress.env_step, "from": str(init_source),
                       "replay": replay_how, "changes": {k: list(v) for k, v in changes.items()}})
        else:
            log.truncate_after(progress.env_step)
            log.write({"kind": "resume", "env_step": progress.env_step, "checkpoint": found[-1].name,
                       "replay": replay_how, "changes": {k: list(v) for k, v in changes.items()}})
    else:
        log.truncate_after(-1)
        log.write({"kind": "config", "env_step": 0, "algo": config.algo, "config": config.to_dict(),
                   "device": str(device), "torch_threads": torch.get_num_threads()})

    behaviour = _Behaviour(IncrementalPolicy(learner.online), config.epsilon(), rng, progress)
    envs: dict[str, Any] = {}
    eval_envs: dict[str, Any] = {}
    cur = progress.curriculum
    final_ckpt = found[-1] if found else run_dir
    t_start = time.perf_counter()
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
                })
                progress.episode += 1
                if cur.stage < len(config.curriculum):
                    cur.recent_steps = [*cur.recent_steps, steps][-config.promote_window :]
                    reason = promotion(config, cur, progress.env_step)
                    if reason is not None:
                        nxt = config.curriculum[cur.stage + 1] if cur.stage + 1 < len(config.curriculum) else "mix"
                        log.write({"kind": "promote", "env_step": progress.env_step, "from": world, "to": nxt,
                                   "reason": reason})
                        cur.stage += 1
                        cur.stage_start_step = progress.env_step
                        cur.recent_steps = []
                if progress.env_step >= progress.next_checkpoint or progress.env_step >= config.total_env_steps:
                    while progress.next_checkpoint <= progress.env_step:
                        progress.next_checkpoint += config.checkpoint_every
                    final_ckpt = _save_checkpoint(run_dir, config, learner, replay, progress, rng)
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
    "TRAIN_WORLDS",
    "CurriculumState",
    "JsonlLog",
    "Learner",
    "TrainConfig",
    "TrainResult",
    "evaluate",
    "export_policy",
    "load_checkpoint",
    "load_network_state",
    "load_policy",
    "main",
    "plot_learning_curves",
    "promotion",
    "read_log",
    "train",
    "window_q",
]
