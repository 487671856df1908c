"""Experience replay that stores every frame once and samples sequences by index.

Layout: a ring of ``capacity`` slots; each slot holds one observation (uint8 or float16) and, when an
action was taken at it, that transition's action, float reward and ``terminated``/``truncated`` flags.
An episode of T steps occupies T + 1 consecutive slots (its T decision frames and the final
observation, kept so a time-limit truncation can bootstrap). The next observation of the transition
in slot j is the frame in slot j + 1, so nothing is stored twice.

Sampling (:meth:`ReplayBuffer.sample`) draws ``n`` sequences. A sequence starts at a stored transition
p drawn uniformly and covers the ``targets`` (K) transitions p .. p+K-1 and the frames
p-(window-1) .. p+K (``window`` = L): K TD targets whose state windows and next-state windows all lie
inside those L + K frames, so a learner encodes each frame once and slides the window over the
features (amortised updates). Frames from any other episode -- before the episode's start, after its
final observation, not written yet or already overwritten -- are masked out (and zeroed), and targets
past the episode's last transition are masked: no sequence crosses an episode boundary. Starts whose
window would reach into overwritten slots are never drawn.

Coverage: a transition at episode step s is covered by min(s + 1, K) of the possible starts, so every
transition from step K-1 on -- terminal collisions included, the signal of this task -- is sampled
equally often; only the first K-1 steps of an episode are sampled less. With K = L = 1 (DQN, D3QN) the
sampling is plain uniform over transitions.

Hidden state: the recurrent networks are functions of the window of the last L frames with a zero
LSTM start at the window's first valid frame (see :mod:`models.control.networks`), exactly as they fly,
so stored sequences need no stored hidden state and no burn-in (R2D2's stale-state problem does not
arise because no state outlives a window).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor

from flight.observation import OBS_SIZE

FRAME_DTYPES = {"uint8": np.uint8, "float16": np.float16}


@dataclass(frozen=True)
class ReplayConfig:
    """Size and storage of the replay memory."""

    capacity: int = 100_000
    """Slots (frames) in the ring; one slot per environment step plus one per episode end
    (100k uint8 84x84 frames are 0.7 GB)."""
    frame_shape: tuple[int, int] = (OBS_SIZE, OBS_SIZE)
    """(H, W) of an observation."""
    frame_dtype: str = "uint8"
    """Storage of observations in [0, 1]: ``uint8`` (steps of 1/255, 4 cm at the 10 m range) or ``float16``."""

    def __post_init__(self) -> None:
        if self.capacity < 2:
            raise ValueError(f"ReplayConfig.capacity must be >= 2, got {self.capacity}")
        if self.frame_dtype not in FRAME_DTYPES:
            raise ValueError(
                f"ReplayConfig.frame_dtype must be one of {sorted(FRAME_DTYPES)}, got {self.frame_dtype!r}"
            )


class ReplaySamples(NamedTuple):
    """``n`` sequences of K transitions with their L + K frames (numpy; see :meth:`ReplayBuffer.sample`).

    Target k of a sequence has state window ``frames[:, k : k + L]`` and next-state window
    ``frames[:, k + 1 : k + 1 + L]`` (masks likewise).
    """

    frames: npt.NDArray[Any]
    """(n, L + K, H, W) stored frames (storage dtype; zero where masked); decode with :func:`decode_frames`."""
    frame_mask: npt.NDArray[np.bool_]
    """(n, L + K) True where the frame belongs to the sequence's episode."""
    actions: npt.NDArray[np.int64]
    """(n, K) actions."""
    rewards: npt.NDArray[np.float32]
    """(n, K) rewards (floats, as the environment gave them)."""
    terminated: npt.NDArray[np.bool_]
    """(n, K) True where the transition ended its episode by termination (collision or goal)."""
    target_mask: npt.NDArray[np.bool_]
    """(n, K) True where the transition exists (inside the episode)."""
    frame_episodes: npt.NDArray[np.int64]
    """(n, L + K) episode id of each frame, -1 where masked."""
    starts: npt.NDArray[np.int64]
    """(n,) absolute index of each sequence's first transition."""


def encode_frames(obs: npt.ArrayLike, dtype: str) -> npt.NDArray[Any]:
    """Observations in [0, 1] -> storage dtype (uint8: round(255 x))."""
    arr = np.asarray(obs, dtype=np.float32)
    if dtype == "uint8":
        return np.rint(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8)
    return arr.astype(FRAME_DTYPES[dtype])


def decode_frames(frames: Tensor) -> Tensor:
    """Stored frames (uint8 or float16 tensor, any shape) -> float32 observations."""
    if frames.dtype == torch.uint8:
        return frames.to(torch.float32) / 255.0
    return frames.to(torch.float32)


