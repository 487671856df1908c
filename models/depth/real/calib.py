"""Intrinsics from a calibration file (``calib=FILE``): a ROS ``camera_info`` YAML or an OpenCV FileStorage.

* ROS (``camera_calibration``'s output): ``image_width``, ``image_height``, ``camera_matrix.data`` (9
  numbers), ``distortion_model`` (``plumb_bob`` or ``rational_polynomial``: OpenCV's coefficient order)
  and ``distortion_coefficients.data``.
* OpenCV (``%YAML:1.0``, ``cv2.FileStorage``): ``camera_matrix`` and ``distortion_coefficients`` as
  ``!!opencv-matrix``, ``image_width`` / ``image_height`` optional.

Fisheye (``equidistant``) models are refused: their distortion is not OpenCV's pinhole one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
from ruamel.yaml import YAML, YAMLError

from models.depth.errors import DepthInputError
from models.depth.real.camera import Intrinsics, parse_intrinsics

PINHOLE_MODELS = ("plumb_bob", "rational_polynomial", "")


def _numbers(node: Any, count: int | None, what: str, path: Path) -> list[float]:
    data = node.get("data") if isinstance(node, dict) else node
    try:
        values = [float(v) for v in data or ()]
    except (TypeError, ValueError):
        raise DepthInputError(f"{path}: {what} is not a list of numbers") from None
    if count is not None and len(values) != count:
        raise DepthInputError(f"{path}: {what} has {len(values)} numbers, expected {count}")
    return values


def intrinsics_from_ros(doc: Any, path: Path) -> Intrinsics:
    """The ``camera_info`` mapping of a ROS calibration YAML -> :class:`Intrinsics`."""
    if not isinstance(doc, dict) or "camera_matrix" not in doc:
        raise DepthInputError(f"{path}: not a camera calibration (no camera_matrix)")
    model = str(doc.get("distortion_model", "") or "")
    if model not in PINHOLE_MODELS:
        raise DepthInputError(f"{path}: distortion_model {model!r} is not supported (plumb_bob, rational_polynomial)")
    k = _numbers(doc["camera_matrix"], 9, "camera_matrix", path)
    dist = _numbers(doc.get("distortion_coefficients", []), None, "distortion_coefficients", path)
    size = None
    if "image_width" in doc and "image_height" in doc:
        size = (int(doc["image_width"]), int(doc["image_height"]))
    return Intrinsics(k[0], k[4], k[2], k[5], tuple(dist), size, origin=f"calib={path}")


def _opencv(path: Path) -> Intrinsics:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        k = fs.getNode("camera_matrix").mat()
        if k is None or np.asarray(k).size != 9:
            raise DepthInputError(f"{path}: no 3x3 camera_matrix")
        d = fs.getNode("distortion_coefficients").mat()
        w, h = fs.getNode("image_width"), fs.getNode("image_height")
        size = (int(w.real()), int(h.real())) if not w.empty() and not h.empty() else None
    finally:
        fs.release()
    k = np.asarray(k, dtype=np.float64).reshape(3, 3)
    dist = () if d is None else tuple(float(v) for v in np.asarray(d).ravel())
    return Intrinsics(k[0, 0], k[1, 1], k[0, 2], k[1, 2], dist, size, origin=f"calib={path}")


def _one_line(err: Exception) -> str:
    """A parser's message on one line: ruamel.yaml's and OpenCV's span several (the problem, then the mark or
    the C++ location)."""
    problem, mark = getattr(err, "problem", None), getattr(err, "problem_mark", None)
    if problem and mark is not None:
        return f"{problem} (line {mark.line + 1}, column {mark.column + 1})"
    return " ".join(str(err).split())


def camera_option(text: str) -> Intrinsics:
    """A camera as a source's option gives it, ``intrinsics=fx,fy,cx,cy`` or ``calib=FILE``
    (``depth predict --camera``)."""
    key, sep, value = text.partition("=")
    if not sep or not value or key not in ("intrinsics", "calib"):
        raise DepthInputError(f"--camera {text!r}: expected intrinsics=fx,fy,cx,cy or calib=FILE")
    return parse_intrinsics(value, "--camera ") if key == "intrinsics" else load_calib(value)


def load_calib(path: str | Path) -> Intrinsics:
    """Read ``path`` (either format: OpenCV's is told by its ``%YAML:1.0`` line or its ``!!opencv-matrix`` tags)."""
    p = Path(path)
    if not p.is_file():
        raise DepthInputError(f"calib={p}: no such file")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise DepthInputError(f"calib={p}: unreadable: {err}") from err
    if text.lstrip().startswith("%YAML:") or "!!opencv-matrix" in text:
        try:
            return _opencv(p)
        except cv2.error as err:
            raise DepthInputError(f"{p}: not an OpenCV calibration file: {_one_line(err)}") from err
    try:
        doc = YAML(typ="safe", pure=True).load(text)
    except YAMLError as err:
        raise DepthInputError(f"{p}: not YAML: {_one_line(err)}") from err
    return intrinsics_from_ros(doc, p)
