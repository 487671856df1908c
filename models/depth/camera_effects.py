"""What a real camera does to an image, as a pure function of a linear RGB image and :class:`EffectParams`.

Why: a network trained on clean renders meets noise, blur, colour casts, vignetting and compression on
a real camera. The order follows the light: optics (vignetting, motion blur, defocus), the sensor
(auto-exposure to a target mean luminance, shot and read noise, clipping), the image processor (white
balance gains, sRGB encoding with a tone exponent, saturation, 8-bit quantisation) and finally JPEG.
H.264 works on a batch of frames, through ffmpeg (:mod:`models.depth.h264`). Depth is no input or
output here: the effects change the image and nothing else. The noise comes from ``noise_seed``, so
an image and its parameters give one result.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass

import cv2
import numpy as np
import numpy.typing as npt

U8 = npt.NDArray[np.uint8]
F32 = npt.NDArray[np.float32]

_LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)


@dataclass(frozen=True)
class EffectParams:
    """One image's camera effects (each at its neutral value does nothing)."""

    exposure: float = 0.0
    """Mean linear luminance the auto-exposure scales the image to (0: no exposure change)."""
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Gains on R, G, B."""
    vignetting: float = 0.0
    """Fraction of the light lost in the image's corners (0..1), falling off as ``1 / (1 + k r^2)^2``."""
    motion_px: float = 0.0
    """Length of a straight motion blur (pixels; 0: none)."""
    motion_angle_deg: float = 0.0
    defocus_px: float = 0.0
    """Radius of a defocus disc (pixels; 0: none)."""
    shot_noise: float = 0.0
    """Signal-dependent noise: standard deviation ``shot_noise * sqrt(x)`` at linear value ``x``."""
    read_noise: float = 0.0
    """Signal-independent noise (standard deviation, linear)."""
    gamma: float = 1.0
    """Exponent on the sRGB values (the camera's tone curve)."""
    saturation: float = 1.0
    jpeg_quality: int = 0
    """JPEG quality 1..100 (0: not compressed)."""
    h264_qp: int = 0
    """H.264 constant QP of :mod:`models.depth.h264` (0: not encoded); not applied by :func:`apply_effects`."""
    noise_seed: int = 0


NO_EFFECTS = EffectParams()

EFFECT_COLUMNS = ("exposure", "wb_r", "wb_g", "wb_b", "vignetting", "motion_px", "motion_angle_deg", "defocus_px",
                  "shot_noise", "read_noise", "gamma", "saturation", "jpeg_quality", "h264_qp")
"""The columns of an :func:`effect_row` (the shards' ``effects`` array)."""


def effect_row(p: EffectParams) -> list[float]:
    """The parameters as a flat row (:data:`EFFECT_COLUMNS`; the noise seed left out)."""
    values = astuple(p)
    return [float(values[0]), *map(float, values[1]), *map(float, values[2:-1])]


# ---- sRGB -----------------------------------------------------------------------------------------


def srgb_to_linear(rgb: U8) -> F32:
    """8-bit sRGB -> linear float32 in [0, 1]."""
    c = np.asarray(rgb, dtype=np.float32) / np.float32(255.0)
    return np.asarray(np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4), dtype=np.float32)


def linear_to_srgb(x: npt.ArrayLike) -> F32:
    """Linear values (clipped to [0, 1]) -> sRGB values in [0, 1] (float32)."""
    c = np.clip(np.asarray(x, dtype=np.float32), 0.0, 1.0)
    return np.asarray(np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1.0 / 2.4) - 0.055), dtype=np.float32)


# ---- the effects, one by one (float32 linear images in, new arrays out) -----------------------------


def vignette(x: F32, strength: float) -> F32:
    """Darken towards the corners: ``1 / (1 + k r^2)^2`` with ``r`` 1 at a corner and ``1 - strength`` there."""
    if strength <= 0.0:
        return x.copy()
    h, w = x.shape[:2]
    k = math.sqrt(1.0 / (1.0 - min(strength, 0.99))) - 1.0
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
    f = 1.0 / (1.0 + k * r2) ** 2
    return np.asarray(x * f[..., None], dtype=np.float32)


