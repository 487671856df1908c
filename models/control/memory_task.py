"""A tiny POMDP that only a network with memory can solve: the cue-corridor-junction task.

Episode: the first observation shows a cue (the left or the right half bright, the other dark); then come
``corridor_min .. corridor_max`` blank corridor frames (random length, so counting does not help); then a
junction frame (a dark band on top, identical for both cues). Actions before the junction give reward 0
and change nothing; at the junction LEFT after a left cue or RIGHT after a right cue earns +1, anything
else -1, and the episode ends. Every frame carries a little pixel noise.

At the junction the current frame says nothing about the cue, so DQN (newest frame only) is at chance,
50 %; a network that carries the cue through the corridor -- DRQN through its LSTM, DARQN by attending
to the cue frame -- can reach 100 %. The whole episode fits in the window (``corridor_max + 2 <= L``).

Why the cue is a strong half-frame contrast and the corridor short (2-5 frames): DARQN's Q-values see
only the attention context ``phi = sum a_i v_i``. Early in training the junction frame is the most
useful single frame (it tells that STRAIGHT is wrong there), and with a faint cue and long corridors the
attention sometimes collapsed onto the newest frame before the cue was learnt (seen with 3-7 frames and a
one-third band: 1 of 3 seeds learnt it). With the settings here DRQN and DARQN learn it on every seed we
tried.

:func:`train_memory_task` trains one algorithm with the project's own :class:`ReplayBuffer`,
:class:`Learner` (sequences, double-Q, target sync) and :class:`IncrementalPolicy`, on small images
and a small network config (:func:`memory_network_config`), and reports greedy accuracy. Gym-free and
world-free: the test suite runs it in well under a minute per algorithm on one core.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import torch

from flight.actions import Action
from models.control.incremental import IncrementalPolicy
from models.control.learner import Learner
from models.control.networks import (
    EncoderConfig,
    NetworkConfig,
    default_config,
    make_network,
)
from models.control.replay import ReplayBuffer, ReplayConfig
from models.control.schedule import EpsilonSchedule
from models.control.train_config import TrainConfig

Float32Array = npt.NDArray[np.float32]


@dataclass(frozen=True)
class MemoryTaskConfig:
    """The task and the short training run on it."""

    size: int = 10
    """Side of the square observation (pixels)."""
    corridor_min: int = 2
    """Fewest blank corridor frames between cue and junction."""
    corridor_max: int = 5
    """Most blank corridor frames (``corridor_max + 2 <= history_length``)."""
    noise: float = 0.05
    """Std of the per-pixel Gaussian noise."""
    history_length: int = 10
    """L of the recurrent networks."""
    feature_dim: int = 64
    """Encoder output size m of the small network."""
    lstm_hidden: int = 64
    """LSTM size r of the small network."""
    total_env_steps: int = 4_000
    """Training budget (env steps; about 650 episodes)."""
    learning_starts: int = 300
    """Steps before the first update."""
    epsilon_decay_steps: int = 2_000
    """Linear decay 1 -> 0.05 over these steps."""
    train_frequency: int = 2
    """Env steps per update."""
    batch_size: int = 32
    """TD targets per update."""
    seq_targets: int = 4
    """Targets per stored sequence (recurrent nets)."""
    learning_rate: float = 5e-4
    """Adam learning rate (larger than the paper's 1e-4: tiny network, tiny budget)."""
    target_sync_every: int = 100
    """Updates between target syncs."""
    eval_episodes: int = 200
    """Greedy evaluation episodes."""
    seed: int = 0
    """Seeds network init, exploration, replay sampling and the task."""

    def __post_init__(self) -> None:
        if not 1 <= self.corridor_min <= self.corridor_max:
            raise ValueError(f"MemoryTaskConfig needs 1 <= corridor_min <= corridor_max, got "
                             f"{self.corridor_min}, {self.corridor_max}")
        if self.corridor_max + 2 > self.history_length:
            raise ValueError(f"MemoryTaskConfig: an episode of corridor_max + 2 = {self.corridor_max + 2} frames must "
                             f"fit the window L = {self.history_length}")
        if self.size < 6:
            raise ValueError(f"MemoryTaskConfig.size must be >= 6, got {self.size}")


class CueMemoryTask:
    """The environment (see the module docstring): ``reset() -> obs``, ``step(a) -> (obs, r, done, info)``."""

    def __init__(self, config: MemoryTaskConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        n = config.size
        band = max(1, n // 3)
        half = n // 2
        self._corridor = np.full((n, n), 0.5, dtype=np.float32)
        self._cue = {Action.LEFT: self._corridor.copy(), Action.RIGHT: self._corridor.copy()}
        self._cue[Action.LEFT][:, :half] = 1.0
        self._cue[Action.LEFT][:, half:] = 0.03
        self._cue[Action.RIGHT][:, :half] = 0.03
        self._cue[Action.RIGHT][:, half:] = 1.0
        self._junction = self._corridor.copy()
        self._junction[:band, :] = 0.03
        self.cue = Action.LEFT
        self._t = 0
        self._junction_at = 0

    def _noisy(self, frame: Float32Array) -> Float32Array:
        noise = self.rng.normal(0.0, self.config.noise, frame.shape).astype(np.float32)
        return np.clip(frame + noise, 0.03, 1.0).astype(np.float32)

    def reset(self) -> Float32Array:
        """New episode; returns the cue frame."""
        c = self.config
        self.cue = Action.LEFT if self.rng.random() < 0.5 else Action.RIGHT
        self._junction_at = 1 + int(self.rng.integers(c.corridor_min, c.corridor_max + 1))
        self._t = 0
        return self._noisy(self._cue[self.cue])

    def step(self, action: int) -> tuple[Float32Array, float, bool, dict[str, bool]]:
        """Act on the current frame; at the junction the episode ends with +1 (right turn) or -1."""
        if self._t == self._junction_at:
            correct = int(action) == int(self.cue)
            return self._noisy(self._corridor), (1.0 if correct else -1.0), True, {"correct": correct}
        self._t += 1
        frame = self._junction if self._t == self._junction_at else self._corridor
        return self._noisy(frame), 0.0, False, {"correct": False}


def memory_network_config(algo: str, config: MemoryTaskConfig) -> NetworkConfig:
    """The small network of ``algo`` for the task's images."""
    enc = EncoderConfig(obs_size=config.size, conv_layers=((16, 4, 2), (16, 3, 1)), feature_dim=config.feature_dim)
    base = default_config(algo)
    changes: dict[str, object] = {"encoder": enc}
    if hasattr(base, "lstm_hidden"):
        changes.update(lstm_hidden=config.lstm_hidden, history_length=config.history_length)
    if hasattr(base, "attention_dim"):
        changes.update(attention_dim=32, q_hidden=64)
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


class MemoryTaskResult(NamedTuple):
    """Outcome of :func:`train_memory_task`."""

    algo: str
    accuracy: float
    """Share of greedy evaluation episodes with the correct turn."""
    episodes: int
    env_steps: int
    updates: int
    wall_s: float


def evaluate_memory_task(policy: IncrementalPolicy, config: MemoryTaskConfig, seed: int) -> float:
    """Greedy accuracy over ``config.eval_episodes`` fresh episodes."""
    env = CueMemoryTask(config, np.random.default_rng(seed))
    correct = 0
    for _ in range(config.eval_episodes):
        obs = env.reset()
        policy.reset()
        while True:
            obs, _, done, info = env.step(int(policy.act(obs)))
            if done:
                correct += int(info["correct"])
                break
    return correct / config.eval_episodes


def train_memory_task(algo: str, config: MemoryTaskConfig | None = None) -> MemoryTaskResult:
    """Train ``algo`` on the task with the project's learner and replay; greedy accuracy afterwards."""
    cfg = config or MemoryTaskConfig()
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    net_cfg = memory_network_config(algo, cfg)
    episode_len = cfg.corridor_max + 2
    train_cfg = TrainConfig(
        algo=algo, network=net_cfg, seed=cfg.seed, batch_size=cfg.batch_size, seq_targets=cfg.seq_targets,
        learning_rate=cfg.learning_rate, target_sync_every=cfg.target_sync_every,
        replay_capacity=2 * cfg.total_env_steps + 100, max_episode_steps=episode_len, device="cpu",
    )
    learner = Learner(make_network(algo, net_cfg), train_cfg, torch.device("cpu"))
    replay = ReplayBuffer(ReplayConfig(train_cfg.replay_capacity, (cfg.size, cfg.size)))
    schedule = EpsilonSchedule(1.0, 0.05, cfg.epsilon_decay_steps)
    policy = IncrementalPolicy(learner.online)
    env = CueMemoryTask(cfg, np.random.default_rng(cfg.seed + 1))
    step, episodes = 0, 0
    while step < cfg.total_env_steps:
        obs = env.reset()
        replay.start_episode(obs)
        policy.reset()
        done = False
        while not done:
            q = policy.step(obs).q
            eps = schedule(step)
            action = int(rng.integers(3)) if rng.random() < eps else int(q.argmax().item())
            obs, reward, done, _ = env.step(action)
            replay.add(action, reward, done, False, obs)
            step += 1
            if step >= cfg.learning_starts and step % cfg.train_frequency == 0:
                learner.update(learner.sample(replay, rng))
        episodes += 1
    learner.online.eval()
    accuracy = evaluate_memory_task(IncrementalPolicy(learner.online), cfg, cfg.seed + 2)
    return MemoryTaskResult(algo, accuracy, episodes, step, learner.updates, time.perf_counter() - t0)
