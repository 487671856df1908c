"""The training run's config: every field a run depends on, checked when it is made (the paper's values
where it gives them), and which fields a resumed or staged run may change."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import torch

from flight.reward import MAX_EPISODE_STEPS
from models.control.networks import NetworkConfig, default_config, network_config_from_dict, network_config_to_dict
from models.control.schedule import EpsilonSchedule
from models.control.serde import from_dict, to_dict
from models.control.targets import GAMMA, TARGET_KINDS
from sim.stall import StallConfig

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
