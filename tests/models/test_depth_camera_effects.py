"""Camera effects: each changes the image as it should, none touches its input, all are deterministic and
bounded; H.264 through ffmpeg codes each frame on its own."""

from __future__ import annotations

import shutil
from dataclasses import replace

import cv2
import numpy as np
import pytest

from models.depth.camera_effects import (
    EFFECT_COLUMNS,
    NO_EFFECTS,
    EffectParams,
    apply_effects,
    disc_kernel,
    effect_row,
    linear_to_srgb,
    motion_kernel,
    srgb_to_linear,
)
from models.depth.randomize import EffectRanges, draw_effects


def _scene(seed: int = 0, h: int = 60, w: int = 80) -> np.ndarray:
    """A smooth linear image with some edges (values 0.05..0.6)."""
    rng = np.random.default_rng(seed)
    base = cv2.resize(rng.uniform(0.05, 0.6, (6, 8, 3)).astype(np.float32), (w, h), interpolation=cv2.INTER_NEAREST)
    return np.asarray(base, dtype=np.float32)


def _luma(img: np.ndarray) -> np.ndarray:
    return np.asarray(img, np.float64) @ np.array([0.2126, 0.7152, 0.0722])


def test_no_effects_is_the_plain_srgb_encoding_and_the_input_is_untouched() -> None:
    x = _scene()
    before = x.copy()
    out = apply_effects(x, NO_EFFECTS)
    assert out.dtype == np.uint8 and out.shape == x.shape
    assert np.array_equal(out, np.rint(linear_to_srgb(x) * 255).astype(np.uint8))
    assert np.array_equal(x, before)
    assert np.abs(srgb_to_linear(out) - x).max() < 0.01  # the two encodings invert each other


def test_exposure_white_balance_gamma_and_saturation() -> None:
    x = _scene()
    dark = apply_effects(x, EffectParams(exposure=0.05))
    bright = apply_effects(x, EffectParams(exposure=0.4))
    assert _luma(srgb_to_linear(dark)).mean() == pytest.approx(0.05, rel=0.1)
    assert _luma(bright).mean() > _luma(dark).mean() + 60
    warm = apply_effects(x, EffectParams(white_balance=(1.5, 1.0, 0.6))).astype(float)
    plain = apply_effects(x, NO_EFFECTS).astype(float)
    assert warm[..., 0].mean() > plain[..., 0].mean() + 10 and warm[..., 2].mean() < plain[..., 2].mean() - 10
    assert abs(warm[..., 1].mean() - plain[..., 1].mean()) < 1
    assert apply_effects(x, EffectParams(gamma=1.25)).mean() < plain.mean() - 5  # a darker tone curve
    grey = apply_effects(x, EffectParams(saturation=0.0)).astype(int)
    assert np.abs(grey[..., 0] - grey[..., 2]).max() <= 1


def test_vignetting_darkens_the_corners_only() -> None:
    flat = np.full((60, 80, 3), 0.3, np.float32)
    out = apply_effects(flat, EffectParams(vignetting=0.4)).astype(float)
    plain = apply_effects(flat, NO_EFFECTS).astype(float)
    assert abs(out[30, 40].mean() - plain[30, 40].mean()) <= 1
    corner = srgb_to_linear(out[:1, :1].astype(np.uint8)).mean()
    assert corner == pytest.approx(0.3 * 0.6, rel=0.05)  # 40 % of the light lost there
    assert np.all(np.diff(out[30, 40:, 0]) <= 0)  # falls off monotonically towards the side


