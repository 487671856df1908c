"""Camera frames to and from the depth network's square input, shared by the PyTorch estimator
(:mod:`models.depth.estimator`) and the exported network's runtime (:mod:`models.exported.runtime`), so both
see the same pixels: the input checks, the area squash to the square (how the training pairs were made) and the
bilinear resize of the depth back. No torch here.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from models.depth.errors import DepthInputError

F32 = npt.NDArray[np.float32]
U8 = npt.NDArray[np.uint8]

RGB_SCALE = 1.0 / 127.5
RGB_OFFSET = -1.0
"""The generator's input is ``rgb * RGB_SCALE + RGB_OFFSET`` on RGB 0..255: [-1, 1], as pix2pix
(:func:`models.depth.networks.normalize_rgb`)."""


def check_rgb(rgb: Any, expect_hw: tuple[int, int] | None) -> None:
    """DepthInputError unless ``rgb`` is a uint8 (H, W, 3) array, of ``expect_hw`` when given."""
    if not isinstance(rgb, np.ndarray):
        raise DepthInputError(f"expected a numpy uint8 (H, W, 3) RGB image, got {type(rgb).__name__}")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise DepthInputError(f"expected an (H, W, 3) RGB image, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise DepthInputError(f"expected a uint8 RGB image, got dtype {rgb.dtype}")
    if expect_hw is not None and rgb.shape[:2] != expect_hw:
        h, w = expect_hw
        raise DepthInputError(
            f"expected an image of the camera model's size {w}x{h} (H, W = {h}, {w}), got "
            f"{rgb.shape[1]}x{rgb.shape[0]}; use predict_image() for images of other sizes"
        )


def to_square(rgb: U8, size: int) -> U8:
    """The image area-resized to the network's ``size`` x ``size`` input (the squash that keeps both fields of
    view), unchanged when it already is."""
    if rgb.shape[:2] == (size, size):
        return rgb
    return np.asarray(cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA), dtype=np.uint8)


def from_square(depth: F32, out_wh: tuple[int, int]) -> F32:
    """The network's square depth resized (bilinear) to ``out_wh = (width, height)``."""
    if out_wh == (depth.shape[1], depth.shape[0]):
        return depth
    return np.asarray(cv2.resize(depth, out_wh, interpolation=cv2.INTER_LINEAR), dtype=np.float32)
