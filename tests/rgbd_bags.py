"""RGB-D bags as a RealSense or OAK-D driver records them (colour, depth aligned to colour, CameraInfo), written
with rosbags' own writers (ROS 1, ROS 2 MCAP and sqlite3), for the tests of ``bag:`` sources.

Pair ``k`` is the image :func:`real_rgbd.rgb_image` ``(k)`` with ``1 + k`` metres of depth and the sensor's
invalid readings in the first row (0, 65535 and 12 m; NaN, 0 and 12 m for float depth). Colour is stamped at
``0.1 k`` s and logged 2 ms later; depth is stamped 4 ms after its colour frame but logged 30 ms after its
stamp, so only the stamps (not the log times) pair them within the default 0.02 s.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from analysis_bags import Msgs, Stream, ros1_store, ros2_store, write_ros1, write_ros2
from real_rgbd import H, W, raw_depth, rgb_image

T0 = 1_700_000_000_000_000_000
COLOUR = "/camera/color/image_raw"
DEPTH = "/camera/aligned_depth_to_color/image_raw"
INFO = "/camera/color/camera_info"
FX, FY, CX, CY = 60.0, 61.0, 31.5, 23.5
QUANTIZATION, DEPTH_MAX_M = 100.0, 10.0
"""compressedDepth's 32FC1 parameters (the plugin's defaults)."""


def metres(k: int) -> np.ndarray:
    """Float depth of pair ``k``: ``1 + k`` m, with NaN, 0 and 12 m in the first row."""
    d = np.full((H, W), 1.0 + k, np.float32)
    d[0, 0], d[0, 1], d[0, 2] = np.nan, 0.0, 12.0
    return d


def compressed_depth_payload(k: int, encoding: str) -> bytes:
    """image_transport's compressedDepth data: a 12-byte header (int32 format, float32 A, B) before a 16-bit PNG.

    32FC1 is stored as quantised inverse depth ``A / d + B`` (0 where there is no depth or beyond the maximum)."""
    if encoding == "16UC1":
        header, png = struct.pack("<iff", 0, 0.0, 0.0), raw_depth(k, 1000.0)
    else:
        a = QUANTIZATION * (QUANTIZATION + 1.0)
        b = 1.0 - a / DEPTH_MAX_M
        d = metres(k).astype(np.float64)
        ok = np.isfinite(d) & (d > 0) & (d < DEPTH_MAX_M)
        inv = np.where(ok, a / np.where(ok, d, 1.0) + b, 0.0)
        header, png = struct.pack("<iff", 0, a, b), np.round(inv).astype(np.uint16)
    done, buf = cv2.imencode(".png", png)
    assert done
    return header + buf.tobytes()


@dataclass
class RgbdMsgs(Msgs):
    """Messages of the colour camera and its aligned depth."""

    def raw_image(self, stamp: int, pixels: np.ndarray, encoding: str) -> Any:
        h, w = pixels.shape[:2]
        data = np.frombuffer(np.ascontiguousarray(pixels).tobytes(), np.uint8)
        return self.t("sensor_msgs/msg/Image", header=self.header(stamp), height=h, width=w, encoding=encoding,
                      is_bigendian=0, step=data.size // h, data=data)

    def colour(self, stamp: int, k: int, encoding: str) -> Any:
        rgb = rgb_image(k)
        if encoding == "jpeg":
            _, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
            return self.t("sensor_msgs/msg/CompressedImage", header=self.header(stamp), format="jpeg",
                          data=np.frombuffer(buf.tobytes(), np.uint8))
        return self.raw_image(stamp, rgb[:, :, ::-1] if encoding == "bgr8" else rgb, encoding)

    def depth(self, stamp: int, k: int, encoding: str) -> Any:
        """``16UC1`` (mm), ``32FC1`` (m), or compressedDepth of either (``cd16``, ``cd32``)."""
        if encoding == "16UC1":
            return self.raw_image(stamp, raw_depth(k, 1000.0).astype("<u2"), "16UC1")
        if encoding == "32FC1":
            return self.raw_image(stamp, metres(k).astype("<f4"), "32FC1")
        inner = "16UC1" if encoding == "cd16" else "32FC1"
        return self.t("sensor_msgs/msg/CompressedImage", header=self.header(stamp),
                      format=f"{inner}; compressedDepth png",
                      data=np.frombuffer(compressed_depth_payload(k, inner), np.uint8))

    def camera_info(self, stamp: int, width: int = W, height: int = H) -> Any:
        k = np.array([FX, 0, CX, 0, FY, CY, 0, 0, 1], np.float64)
        p = np.array([FX, 0, CX, 0, 0, FY, CY, 0, 0, 0, 1, 0], np.float64)
        roi = self.t("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        arrays = {"d": np.zeros(5, np.float64), "k": k, "r": np.eye(3).ravel(), "p": p}
        if self.ros1:
            arrays = {name.upper(): value for name, value in arrays.items()}
        return self.t("sensor_msgs/msg/CameraInfo", header=self.header(stamp), height=height, width=width,
                      distortion_model="plumb_bob", binning_x=0, binning_y=0, roi=roi, **arrays)


def ns(t_s: float) -> int:
    return T0 + round(t_s * 1e9)


def rgbd_streams(m: RgbdMsgs, n: int = 3, colour: str = "rgb8", depth: str = "16UC1", info: bool = True,
                 colour_topic: str = COLOUR, depth_topic: str = DEPTH, info_size: tuple[int, int] = (W, H)
                 ) -> list[Stream]:
    """``n`` pairs, plus one colour frame without depth (0.1 n s) and one depth frame without colour."""
    cmsgs = [(ns(0.1 * k) + 2_000_000, m.colour(ns(0.1 * k), k, colour)) for k in range(n + 1)]
    dstamps = [(k, ns(0.1 * k + 0.004)) for k in range(n)] + [(n, ns(0.1 * n + 0.05))]
    dmsgs = [(s + 30_000_000, m.depth(s, k, depth)) for k, s in dstamps]
    ctype = "sensor_msgs/msg/CompressedImage" if colour == "jpeg" else "sensor_msgs/msg/Image"
    dtype = "sensor_msgs/msg/CompressedImage" if depth.startswith("cd") else "sensor_msgs/msg/Image"
    streams: list[Stream] = [(colour_topic, ctype, cmsgs), (depth_topic, dtype, dmsgs)]
    if info:
        streams.append((INFO, "sensor_msgs/msg/CameraInfo", [(ns(0.1 * k), m.camera_info(ns(0.1 * k), *info_size))
                                                            for k in range(n)]))
    return streams


def msgs(fmt: str) -> RgbdMsgs:
    """Message builders for ``ros1``, ``mcap`` or ``sqlite3``."""
    return RgbdMsgs(ros1_store(), True) if fmt == "ros1" else RgbdMsgs(ros2_store(), False)


def write_bag(path: Path, fmt: str, streams: list[Stream]) -> Path:
    """A ROS 1 ``.bag`` (``path`` gets the suffix) or a ROS 2 bag folder (``mcap``, ``sqlite3``)."""
    if fmt == "ros1":
        return write_ros1(path.with_suffix(".bag"), streams, ros1_store())
    return write_ros2(path, streams, fmt, ros2_store())


def rgbd_bag(path: Path, fmt: str = "mcap", **kw: Any) -> Path:
    """A bag of :func:`rgbd_streams` (keyword arguments go there)."""
    return write_bag(path, fmt, rgbd_streams(msgs(fmt), **kw))
