"""A real camera's image mapped into the network's camera model, and the network's depth mapped back.

The generator was trained on one camera (:class:`flight.camera.CameraModel`: 90 x 74 deg, 320x240,
squashed to the square input), and it reads distance partly from how large things look, so a real
image keeps its metric scale only when each of its pixels lands where the same ray falls in that
camera. A real camera is narrower (a RealSense about 55 x 43 deg, a Kinect 62 x 49 deg), so its image
fills the model's central region at the model's angular resolution ("embed"), lens distortion undone
with OpenCV; the frame around it is filled (the nearest edge pixel by default). Planar depth is the
same in both cameras: they share the optical axis. The network's depth is then sampled back at the
real image's pixels; a real camera wider than the model loses what falls outside (NaN).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from models.depth.real.camera import Intrinsics
from models.depth.real.source import RealPair

F32 = npt.NDArray[np.float32]
U8 = npt.NDArray[np.uint8]
FILLS = ("edge", "black", "grey")
"""What the model's frame shows outside the real image: the nearest edge pixel, black or mid-grey."""


class NetworkPair(NamedTuple):
    """A real pair as the simulated export stores one: the network's square input and its depth."""

    rgb: U8
    """(S, S, 3) uint8."""
    depth_m: F32
    """(S, S) float32 metres, NaN where masked or outside the real image."""
    valid: npt.NDArray[np.bool_]


