"""Augmented copies of real RGB-D pairs for fine-tuning: a few dozen frames of one room seen at more
distances, from more positions in the frame and in more light than they were recorded.

*Distance* is changed by the canonical-camera transform (Metric3D, Yin et al. 2023: depth labels scale with
the ratio of focal lengths): the image is claimed at focal lengths ``f / s`` and its depth at ``d / s``. In
the network's camera (:mod:`~models.depth.real.mapping`) every object then spans ``s`` times its recorded
angle at ``1 / s`` times its recorded distance, which is how an object of that real size looks from there,
so the cue the network reads distance from (how large things look) stays true to metres. Nothing is
resampled here: the mapping into the network's camera is the one resampling, as for an unaugmented pair.

*Position*: the principal point moves by up to ``shift`` of the image's width and height, which moves the
image within the network's frame (the frame around it is filled as always).

*Part of the view* (``crop`` below 1, off by default): the copy keeps a window of ``c`` times the image's
width and height, ``c`` uniform in ``[crop, 1]``, at a uniform place, with its principal point moved by the
window's corner, so it is embedded where its rays fall and at the recording's focal length: a narrower camera
looking the same way, things at their true size and distance. Why: a few dozen frames of one room can be
learned by their whole layout; a window shows the same things in other company.

*Light*: the paper's photometric ops (:func:`models.depth.augment.photometric`: brightness, contrast,
saturation, sharpness, in random order), on the colour image only.

*Another camera* (``camera``, off by default): the image taken back to linear light and through another
camera's effects (:mod:`models.depth.camera_effects`: auto-exposure, shot and read noise, white balance,
vignetting, motion and defocus blur, tone curve, saturation, JPEG), drawn from the simulated randomiser's
ranges (:class:`models.depth.randomize.EffectRanges`, blur lengths in pixels of the recorded image) less its
H.264 share, which works on batches of frames. Drawn from a generator spawned from the copies' own, so the
copies are seen at the same zoom, place and light with or without it.

Pure functions of a pair and a numpy ``Generator``, so a run's copies follow from its seed alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from models.depth.augment import AugmentConfig, AugmentParams, draw_photometric, photometric
from models.depth.camera_effects import NO_EFFECTS, EffectParams, apply_effects, srgb_to_linear
from models.depth.randomize import EffectRanges, draw_effects
from models.depth.real.source import RealPair


@dataclass(frozen=True)
class RealAugmentConfig:
    """Ranges of the real-pair augmentation."""

    zoom: tuple[float, float] = (0.8, 1.25)
    """``s``, log-uniform: the image shown ``s`` times larger at ``1 / s`` times the depth."""
    shift: float = 0.08
    """Largest move of the principal point, as a fraction of the image's width (x) and height (y)."""
    photometric: AugmentConfig = field(default_factory=AugmentConfig)
    """Brightness, contrast, saturation and sharpness ranges (its flip and jitter are not used here)."""
    camera: EffectRanges | None = None
    """Another camera's effects on each copy (None: none); its H.264 share is not used here."""
    crop: float = 1.0
    """The smallest window kept, as a fraction of the width and of the height (1: the whole image, no draw)."""

    def __post_init__(self) -> None:
        lo, hi = self.zoom
        if not 0.0 < lo <= hi or not 0.0 <= self.shift < 0.5:
            raise ValueError(f"RealAugmentConfig: zoom must be 0 < lo <= hi and shift in [0, 0.5), got "
                             f"{self.zoom}, {self.shift}")
        if not 0.1 <= self.crop <= 1.0:
            raise ValueError(f"RealAugmentConfig: crop must be in [0.1, 1], got {self.crop}")


@dataclass(frozen=True)
class RealAugmentDraw:
    """One draw: the zoom, the principal point's move (pixels) and the colour ops."""

    zoom: float
    dx_px: float
    dy_px: float
    colour: AugmentParams
    effects: EffectParams = NO_EFFECTS
    """Another camera's effects, applied before the colour ops (:data:`NO_EFFECTS`: none)."""
    window: tuple[int, int, int, int] | None = None
    """The part kept, ``(x0, y0, width, height)`` in pixels (None: the whole image)."""


def draw(rng: np.random.Generator, width: int, height: int, cfg: RealAugmentConfig,
         effects_rng: np.random.Generator | None = None) -> RealAugmentDraw:
    """One random draw for an image of ``width`` x ``height`` pixels; the other camera's effects, if
    ``cfg.camera``, from ``effects_rng`` (default ``rng``, after the rest)."""
    lo, hi = cfg.zoom
    zoom = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    dx, dy = (float(v) for v in rng.uniform(-cfg.shift, cfg.shift, 2))
    colour = draw_photometric(rng, cfg.photometric)
    effects = NO_EFFECTS
    if cfg.camera is not None:
        effects = replace(draw_effects(effects_rng or rng, cfg.camera), h264_qp=0)
    window = None
    if cfg.crop < 1.0:  # drawn last, so the other draws are those of the same seed without it
        c = float(rng.uniform(cfg.crop, 1.0))
        cw, ch = max(1, round(c * width)), max(1, round(c * height))
        x0, y0 = int(rng.integers(0, width - cw + 1)), int(rng.integers(0, height - ch + 1))
        window = (x0, y0, cw, ch)
    return RealAugmentDraw(zoom, dx * width, dy * height, colour, effects, window)


def apply(pair: RealPair, d: RealAugmentDraw) -> RealPair:
    """``pair`` under draw ``d``: its window kept (the principal point moved by the window's corner), intrinsics
    ``f / s`` and the principal point moved, depth ``/ s`` (masked pixels stay masked), the image through the
    other camera's effects, if any, then its colours changed."""
    k = pair.intrinsics
    rgb, depth_m, valid = pair.rgb, pair.depth_m, pair.valid
    x0, y0 = 0, 0
    if d.window is not None:
        x0, y0, cw, ch = d.window
        rows, cols = slice(y0, y0 + ch), slice(x0, x0 + cw)
        rgb, depth_m, valid = rgb[rows, cols], depth_m[rows, cols], valid[rows, cols]
        k = replace(k, size=None if k.size is None else (cw, ch))
    intr = replace(k, fx=k.fx / d.zoom, fy=k.fy / d.zoom, cx=k.cx - x0 + d.dx_px, cy=k.cy - y0 + d.dy_px,
                   origin=f"{k.origin} (augmented)")
    depth = np.asarray(depth_m / np.float32(d.zoom), np.float32)
    rgb = rgb if d.effects == NO_EFFECTS else apply_effects(srgb_to_linear(rgb), d.effects)
    return RealPair(f"{pair.name} (augmented)", photometric(np.ascontiguousarray(rgb), d.colour), depth,
                    np.ascontiguousarray(valid), intr)


def augmented(pair: RealPair, copies: int, rng: np.random.Generator,
              cfg: RealAugmentConfig | None = None) -> list[RealPair]:
    """``copies`` augmented versions of ``pair``, drawn in order from ``rng`` (the other camera's effects from a
    generator spawned from it, which leaves ``rng``'s stream as it is)."""
    c = cfg or RealAugmentConfig()
    h, w = pair.depth_m.shape
    effects_rng = rng.spawn(1)[0] if c.camera is not None else None
    return [apply(pair, draw(rng, w, h, c, effects_rng)) for _ in range(copies)]
