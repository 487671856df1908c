"""A bag's messages as a pair's arrays: colour RGB, depth in metres with its mask, and the camera of a
``sensor_msgs/CameraInfo`` (no bag access; errors name the bag and topic).

Depth: 16UC1 (and compressedDepth 16UC1) is in sensor units, ``scale=`` per metre (default 1000: ROS
drivers write millimetres); 32FC1 (and compressedDepth 32FC1) is in metres. Invalid depth (0, 65535,
NaN, outside ``range=``) is masked as for the image files (:mod:`models.depth.real.depth`).

CameraInfo: ``K`` and the distortion ``D`` (``plumb_bob`` / ``rational_polynomial``, OpenCV's order) of
an unrectified image; for a rectified colour topic (``rect`` in its name, as image_proc and the
RealSense driver name them) the projection ``P`` without distortion. Its ``width`` x ``height`` must be
the colour image's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from bags.images import decode_depth_image, decode_image
from models.depth.errors import DepthDatasetError, DepthInputError
from models.depth.real.calib import PINHOLE_MODELS
from models.depth.real.camera import Intrinsics
from models.depth.real.depth import decode_depth, mask_metres


def colour_array(msg: Any, where: str) -> npt.NDArray[np.uint8]:
    """RGB uint8 (H, W, 3) of a colour Image or CompressedImage; ``where`` names the bag, topic and frame."""
    try:
        return decode_image(msg)
    except ValueError as err:
        raise DepthInputError(f"{where}: {err}") from err


def depth_arrays(msg: Any, units_per_m: float, range_m: tuple[float, float], where: str
                 ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """``(depth_m, valid)`` of a depth Image or compressedDepth CompressedImage."""
    try:
        raw = decode_depth_image(msg)
    except ValueError as err:
        raise DepthInputError(f"{where}: {err}") from err
    if raw.dtype == np.uint16:
        return decode_depth(raw.astype(np.uint16), units_per_m, range_m)
    return mask_metres(raw, range_m)


def check_same_size(rgb: np.ndarray, depth: np.ndarray, colour: str, depth_topic: str, where: str) -> None:
    """Raise unless depth is on the colour image's pixel grid."""
    if rgb.shape[:2] != depth.shape[:2]:
        raise DepthInputError(f"{where}: depth {depth_topic} is {depth.shape[1]}x{depth.shape[0]} but colour "
                              f"{colour} is {rgb.shape[1]}x{rgb.shape[0]} (depth must be aligned to colour, e.g. "
                              "the RealSense's aligned_depth_to_color; name the topics with rgb= and depth=)")


def _field(msg: Any, name: str) -> Sequence[float]:
    """A CameraInfo array by its ROS 2 (``k``) or ROS 1 (``K``) name."""
    value = getattr(msg, name, None)
    if value is None:
        value = getattr(msg, name.upper(), None)
    if value is None:
        return ()
    return [float(v) for v in np.asarray(value, dtype=np.float64).ravel()]


def camera_info_intrinsics(msg: Any, rectified: bool, origin: str) -> Intrinsics:
    """The camera of a ``sensor_msgs/CameraInfo`` (module docstring); ``origin`` names the bag and topic."""
    model = str(getattr(msg, "distortion_model", "") or "")
    size = (int(msg.width), int(msg.height)) if int(msg.width) > 0 and int(msg.height) > 0 else None
    dist: tuple[float, ...] = ()
    if rectified:
        p = _field(msg, "p")
        if len(p) != 12:
            raise DepthDatasetError(f"{origin}: P has {len(p)} numbers, expected 12")
        fx, fy, cx, cy = p[0], p[5], p[2], p[6]
    else:
        k = _field(msg, "k")
        if len(k) != 9:
            raise DepthDatasetError(f"{origin}: K has {len(k)} numbers, expected 9")
        if model not in PINHOLE_MODELS:
            raise DepthInputError(f"{origin}: distortion_model {model!r} is not supported (plumb_bob, "
                                  "rational_polynomial); give intrinsics= or calib= for an undistorted image")
        fx, fy, cx, cy, dist = k[0], k[4], k[2], k[5], tuple(_field(msg, "d"))
    if fx == 0 and fy == 0:
        raise DepthInputError(f"{origin}: the camera matrix is all zero (the camera was not calibrated); "
                              "give intrinsics=fx,fy,cx,cy or calib=FILE")
    return Intrinsics(fx, fy, cx, cy, dist, size, origin=origin)