def model_focal(cam: CameraModel) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` of the camera model at its own size (pixels; square only for square pixels)."""
    fx = cam.width / (2.0 * math.tan(math.radians(cam.hfov_deg) / 2.0))
    fy = cam.height / (2.0 * math.tan(math.radians(cam.vfov_deg) / 2.0))
    return fx, fy, cam.width / 2.0 - 0.5, cam.height / 2.0 - 0.5


def scaled(intr: Intrinsics, sx: float, sy: float) -> Intrinsics:
    """The intrinsics of the image resized by ``sx, sy`` (distortion acts on normalised rays: unchanged)."""
    return Intrinsics(intr.fx * sx, intr.fy * sy, (intr.cx + 0.5) * sx - 0.5, (intr.cy + 0.5) * sy - 0.5,
                      intr.distortion, None, intr.origin)


def project(x: np.ndarray, y: np.ndarray, intr: Intrinsics) -> tuple[F32, F32]:
    """Normalised rays ``(x, y)`` (``z = 1``) -> the real image's pixel coordinates, distortion applied."""
    if not intr.distorted:
        return (np.asarray(intr.fx * x + intr.cx, np.float32), np.asarray(intr.fy * y + intr.cy, np.float32))
    pts = np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=-1).reshape(-1, 1, 3)
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), intr.matrix, np.asarray(intr.distortion))
    uv = uv.reshape(*x.shape, 2)
    return np.asarray(uv[..., 0], np.float32), np.asarray(uv[..., 1], np.float32)


def unproject(u: np.ndarray, v: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """The real image's pixel coordinates -> normalised rays, distortion undone."""
    if not intr.distorted:
        return (u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy
    pts = np.stack([u.ravel(), v.ravel()], axis=-1).astype(np.float64).reshape(-1, 1, 2)
    xy = cv2.undistortPoints(pts, intr.matrix, np.asarray(intr.distortion)).reshape(*u.shape, 2)
    return xy[..., 0], xy[..., 1]


def _readonly(a: F32) -> F32:
    """Cached maps are shared: make them immutable."""
    a.setflags(write=False)
    return a


@lru_cache(maxsize=16)
def embed_maps(intr: Intrinsics, cam: CameraModel) -> tuple[F32, F32]:
    """``cv2.remap`` maps: for each pixel of the model's frame, where its ray falls in the real image."""
    fx, fy, cx, cy = model_focal(cam)
    i, j = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
    mx, my = project((i - cx) / fx, (j - cy) / fy, intr)
    return _readonly(mx), _readonly(my)


@lru_cache(maxsize=16)
def unembed_maps(intr: Intrinsics, width: int, height: int, cam: CameraModel) -> tuple[F32, F32]:
    """``cv2.remap`` maps: for each pixel of the ``width x height`` real image, where it falls in the model's frame."""
    fx, fy, cx, cy = model_focal(cam)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x, y = unproject(u, v, intr)
    return _readonly(np.asarray(x * fx + cx, np.float32)), _readonly(np.asarray(y * fy + cy, np.float32))


def _outside(mx: np.ndarray, my: np.ndarray, width: int, height: int) -> npt.NDArray[np.bool_]:
    """Coordinates beyond the pixels' footprint ``[-0.5, size - 0.5]``."""
    return (mx < -0.5) | (mx > width - 0.5) | (my < -0.5) | (my > height - 0.5)


def embed_image(rgb: U8, intr: Intrinsics, cam: CameraModel, fill: str = "edge") -> U8:
    """The real (H, W, 3) image as the model's camera would see it: (cam.height, cam.width, 3) uint8.

    A real image finer than the model's frame is first area-averaged to the model's angular resolution
    (as the simulated frames are rendered), so the remap does not alias.
    """
    if fill not in FILLS:
        raise ValueError(f"fill must be one of {FILLS}, got {fill!r}")
    h, w = rgb.shape[:2]
    fx, fy, _, _ = model_focal(cam)
    sx, sy = min(1.0, fx / intr.fx), min(1.0, fy / intr.fy)
    src: np.ndarray = rgb
    if sx < 1.0 or sy < 1.0:
        nw, nh = max(1, round(w * sx)), max(1, round(h * sy))
        src = cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_AREA)
        intr = scaled(intr, nw / w, nh / h)
    mx, my = embed_maps(intr, cam)
    if fill == "edge":
        out = cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    else:
        value = (0, 0, 0) if fill == "black" else (128, 128, 128)
        out = cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=value)
    return np.ascontiguousarray(out, dtype=np.uint8)


def unembed_depth(depth_model: F32, intr: Intrinsics, width: int, height: int, cam: CameraModel) -> F32:
    """Depth on the model's frame (cam.height, cam.width) -> on the real image's pixels (bilinear; NaN
    where a real pixel lies outside the model's field of view)."""
    mx, my = unembed_maps(intr, width, height, cam)
    out = cv2.remap(np.asarray(depth_model, np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.where(_outside(mx, my, cam.width, cam.height), np.float32(np.nan), out).astype(np.float32)


def embed_nearest(values: np.ndarray, intr: Intrinsics, cam: CameraModel, size: int, outside: float) -> np.ndarray:
    """A per-pixel map of the real image (depth, labels) in the model's frame at ``size x size``, nearest-neighbour
    both ways (true values, never a blend across an edge); ``outside`` where the real camera does not see."""
    mx, my = embed_maps(intr, cam)
    h, w = values.shape[:2]
    frame = cv2.remap(values, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    frame = np.where(_outside(mx, my, w, h), np.asarray(outside, values.dtype), frame).astype(values.dtype)
    return np.asarray(cv2.resize(frame, (size, size), interpolation=cv2.INTER_NEAREST), values.dtype)


def network_pair(pair: RealPair, cam: CameraModel, size: int, fill: str = "edge") -> NetworkPair:
    """``pair`` as a training pair at the network's ``size x size`` input, resized exactly as the simulated
    export resizes (RGB area-averaged, depth nearest-neighbour); masked depth stays NaN (never far)."""
    frame = embed_image(pair.rgb, pair.intrinsics, cam, fill)
    rgb = cv2.resize(frame, (size, size), interpolation=cv2.INTER_AREA)
    small = embed_nearest(np.asarray(pair.depth_m, np.float32), pair.intrinsics, cam, size, np.nan)
    return NetworkPair(np.ascontiguousarray(rgb, np.uint8), small, np.isfinite(small))


def truth_through_mapping(pair: RealPair, cam: CameraModel, size: int) -> F32:
    """The pair's true depth as the best network could give it: mapped into the model's frame at its ``size x
    size`` input (nearest-neighbour, as a training pair's depth), holes filled from the nearest valid pixel (a
    network answers everywhere), then back on the real pixels as a prediction is (:func:`unembed_depth`). Scored
    in place of a prediction it is the ceiling the input's resolution leaves for this camera."""
    small = embed_nearest(np.asarray(pair.depth_m, np.float32), pair.intrinsics, cam, size, np.nan)
    holes = ~np.isfinite(small)
    if holes.all():
        return np.full(pair.depth_m.shape[:2], np.nan, np.float32)
    if holes.any():
        _, nearest = cv2.distanceTransformWithLabels(holes.astype(np.uint8), cv2.DIST_L2, 5,
                                                     labelType=cv2.DIST_LABEL_PIXEL)
        values = np.zeros(int(nearest.max()) + 1, np.float32)
        values[nearest[~holes]] = small[~holes]
        small = values[nearest]
    frame = cv2.resize(small, (cam.width, cam.height), interpolation=cv2.INTER_LINEAR)
    h, w = pair.depth_m.shape[:2]
    return unembed_depth(np.asarray(frame, np.float32), pair.intrinsics, w, h, cam)