def test_motion_blur_smears_along_its_direction_and_defocus_everywhere() -> None:
    stripes = np.zeros((60, 80, 3), np.float32)
    stripes[:, ::4] = 0.8  # vertical stripes: only a horizontal blur removes them
    along = apply_effects(stripes, EffectParams(motion_px=6.0, motion_angle_deg=0.0)).astype(float)
    across = apply_effects(stripes, EffectParams(motion_px=6.0, motion_angle_deg=90.0)).astype(float)
    assert np.abs(np.diff(along, axis=1)).mean() < 0.3 * np.abs(np.diff(across, axis=1)).mean()
    for k in (motion_kernel(5.5, 33.0), disc_kernel(2.0)):
        assert k.sum() == pytest.approx(1.0) and (k >= 0).all()
    x = _scene()
    sharp = apply_effects(x, NO_EFFECTS).astype(np.float32)
    soft = apply_effects(x, EffectParams(defocus_px=2.0)).astype(np.float32)
    assert cv2.Laplacian(soft, cv2.CV_32F).var() < 0.5 * cv2.Laplacian(sharp, cv2.CV_32F).var()
    assert abs(soft.mean() - sharp.mean()) < 2


def test_noise_is_seeded_and_signal_dependent() -> None:
    flat = np.full((60, 80, 3), 0.2, np.float32)
    p = EffectParams(shot_noise=0.03, read_noise=0.01, noise_seed=7)
    a, b = apply_effects(flat, p), apply_effects(flat, p)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, apply_effects(flat, replace(p, noise_seed=8)))
    assert a.astype(float).std() > 3 and abs(a.astype(float).mean() - apply_effects(flat, NO_EFFECTS).mean()) < 2
    brighter = apply_effects(np.full((60, 80, 3), 0.6, np.float32), replace(p, read_noise=0.0))
    darker = apply_effects(np.full((60, 80, 3), 0.05, np.float32), replace(p, read_noise=0.0))
    assert srgb_to_linear(brighter).std() > srgb_to_linear(darker).std()  # shot noise grows with the signal


def test_jpeg_artefacts_grow_as_the_quality_falls() -> None:
    x = _scene()
    plain = apply_effects(x, NO_EFFECTS).astype(float)
    err = {q: np.abs(apply_effects(x, EffectParams(jpeg_quality=q)).astype(float) - plain).mean() for q in (20, 90)}
    assert 0 < err[90] < err[20] < 25


def test_drawn_effects_stay_in_their_ranges_and_images_stay_bounded() -> None:
    cfg = EffectRanges()
    rng = np.random.default_rng(3)
    x = _scene() * 3.0  # a render's linear values may exceed 1
    for _ in range(25):
        p = draw_effects(rng, cfg)
        assert cfg.exposure[0] <= p.exposure <= cfg.exposure[1]
        assert p.motion_px == 0.0 or cfg.motion_px[0] <= p.motion_px <= cfg.motion_px[1]
        assert p.defocus_px == 0.0 or cfg.defocus_px[0] <= p.defocus_px <= cfg.defocus_px[1]
        assert p.jpeg_quality == 0 or cfg.jpeg_quality[0] <= p.jpeg_quality <= cfg.jpeg_quality[1]
        assert p.h264_qp == 0 or p.h264_qp in cfg.h264_qp
        assert len(effect_row(p)) == len(EFFECT_COLUMNS)
        out = apply_effects(x, p)
        assert out.dtype == np.uint8 and out.shape == x.shape and 5 < out.mean() < 250


def test_h264_codes_each_frame_on_its_own() -> None:
    """The set-up command installs ffmpeg, so a missing one fails here rather than skipping the H.264 path."""
    assert shutil.which("ffmpeg") is not None, "ffmpeg is not installed (the README's set-up installs it)"
    from models.depth.h264 import h264_frames, h264_roundtrip

    frames = [apply_effects(_scene(s, 48, 64), NO_EFFECTS) for s in range(3)]
    both = h264_roundtrip(np.stack(frames), 34)
    alone = h264_roundtrip(np.stack(frames[2:]), 34)
    assert np.array_equal(both[2], alone[0])  # the batch does not matter: the export stays deterministic
    err = np.abs(both.astype(float) - np.stack(frames)).mean()
    assert 0.2 < err < 10
    mixed = h264_frames(frames, [0, 42, 34])
    assert np.array_equal(mixed[0], frames[0]) and np.array_equal(mixed[2], both[2])
    assert np.abs(mixed[1].astype(float) - frames[1]).mean() > err  # a coarser QP, larger artefacts
