"""The paper's offline augmentation of RGB-D pairs: random flip, jitter, and random brightness,
saturation, contrast and sharpness. Pure functions of arrays and a numpy ``Generator``.

Geometry (applied identically to RGB and depth, so the pair stays registered):

* flip: horizontal mirror with probability ``flip_p`` (a mirrored scene is a valid scene);
* jitter (pix2pix's "resize to 286, random crop 256"): the native frame is resized to ``S * s``
  with ``s ~ U(1, 1 + jitter_scale)`` and a random ``S x S`` window is cut from it -- a small random
  zoom plus translation. Planar depth of a pixel does not change under a crop or a zoom, so the
  depth values stay metric; only the field of view narrows by up to ``jitter_scale``.

Photometry (RGB only; PIL ``ImageEnhance`` semantics, in random order, factors ~ U(lo, hi)):

* brightness ``b``: ``x * b``;
* contrast ``c``: ``mean + (x - mean) * c`` with ``mean`` the image's mean grey level;
* saturation ``s``: ``grey + (x - grey) * s`` per pixel (ITU-R 601 luma);
* sharpness ``k``: ``smooth + (x - smooth) * k`` with PIL's 3x3 smoothing kernel (``k < 1`` blurs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

U8 = npt.NDArray[np.uint8]
F32 = npt.NDArray[np.float32]

_LUMA = np.array([0.299, 0.587, 0.114], dtype=np.float32)
_SMOOTH = np.array([[1, 1, 1], [1, 5, 1], [1, 1, 1]], dtype=np.float32) / 13.0


@dataclass(frozen=True)
class AugmentConfig:
    """Ranges of the random augmentation."""

    flip_p: float = 0.5
    """Probability of a horizontal flip."""
    jitter_scale: float = 0.15
    """Largest extra zoom before the random crop (0.15: resize to 1.15 S, crop S)."""
    brightness: tuple[float, float] = (0.7, 1.3)
    contrast: tuple[float, float] = (0.7, 1.3)
    saturation: tuple[float, float] = (0.5, 1.5)
    sharpness: tuple[float, float] = (0.2, 2.0)


@dataclass(frozen=True)
class AugmentParams:
    """One draw of the augmentation (what a sample's manifest row records)."""

    flip: bool
    scale: float
    crop_x: float
    """Crop offset as a fraction (0..1) of the free margin."""
    crop_y: float
    brightness: float
    contrast: float
    saturation: float
    sharpness: float
    order: tuple[int, ...]
    """Order of the four photometric ops (0 brightness, 1 contrast, 2 saturation, 3 sharpness)."""


IDENTITY = AugmentParams(False, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, (0, 1, 2, 3))
"""No augmentation: the plain resize of the native frame (what the held-out sets use)."""


def draw_params(rng: np.random.Generator, cfg: AugmentConfig) -> AugmentParams:
    """One random draw."""
    flip = bool(rng.random() < cfg.flip_p)
    scale = float(1.0 + rng.uniform(0.0, cfg.jitter_scale))
    crop_x, crop_y = float(rng.random()), float(rng.random())
    return draw_photometric(rng, cfg, flip=flip, scale=scale, crop_x=crop_x, crop_y=crop_y)


def draw_photometric(rng: np.random.Generator, cfg: AugmentConfig, flip: bool = False, scale: float = 1.0,
                     crop_x: float = 0.0, crop_y: float = 0.0) -> AugmentParams:
    """The four colour factors and their order drawn from ``rng`` (in that order), beside the given geometry
    (default: none), for augmentations that draw their own geometry."""
    return AugmentParams(
        flip=flip, scale=scale, crop_x=crop_x, crop_y=crop_y,
        brightness=float(rng.uniform(*cfg.brightness)),
        contrast=float(rng.uniform(*cfg.contrast)),
        saturation=float(rng.uniform(*cfg.saturation)),
        sharpness=float(rng.uniform(*cfg.sharpness)),
        order=tuple(int(i) for i in rng.permutation(4)),
    )


def resize_pair(rgb: U8, depth: F32, width: int, height: int) -> tuple[U8, F32]:
    """Native RGB-D -> (height, width): RGB area-averaged (as the estimator's preprocessing), depth
    nearest-neighbour (true sensor values, no mixed depths across edges; ``inf`` stays ``inf``)."""
    r = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    d = cv2.resize(depth, (width, height), interpolation=cv2.INTER_NEAREST)
    return np.ascontiguousarray(r, dtype=np.uint8), np.ascontiguousarray(d, dtype=np.float32)


def _zoomed_side(size: int, p: AugmentParams) -> int:
    return max(size, round(size * p.scale))


def _crop_flip(x: npt.NDArray[Any], size: int, p: AugmentParams) -> npt.NDArray[Any]:
    """The crop and flip of ``p`` on a frame already zoomed to :func:`_zoomed_side`."""
    margin = x.shape[0] - size
    x0 = min(margin, int(p.crop_x * (margin + 1)))
    y0 = min(margin, int(p.crop_y * (margin + 1)))
    x = x[y0 : y0 + size, x0 : x0 + size]
    return np.ascontiguousarray(x[:, ::-1] if p.flip else x)


def geometric(rgb: U8, depth: F32, size: int, p: AugmentParams) -> tuple[U8, F32]:
    """Native frame -> (size, size) pair after the zoom, crop and flip of ``p``."""
    big = _zoomed_side(size, p)
    r, d = resize_pair(rgb, depth, big, big)
    return _crop_flip(r, size, p), _crop_flip(d, size, p)


def geometric_labels(labels: U8, size: int, p: AugmentParams) -> U8:
    """A native per-pixel label map (:mod:`sim.surfaces`) through the same zoom, crop and flip as
    :func:`geometric`'s depth (nearest-neighbour), so each label stays on its depth pixel."""
    big = _zoomed_side(size, p)
    resized = cv2.resize(np.ascontiguousarray(labels, dtype=np.uint8), (big, big), interpolation=cv2.INTER_NEAREST)
    return _crop_flip(resized, size, p)


def adjust_brightness(x: F32, f: float) -> F32:
    """PIL Brightness on float RGB in 0..255."""
    return x * np.float32(f)


def adjust_contrast(x: F32, f: float) -> F32:
    """PIL Contrast: blend with the mean grey level."""
    mean = np.float32((x @ _LUMA).mean())
    return np.asarray(mean + (x - mean) * np.float32(f), dtype=np.float32)


def adjust_saturation(x: F32, f: float) -> F32:
    """PIL Color: blend with the per-pixel grey."""
    grey = (x @ _LUMA)[..., None]
    return np.asarray(grey + (x - grey) * np.float32(f), dtype=np.float32)


def adjust_sharpness(x: F32, f: float) -> F32:
    """PIL Sharpness: blend with the 3x3-smoothed image (border pixels keep their value, as in PIL)."""
    smooth = cv2.filter2D(x, -1, _SMOOTH, borderType=cv2.BORDER_REPLICATE)
    smooth[0, :], smooth[-1, :], smooth[:, 0], smooth[:, -1] = x[0, :], x[-1, :], x[:, 0], x[:, -1]
    return np.asarray(smooth + (x - smooth) * np.float32(f), dtype=np.float32)


_OPS = (adjust_brightness, adjust_contrast, adjust_saturation, adjust_sharpness)


def photometric(rgb: U8, p: AugmentParams) -> U8:
    """RGB after the four colour ops of ``p`` (clipped back to uint8)."""
    factors = (p.brightness, p.contrast, p.saturation, p.sharpness)
    x = rgb.astype(np.float32)
    for i in p.order:
        x = _OPS[i](x, factors[i])
        np.clip(x, 0.0, 255.0, out=x)
    return np.asarray(np.rint(x), dtype=np.uint8)


def augment_pair(rgb: U8, depth: F32, size: int, p: AugmentParams) -> tuple[U8, F32]:
    """Native RGB-D -> augmented (size, size) pair."""
    r, d = geometric(rgb, depth, size, p)
    if p != IDENTITY:
        r = photometric(r, p)
    return r, d
