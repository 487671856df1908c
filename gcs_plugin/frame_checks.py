"""Checks of received frames against the camera model, and the fit of a frame to it.

:func:`check_frame` refuses, before take-off, a first frame that cannot feed the pipeline (wrong kind of
image, or too small once cropped); :func:`to_camera_model` brings any frame to the
:class:`~flight.camera.CameraModel`'s size by the same centre crop; :func:`psnr` measures how close a
received image is to the one sent (the transport tests).
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from gcs_plugin.capture import Source
from gcs_plugin.errors import VideoError
from gcs_plugin.video import Frame

MIN_FRAME_SIDE = 84
"""Smallest usable frame side after the crop to the camera's aspect ratio: the observation's (84 px)."""


def check_frame(
    frame: Frame | npt.NDArray[Any], camera: CameraModel, url: Source, *, depth: bool,
    min_side: int = MIN_FRAME_SIDE,
) -> None:
    """:class:`VideoError` unless the frame can feed the pipeline; call it on the first frame, before take-off.

    ``depth`` False (predicted depth): an RGB ``uint8 (H, W, 3)`` image; True (the SITL's true depth): a
    ``uint16 (H, W)`` millimetre image. Either must be at least ``min_side`` pixels on both sides after
    :func:`to_camera_model`'s centre crop: a smaller frame would be upscaled into an observation that holds
    less than it pretends (a thumbnail stream, or a camera set to the wrong resolution).
    """
    image = frame.image if isinstance(frame, Frame) else np.asarray(frame)
    shape = f"shape {tuple(image.shape)}"
    if depth:
        if image.ndim != 2 or image.dtype != np.uint16:
            raise VideoError(url, f"true depth needs (H, W) uint16 millimetre frames (a depth+udp:// stream), got "
                             f"{shape} {image.dtype}; a colour camera needs --depth-source predicted")
    elif image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise VideoError(url, f"predicted depth needs (H, W, 3) uint8 colour frames, got {shape} {image.dtype}"
                         + ("; a true-depth stream needs --depth-source true" if image.ndim == 2 else ""))
    h, w = image.shape[:2]
    if w / max(h, 1) >= camera.aspect:  # the crop of to_camera_model: trim the wider dimension
        crop_w, crop_h = min(w, round(h * camera.aspect)), h
    else:
        crop_w, crop_h = w, min(h, round(w / camera.aspect))
    if min(crop_w, crop_h) < min_side:
        raise VideoError(url, f"frames of {w}x{h} are too small: the pipeline needs at least {min_side} px on each "
                         f"side once cropped to the camera model's aspect ratio ({camera.width}x{camera.height}), "
                         f"these give {crop_w}x{crop_h}; set the camera to a larger resolution")


def to_camera_model(frame: Frame | npt.NDArray[Any], camera: CameraModel) -> npt.NDArray[Any]:
    """The frame's image at ``camera.width x camera.height``.

    First a centre crop to the camera's aspect ratio (the wider dimension is trimmed equally on both sides;
    nothing is padded or stretched), then ``cv2.resize`` with ``INTER_AREA`` for colour images and
    ``INTER_NEAREST`` for single-channel depth (no averaging across depth edges or with invalid zeros).
    An image already at the camera's size is returned unchanged (no copy). The crop assumes the source
    camera has square pixels; its field of view after the crop should match the ``CameraModel``'s.
    """
    image = frame.image if isinstance(frame, Frame) else np.asarray(frame)
    if image.ndim not in (2, 3) or image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"expected an (H, W) or (H, W, C) image, got shape {image.shape}")
    h, w = image.shape[:2]
    if (w, h) == (camera.width, camera.height):
        return image
    target = camera.width / camera.height
    if w / h > target:  # too wide: trim the sides
        cw = max(1, min(w, round(h * target)))
        x0 = (w - cw) // 2
        image = image[:, x0 : x0 + cw]
    elif w / h < target:  # too tall: trim top and bottom
        ch = max(1, min(h, round(w / target)))
        y0 = (h - ch) // 2
        image = image[y0 : y0 + ch]
    interp = cv2.INTER_NEAREST if image.ndim == 2 else cv2.INTER_AREA
    return cv2.resize(np.ascontiguousarray(image), (camera.width, camera.height), interpolation=interp)


def psnr(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Peak signal-to-noise ratio (dB) of two uint8 images of the same shape (``inf`` if identical)."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError(f"shapes differ: {x.shape} vs {y.shape}")
    mse = float(np.mean((x - y) ** 2))
    return math.inf if mse == 0 else 10.0 * math.log10(255.0**2 / mse)
