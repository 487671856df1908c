"""Metric depth -> the controller's 84x84 observation, and the history of the last L observations.

Scaling (the contract every network of this project was trained with): the depth in metres is
clipped to ``[min_depth_m, max_depth_m]`` and divided by ``max_depth_m``, so the observation lies in
``[0.03, 1.0]`` for the default 0.3-10 m range. Returns beyond range, or with no hit (inf/NaN), read
as ``max_depth_m`` (free space); returns nearer than ``min_depth_m`` read as ``min_depth_m``
(an obstacle is right there: treating it as free would be the unsafe choice).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from flight.errors import ConfigError

Float32Array = npt.NDArray[np.float32]
BoolArray = npt.NDArray[np.bool_]

OBS_SIZE = 84
"""Observation side length (pixels), as in the paper and DQN."""
HISTORY_LENGTH = 10
"""L, the number of past observations the recurrent controllers see (paper: L = 10)."""


@dataclass(frozen=True)
class ObservationConfig:
    """How metric depth becomes the network input."""

    size: int = OBS_SIZE
    """Side of the square observation (pixels)."""
    min_depth_m: float = 0.3
    """Nearest depth kept (m); nearer is read as this."""
    max_depth_m: float = 10.0
    """Farthest depth kept (m); the normalising constant."""

    def __post_init__(self) -> None:
        if self.size < 8:
            raise ConfigError(f"ObservationConfig.size must be >= 8, got {self.size}")
        if not 0.0 < self.min_depth_m < self.max_depth_m:
            raise ConfigError(
                f"ObservationConfig needs 0 < min_depth_m < max_depth_m, got {self.min_depth_m}, {self.max_depth_m}"
            )


def depth_to_observation(depth_m: npt.ArrayLike, config: ObservationConfig | None = None) -> Float32Array:
    """(H, W) metric depth -> (size, size) float32 observation in ``[min/max, 1]``.

    Images of another size are resampled with area averaging (the whole frame is kept; a 4:3 frame is
    squashed to a square, matching :meth:`flight.camera.CameraModel.resized`).
    """
    cfg = config or ObservationConfig()
    depth = np.asarray(depth_m, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth must be a 2-D (H, W) array in metres, got shape {depth.shape}")
    clean = np.where(np.isfinite(depth), depth, cfg.max_depth_m).astype(np.float32)
    np.clip(clean, cfg.min_depth_m, cfg.max_depth_m, out=clean)
    if clean.shape != (cfg.size, cfg.size):
        import cv2  # deferred: `uav-oa --help` imports flight.observation and must load no cv2 (test_cli_startup)

        clean = np.asarray(cv2.resize(clean, (cfg.size, cfg.size), interpolation=cv2.INTER_AREA), dtype=np.float32)
    return (clean / np.float32(cfg.max_depth_m)).astype(np.float32)


def observation_to_depth(obs: npt.ArrayLike, config: ObservationConfig | None = None) -> Float32Array:
    """Inverse of the scaling of :func:`depth_to_observation` (metres), for plots and checks."""
    cfg = config or ObservationConfig()
    return (np.asarray(obs, dtype=np.float32) * np.float32(cfg.max_depth_m)).astype(np.float32)


class History:
    """The last ``length`` observations, oldest first, zero-padded at the start of an episode.

    ``mask[i]`` is True where slot ``i`` holds a real observation; padding slots are zeros and False.
    """

    def __init__(self, length: int = HISTORY_LENGTH, shape: tuple[int, int] = (OBS_SIZE, OBS_SIZE)) -> None:
        if length < 1:
            raise ConfigError(f"History length must be >= 1, got {length}")
        self.length = length
        self.shape = shape
        self._frames = np.zeros((length, *shape), dtype=np.float32)
        self._count = 0

    def reset(self) -> None:
        """Forget everything (start of an episode)."""
        self._frames[:] = 0.0
        self._count = 0

    def push(self, obs: npt.ArrayLike) -> None:
        """Append the newest observation, dropping the oldest."""
        arr = np.asarray(obs, dtype=np.float32)
        if arr.shape != self.shape:
            raise ValueError(f"History expects observations of shape {self.shape}, got {arr.shape}")
        self._frames[:-1] = self._frames[1:]
        self._frames[-1] = arr
        self._count = min(self._count + 1, self.length)

    @property
    def frames(self) -> Float32Array:
        """(L, H, W) copy of the stacked observations, oldest first."""
        return self._frames.copy()

    @property
    def mask(self) -> BoolArray:
        """(L,) validity mask, oldest first."""
        m = np.zeros(self.length, dtype=bool)
        if self._count:
            m[-self._count :] = True
        return m

    def __len__(self) -> int:
        return self._count