def motion_kernel(length_px: float, angle_deg: float) -> F32:
    """A normalised line kernel of ``length_px`` at ``angle_deg`` (counter-clockwise from +x)."""
    half = max(1, math.ceil(length_px / 2.0))
    size = 2 * half + 1
    k = np.zeros((size, size), dtype=np.float32)
    a = math.radians(angle_deg)
    for s in np.linspace(-length_px / 2.0, length_px / 2.0, max(2, math.ceil(length_px * 4))):
        px, py = half + s * math.cos(a), half - s * math.sin(a)
        i0, j0 = math.floor(px), math.floor(py)
        fx, fy = px - i0, py - j0
        for dj, wy in ((0, 1.0 - fy), (1, fy)):
            for di, wx in ((0, 1.0 - fx), (1, fx)):
                if 0 <= j0 + dj < size and 0 <= i0 + di < size:
                    k[j0 + dj, i0 + di] += wx * wy
    return np.asarray(k / k.sum(), dtype=np.float32)


def disc_kernel(radius_px: float) -> F32:
    """A normalised defocus disc of ``radius_px``, its rim anti-aliased."""
    half = max(1, math.ceil(radius_px))
    yy, xx = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float32)
    k = np.clip(radius_px + 0.5 - np.hypot(xx, yy), 0.0, 1.0)
    return np.asarray(k / k.sum(), dtype=np.float32)


def blur(x: F32, kernel: F32) -> F32:
    """Convolve each channel (borders reflected)."""
    return np.asarray(cv2.filter2D(x, -1, kernel, borderType=cv2.BORDER_REFLECT), dtype=np.float32)


def expose(x: F32, target: float) -> F32:
    """Scale to a mean linear luminance of ``target`` (an auto-exposure; 0 leaves the image)."""
    if target <= 0.0:
        return x.copy()
    mean = float((x @ _LUMA).mean())
    return np.asarray(x * np.float32(target / max(mean, 1e-6)), dtype=np.float32)


def add_noise(x: F32, shot: float, read: float, seed: int) -> F32:
    """Shot and read noise on the linear signal, then the sensor's clipping to [0, 1]."""
    if shot <= 0.0 and read <= 0.0:
        return np.clip(x, 0.0, 1.0)
    rng = np.random.default_rng(seed)
    sd = np.sqrt(np.float32(shot) ** 2 * np.clip(x, 0.0, None) + np.float32(read) ** 2)
    return np.clip(x + sd * rng.standard_normal(x.shape, dtype=np.float32), 0.0, 1.0)


def jpeg(rgb: U8, quality: int) -> U8:
    """An encode and decode at ``quality`` (OpenCV's libjpeg, 4:2:0)."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    decoded = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
    if decoded is None:
        raise ValueError(f"JPEG coding failed (quality {quality})")
    return np.ascontiguousarray(cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def apply_effects(linear: npt.ArrayLike, p: EffectParams) -> U8:
    """Linear (H, W, 3) RGB (not necessarily within [0, 1]) -> the camera's 8-bit sRGB image.

    The input is not modified; :data:`NO_EFFECTS` gives the plain sRGB encoding of the clipped image.
    """
    x = np.array(linear, dtype=np.float32, copy=True)
    x = vignette(x, p.vignetting)
    if p.motion_px > 0.0:
        x = blur(x, motion_kernel(p.motion_px, p.motion_angle_deg))
    if p.defocus_px > 0.0:
        x = blur(x, disc_kernel(p.defocus_px))
    x = expose(x, p.exposure)
    x = add_noise(x, p.shot_noise, p.read_noise, p.noise_seed)
    x = np.clip(x * np.asarray(p.white_balance, dtype=np.float32), 0.0, 1.0)
    s = linear_to_srgb(x)
    if p.gamma != 1.0:
        s = np.power(s, np.float32(p.gamma))
    if p.saturation != 1.0:
        grey = (s @ _LUMA)[..., None]
        s = np.clip(grey + (s - grey) * np.float32(p.saturation), 0.0, 1.0)
    out = np.asarray(np.rint(s * 255.0), dtype=np.uint8)
    return jpeg(out, p.jpeg_quality) if p.jpeg_quality > 0 else out
