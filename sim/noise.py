"""The paper's training-time depth degradation: Gaussian blur, random jitter, superpixel replace.

Singla et al. degrade the simulated sensor's depth "with Gaussian blurring, random jitter and
superpixel replace (replacement probability 0.5)" so a controller trained on clean simulated depth
copes with the noisy depth the cGAN predicts. Applied in this order to the 84x84 observation:

1. superpixel replace: SLIC superpixels (scikit-image, ``n_segments`` 64, ``compactness`` 0.1 on
   the 0..1 observation, 4 iterations); each superpixel is replaced by its mean with probability
   ``superpixel_p`` (0.5), like imgaug's ``Superpixels(p_replace=0.5)``;
2. Gaussian blur with sigma drawn uniformly from ``blur_sigma_px``;
3. jitter: a random shift of up to ``jitter_px`` pixels in each axis (edges replicated) plus
   per-pixel Gaussian noise of standard deviation ``pixel_noise``, clipped back into range.

Cost per 84x84 frame on this project's 2-core machine: ~1.3 ms for SLIC, ~0.05 ms for the rest
(``uav-oa bench sim`` reports ``noise_ms``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from skimage.segmentation import slic

from flight.errors import ConfigError

Float32Array = npt.NDArray[np.float32]


@dataclass(frozen=True)
class DepthNoiseConfig:
    """Parameters of :func:`degrade_depth` (defaults follow the paper where it gives a value)."""

    superpixel_p: float = 0.5
    """Probability that a superpixel is replaced by its mean (paper: 0.5)."""
    n_segments: int = 64
    """Approximate number of SLIC superpixels per 84x84 frame."""
    compactness: float = 0.1
    """SLIC compactness on the 0..1 observation scale."""
    slic_iterations: int = 4
    """SLIC k-means iterations (4 converge on depth images; 10 costs twice as much)."""
    blur_sigma_px: tuple[float, float] = (0.3, 1.2)
    """Range of the Gaussian blur sigma (pixels)."""
    jitter_px: int = 2
    """Largest random shift (pixels) in each axis."""
    pixel_noise: float = 0.01
    """Std of per-pixel Gaussian noise, in observation units (1.0 = max depth)."""
    low: float = 0.03
    """Smallest observation value (min depth / max depth)."""
    high: float = 1.0
    """Largest observation value."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.superpixel_p <= 1.0:
            raise ConfigError(f"DepthNoiseConfig.superpixel_p must be in [0, 1], got {self.superpixel_p}")
        if self.n_segments < 1 or self.slic_iterations < 1:
            raise ConfigError("DepthNoiseConfig.n_segments and slic_iterations must be >= 1")
        lo, hi = self.blur_sigma_px
        if not 0.0 <= lo <= hi:
            raise ConfigError(f"DepthNoiseConfig.blur_sigma_px must be an ordered range >= 0, got {self.blur_sigma_px}")
        if self.jitter_px < 0 or self.pixel_noise < 0:
            raise ConfigError("DepthNoiseConfig.jitter_px and pixel_noise must be >= 0")


def superpixel_replace(obs: Float32Array, rng: np.random.Generator, cfg: DepthNoiseConfig) -> Float32Array:
    """Replace each SLIC superpixel by its mean with probability ``cfg.superpixel_p``."""
    if cfg.superpixel_p <= 0.0:
        return obs
    seg = slic(
        obs.astype(np.float64),
        n_segments=cfg.n_segments,
        compactness=cfg.compactness,
        channel_axis=None,
        start_label=0,
        max_num_iter=cfg.slic_iterations,
    )
    n = int(seg.max()) + 1
    sums = np.bincount(seg.ravel(), weights=obs.ravel().astype(np.float64), minlength=n)
    counts = np.bincount(seg.ravel(), minlength=n)
    means = (sums / np.maximum(counts, 1)).astype(np.float32)
    replace = rng.random(n) < cfg.superpixel_p
    return np.where(replace[seg], means[seg], obs).astype(np.float32)


def degrade_depth(obs: npt.ArrayLike, rng: np.random.Generator, cfg: DepthNoiseConfig | None = None) -> Float32Array:
    """One noisy copy of a (H, W) observation; deterministic given the generator state."""
    c = cfg or DepthNoiseConfig()
    x = np.asarray(obs, dtype=np.float32)
    if x.ndim != 2:
        raise ValueError(f"degrade_depth expects a (H, W) observation, got shape {x.shape}")
    x = superpixel_replace(x, rng, c)
    sigma = float(rng.uniform(*c.blur_sigma_px))
    if sigma > 0.05:
        x = np.asarray(cv2.GaussianBlur(x, (0, 0), sigmaX=sigma, borderType=cv2.BORDER_REPLICATE), np.float32)
    if c.jitter_px > 0:
        dx, dy = (int(v) for v in rng.integers(-c.jitter_px, c.jitter_px + 1, size=2))
        if dx or dy:
            shift = np.array([[1, 0, dx], [0, 1, dy]], dtype=np.float32)
            x = np.asarray(
                cv2.warpAffine(x, shift, (x.shape[1], x.shape[0]), borderMode=cv2.BORDER_REPLICATE), np.float32
            )
    if c.pixel_noise > 0:
        x = x + rng.normal(0.0, c.pixel_noise, size=x.shape).astype(np.float32)
    return np.clip(x, c.low, c.high).astype(np.float32)
