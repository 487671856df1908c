"""Image messages as numpy arrays: ``sensor_msgs/Image`` and ``CompressedImage`` (no bag access).

Colour: an Image in ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8`` (``8UC1``, ``8UC3``), or a
CompressedImage OpenCV decodes (JPEG, PNG). Depth: an Image in ``16UC1`` / ``mono16`` (sensor units,
millimetres by ROS convention) or ``32FC1`` (metres), or a CompressedImage of image_transport's
``compressedDepth`` plugin: ``format`` is ``"<encoding>; compressedDepth[ png]"`` and ``data`` a
12-byte header (little-endian int32 format, float32 depthQuantA, float32 depthQuantB) before a 16-bit
PNG. A 16UC1 PNG holds the depth itself; a 32FC1 one holds quantised inverse depth ``v``, and the depth
is ``depthQuantA / (v - depthQuantB)`` for ``v != 0`` (0: no depth, returned as NaN).

Every decoder raises ValueError saying what the message is instead; the caller names the bag and topic.
"""

from __future__ import annotations

import struct
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

U8 = npt.NDArray[np.uint8]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
COMPRESSED_DEPTH_HEADER = struct.Struct("<iff")
"""image_transport's ``ConfigHeader``: format, depthQuantA, depthQuantB."""
COLOUR_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8uc1": 1, "8uc3": 3}
DEPTH_ENCODINGS = ("16UC1", "32FC1")
"""Depth encodings read (``mono16`` reads as 16UC1; a ``TYPE_`` prefix is dropped)."""


def stamp_ns(msg: Any) -> int:
    """``header.stamp`` in ns (0 when the message has no header)."""
    header = getattr(msg, "header", None)
    if header is None:
        return 0
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def is_compressed(msg: Any) -> bool:
    """A ``CompressedImage`` (it has ``format``), not an ``Image``."""
    return hasattr(msg, "format")


def is_compressed_depth(msg: Any) -> bool:
    """A CompressedImage written by the ``compressedDepth`` plugin."""
    return is_compressed(msg) and "compresseddepth" in str(msg.format).lower()


def depth_encoding_of(text: str, compressed: bool) -> str | None:
    """The depth encoding (:data:`DEPTH_ENCODINGS`) an Image's ``encoding`` or a CompressedImage's ``format``
    (``compressed``) names, or None when it is not a depth image."""
    if compressed:
        if "compresseddepth" not in text.lower():
            return None
        text = text.split(";", 1)[0]
    enc = text.strip().upper().removeprefix("TYPE_")
    enc = "16UC1" if enc == "MONO16" else enc
    return enc if enc in DEPTH_ENCODINGS else None


def depth_encoding(msg: Any) -> str | None:
    """The depth encoding of an Image or a compressedDepth CompressedImage, or None for another image."""
    if is_compressed(msg):
        return depth_encoding_of(str(msg.format), True)
    return depth_encoding_of(str(msg.encoding), False)


def decode_image(msg: Any) -> U8:
    """A ``sensor_msgs/Image`` or ``CompressedImage`` as RGB uint8 (H, W, 3); ValueError if it is not one."""
    if hasattr(msg, "format"):
        img = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError(f"compressed image ({msg.format}) does not decode")
        return np.ascontiguousarray(img[:, :, ::-1])
    enc = str(msg.encoding).lower()
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    channels = COLOUR_CHANNELS.get(enc)
    if channels is None:
        raise ValueError(f"image encoding {msg.encoding!r} is not a colour image")
    step = int(msg.step) or w * channels
    rows = data[: h * step].reshape(h, step)[:, : w * channels].reshape(h, w, channels)
    if channels == 1:
        return np.repeat(rows, 3, axis=2)
    if enc.startswith("bgr"):
        return np.ascontiguousarray(rows[:, :, 2::-1])
    return np.ascontiguousarray(rows[:, :, :3])


def image_depth(msg: Any) -> np.ndarray:
    """A depth ``Image`` as it is stored: uint16 (16UC1, sensor units) or float32 (32FC1, metres), (H, W)."""
    enc = depth_encoding(msg)
    if enc is None or is_compressed(msg):
        raise ValueError(f"image encoding {msg.encoding!r} is not a depth image (16UC1 or 32FC1)")
    h, w = int(msg.height), int(msg.width)
    order = ">" if int(msg.is_bigendian) else "<"
    dtype = np.dtype(f"{order}u2") if enc == "16UC1" else np.dtype(f"{order}f4")
    step = int(msg.step) or w * dtype.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if data.size < h * step or step < w * dtype.itemsize:
        raise ValueError(f"{enc} image of {w}x{h} (step {step}) holds only {data.size} bytes")
    rows = np.ascontiguousarray(data[: h * step].reshape(h, step)[:, : w * dtype.itemsize])
    native = np.uint16 if enc == "16UC1" else np.float32
    return rows.view(dtype).reshape(h, w).astype(native)


def compressed_depth(fmt: str, data: bytes) -> np.ndarray:
    """A ``compressedDepth`` payload: uint16 (16UC1, sensor units) or float32 metres (32FC1, NaN where
    the sensor had none), (H, W) (module docstring)."""
    if "rvl" in str(fmt).lower():
        raise ValueError(f"compressedDepth format {fmt!r}: RVL is not read (republish with png)")
    enc = depth_encoding_of(str(fmt), True)
    if enc is None:
        raise ValueError(f"compressedDepth format {fmt!r}: not compressedDepth of 16UC1 or 32FC1")
    raw = bytes(data)
    size = COMPRESSED_DEPTH_HEADER.size
    if raw[size : size + len(PNG_MAGIC)] != PNG_MAGIC:
        raise ValueError(f"compressedDepth ({fmt}): no PNG after the {size}-byte header")
    _, quant_a, quant_b = COMPRESSED_DEPTH_HEADER.unpack_from(raw)
    png = cv2.imdecode(np.frombuffer(raw, np.uint8, offset=size), cv2.IMREAD_UNCHANGED)
    if png is None or png.dtype != np.uint16 or png.ndim != 2:
        raise ValueError(f"compressedDepth ({fmt}): the PNG does not decode to a 16-bit single-channel image")
    if enc == "16UC1":
        return np.asarray(png, np.uint16)
    return inverse_depth_to_metres(png, quant_a, quant_b)


def inverse_depth_to_metres(v: np.ndarray, quant_a: float, quant_b: float) -> npt.NDArray[np.float32]:
    """compressedDepth's 32FC1 quantisation undone: ``quant_a / (v - quant_b)``, NaN where ``v == 0``."""
    q = np.asarray(v, np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        metres = np.float32(quant_a) / (q - np.float32(quant_b))
    return np.where(q != 0, metres, np.float32(np.nan)).astype(np.float32)


def decode_depth_image(msg: Any) -> np.ndarray:
    """Any depth message as stored: uint16 sensor units (16UC1) or float32 metres (32FC1)."""
    if is_compressed(msg):
        if not is_compressed_depth(msg):
            raise ValueError(f"compressed image of format {msg.format!r} is not compressedDepth")
        return compressed_depth(str(msg.format), bytes(msg.data))
    return image_depth(msg)
