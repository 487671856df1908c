"""``uav-oa depth predict IMAGE... --out DIR [--metric]``: depth from any image files.

For each input ``<stem>.<ext>`` (anything OpenCV reads: PNG, JPEG, BMP, TIFF, ...):

* ``DIR/<stem>.png``: the depth, coloured (turbo, 0-10 m, near = dark blue), at the input's size;
* with ``metric``: ``DIR/depth_mm/<stem>.png``, the metric depth as a 16-bit single-channel PNG in
  millimetres at the input's size (the NYU / TUM RGB-D convention; 300-10000).

Without a camera, images are squashed to the network's square input, so the metric scale holds only for
a camera with about the training camera's fields of view (90 x 74 deg). With its intrinsics (``--camera
intrinsics=fx,fy,cx,cy`` or ``calib=FILE``, as a real source takes them) each image is mapped into the
network's camera as ``depth evaluate --real`` maps it (:mod:`models.depth.real.mapping`, distortion undone)
and the depth mapped back to its pixels; what the network's camera does not see (beyond 90 degrees) is
written as 0 mm and black.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from models.depth.dataset import depth_m_to_mm
from models.depth.errors import DepthInputError
from models.depth.estimator import DepthEstimator
from models.depth.real.camera import Intrinsics
from models.depth.real.mapping import embed_image, unembed_depth
from sim.depth_color import depth_to_color


def read_rgb(path: str | os.PathLike[str]) -> np.ndarray:
    """An image file as uint8 RGB (H, W, 3); grey and 16-bit images are converted.

    Raises:
        DepthInputError: missing or unreadable file, or not an image.
    """
    p = Path(path)
    if not p.is_file():
        raise DepthInputError(f"cannot read image {p}: no such file")
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None:
        raise DepthInputError(f"cannot read image {p}: not an image file OpenCV can decode")
    return np.ascontiguousarray(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def _predict_mapped(est: DepthEstimator, rgb: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Depth at ``rgb``'s pixels through the network's camera (NaN where that camera does not see)."""
    h, w = rgb.shape[:2]
    return unembed_depth(est.predict(embed_image(rgb, intr, est.camera)), intr, w, h, est.camera)


def predict_images(
    paths: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    metric: bool = False,
    estimator: DepthEstimator | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    intrinsics: Intrinsics | None = None,
) -> list[Path]:
    """Predict every image; returns the files written (coloured, then 16-bit when ``metric``).

    All inputs are read (their stems checked to be unique, and with ``intrinsics`` each image checked to fit
    them) before anything is written.
    """
    if not paths:
        raise DepthInputError("no input images given")
    stems: dict[str, Path] = {}
    for p in map(Path, paths):
        if p.stem in stems:
            raise DepthInputError(f"{p} and {stems[p.stem]} have the same stem {p.stem!r}; outputs would collide")
        stems[p.stem] = p
    images = {stem: read_rgb(p) for stem, p in stems.items()}
    if intrinsics is not None:
        for stem, rgb in images.items():
            intrinsics.check_image(rgb.shape[1], rgb.shape[0], str(stems[stem]))
            intrinsics.check_supported(rgb.shape[1], rgb.shape[0], str(stems[stem]))
    est = estimator or DepthEstimator.load(checkpoint)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if metric:
        (out / "depth_mm").mkdir(exist_ok=True)
    written: list[Path] = []
    for stem, rgb in images.items():
        depth = est.predict_image(rgb) if intrinsics is None else _predict_mapped(est, rgb, intrinsics)  # (H, W) m
        seen = np.isfinite(depth)
        color = depth_to_color(np.where(seen, depth, np.float32(0.0)), est.generator.config.max_depth_m)
        color[~seen] = 0  # not seen by the network's camera
        path = out / f"{stem}.png"
        if not cv2.imwrite(str(path), cv2.cvtColor(color, cv2.COLOR_RGB2BGR)):
            raise DepthInputError(f"cannot write {path}")
        written.append(path)
        if metric:
            mm_path = out / "depth_mm" / f"{stem}.png"
            if not cv2.imwrite(str(mm_path), depth_m_to_mm(depth)):
                raise DepthInputError(f"cannot write {mm_path}")
            written.append(mm_path)
    return written
