"""Reading a source's colour and depth image files, with one clear error per bad file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from models.depth.errors import DepthInputError

_DEPTHS = {np.dtype(np.uint8): "8-bit", np.dtype(np.uint16): "16-bit", np.dtype(np.float32): "32-bit float"}


def _describe(img: np.ndarray) -> str:
    channels = 1 if img.ndim == 2 else img.shape[2]
    return f"{_DEPTHS.get(img.dtype, str(img.dtype))} {channels}-channel"


def _read(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise DepthInputError(f"{path}: {what} image file does not exist")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DepthInputError(f"{path}: {what} image is not a file OpenCV can decode")
    return np.asarray(img)


def read_color(path: Path) -> npt.NDArray[np.uint8]:
    """An 8-bit colour (BGR, BGRA or grey) image file -> uint8 RGB (H, W, 3)."""
    img = _read(path, "colour")
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] in (3, 4))):
        raise DepthInputError(f"{path}: colour image must be 8-bit grey, BGR or BGRA, got {_describe(img)}")
    code = cv2.COLOR_GRAY2RGB if img.ndim == 2 else (cv2.COLOR_BGR2RGB if img.shape[2] == 3 else cv2.COLOR_BGRA2RGB)
    return np.ascontiguousarray(cv2.cvtColor(img, code), dtype=np.uint8)


def read_depth(path: Path) -> npt.NDArray[np.uint16]:
    """A 16-bit single-channel depth PNG -> uint16 (H, W) in the sensor's units."""
    img = _read(path, "depth")
    if img.dtype != np.uint16 or img.ndim != 2:
        raise DepthInputError(f"{path}: depth image must be 16-bit single-channel, got {_describe(img)}")
    return img


def check_same_size(rgb: np.ndarray, depth: np.ndarray, rgb_path: Path, depth_path: Path) -> None:
    """Raise unless colour and depth have the same pixel grid (depth aligned to colour)."""
    if rgb.shape[:2] != depth.shape[:2]:
        raise DepthInputError(f"{depth_path}: depth is {depth.shape[1]}x{depth.shape[0]} but its colour image "
                              f"{rgb_path} is {rgb.shape[1]}x{rgb.shape[0]} (depth must be aligned to colour)")