class ReplayBuffer:
    """The ring described in the module docstring. Feed it with :meth:`start_episode` and :meth:`add`."""

    def __init__(self, config: ReplayConfig | None = None) -> None:
        self.config = cfg = config or ReplayConfig()
        n = cfg.capacity
        self.frames = np.zeros((n, *cfg.frame_shape), dtype=FRAME_DTYPES[cfg.frame_dtype])
        self.episode = np.full(n, -1, dtype=np.int64)
        self.step = np.zeros(n, dtype=np.int64)
        self.action = np.zeros(n, dtype=np.int64)
        self.reward = np.zeros(n, dtype=np.float32)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.has_transition = np.zeros(n, dtype=np.bool_)
        self.written = 0
        """Absolute index of the next slot to write (slots ever written)."""
        self.episodes = 0
        """Episodes started."""
        self._open = False

    # ---- writing ------------------------------------------------------------------------------
    @property
    def oldest(self) -> int:
        """Absolute index of the oldest slot still held."""
        return max(0, self.written - self.config.capacity)

    def _write_frame(self, obs: npt.ArrayLike, step: int) -> None:
        shape = self.config.frame_shape
        arr = np.asarray(obs)
        if arr.shape != shape:
            raise ValueError(f"replay expects observations of shape {shape}, got {arr.shape}")
        j = self.written % self.config.capacity
        self.frames[j] = encode_frames(arr, self.config.frame_dtype)
        self.episode[j] = self.episodes - 1
        self.step[j] = step
        self.action[j] = 0
        self.reward[j] = 0.0
        self.terminated[j] = False
        self.truncated[j] = False
        self.has_transition[j] = False
        self.written += 1

    def start_episode(self, obs: npt.ArrayLike) -> None:
        """Store the first observation of a new episode (an unfinished episode is closed as it is)."""
        self.episodes += 1
        self._write_frame(obs, 0)
        self._open = True

    def add(self, action: int, reward: float, terminated: bool, truncated: bool, next_obs: npt.ArrayLike) -> None:
        """Record the action taken at the latest observation, its outcome and the next observation."""
        if not self._open:
            raise RuntimeError("ReplayBuffer.add() before start_episode(), or after the episode ended")
        j = (self.written - 1) % self.config.capacity
        self.action[j] = int(action)
        self.reward[j] = float(reward)
        self.terminated[j] = bool(terminated)
        self.truncated[j] = bool(truncated)
        self.has_transition[j] = True
        self._write_frame(next_obs, int(self.step[j]) + 1)
        if terminated or truncated:
            self._open = False

    def __len__(self) -> int:
        """Transitions held."""
        return int(self.has_transition.sum())

    # ---- sampling -----------------------------------------------------------------------------
    def sample(self, n: int, window: int, targets: int, rng: np.random.Generator) -> ReplaySamples:
        """``n`` sequences of ``targets`` transitions with ``window``-frame state windows (see the module)."""
        if n < 1 or window < 1 or targets < 1:
            raise ValueError(f"sample needs n, window, targets >= 1, got {n}, {window}, {targets}")
        # candidate starts (absolute, inclusive); once the ring wraps, skip starts whose window reaches
        # into overwritten slots
        lo = 0 if self.oldest == 0 else self.oldest + window - 1
        hi = self.written - 2
        if hi < lo or not self.has_transition.any():
            raise ValueError("the replay memory holds no transition to sample yet")
        cap = self.config.capacity
        starts = np.empty(0, dtype=np.int64)
        for _ in range(1000):
            cand = rng.integers(lo, hi + 1, size=2 * n)
            starts = np.concatenate([starts, cand[self.has_transition[cand % cap]]])
            if len(starts) >= n:
                break
        else:
            raise ValueError("the replay memory holds too few sampleable transitions")
        starts = starts[:n]
        offsets = np.arange(-(window - 1), targets + 1)  # (L + K,)
        absolute = starts[:, None] + offsets[None, :]  # (n, L + K)
        slots = absolute % cap
        ep = self.episode[starts % cap]  # (n,)
        frame_mask = (absolute >= self.oldest) & (absolute < self.written) & (self.episode[slots] == ep[:, None])
        frames = self.frames[slots]  # (n, L + K, H, W): a gather, the storage is not duplicated
        frames[~frame_mask] = 0
        tslots = slots[:, window - 1 : window - 1 + targets]  # (n, K): the transitions' own frames
        target_mask = frame_mask[:, window - 1 : window - 1 + targets] & self.has_transition[tslots]
        return ReplaySamples(
            frames=frames,
            frame_mask=frame_mask,
            actions=np.where(target_mask, self.action[tslots], 0),
            rewards=np.where(target_mask, self.reward[tslots], 0.0).astype(np.float32),
            terminated=target_mask & self.terminated[tslots],
            target_mask=target_mask,
            frame_episodes=np.where(frame_mask, self.episode[slots], -1),
            starts=starts,
        )

    # ---- persistence --------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue exactly (tensors and ints; ``torch.load(weights_only=True)``-safe)."""
        return {
            "capacity": self.config.capacity,
            "frame_shape": list(self.config.frame_shape),
            "frame_dtype": self.config.frame_dtype,
            "written": self.written,
            "episodes": self.episodes,
            "open": self._open,
            "frames": torch.from_numpy(self.frames),
            "episode": torch.from_numpy(self.episode),
            "step": torch.from_numpy(self.step),
            "action": torch.from_numpy(self.action),
            "reward": torch.from_numpy(self.reward),
            "terminated": torch.from_numpy(self.terminated),
            "truncated": torch.from_numpy(self.truncated),
            "has_transition": torch.from_numpy(self.has_transition),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s output; ValueError when it was written with another config."""
        cfg = self.config
        saved = (state["capacity"], tuple(state["frame_shape"]), state["frame_dtype"])
        if saved != (cfg.capacity, cfg.frame_shape, cfg.frame_dtype):
            raise ValueError(
                f"replay state holds capacity/shape/dtype {saved}, this buffer is "
                f"{(cfg.capacity, cfg.frame_shape, cfg.frame_dtype)}"
            )
        for name in ("frames", "episode", "step", "action", "reward", "terminated", "truncated", "has_transition"):
            getattr(self, name)[...] = state[name].numpy()
        self.written = int(state["written"])
        self.episodes = int(state["episodes"])
        self._open = bool(state["open"])
