"""``uav-oa depth predict IMAGE... --out DIR [--metric]``: depth from any image files.

For each input ``<stem>.<ext>`` (anything OpenCV reads: PNG, JPEG, BMP, TIFF, ...):

* ``DIR/<stem>.png``: the depth, coloured (turbo, 0-10 m, near = dark blue), at the input's size;
* with ``metric``: ``DIR/depth_mm/<stem>.png``, the metric depth as a 16-bit single-channel PNG in
  millimetres at the input's size (the NYU / TUM RGB-D convention; 300-10000).

Images are squashed to the network's square input, so the metric scale holds only for a camera
with about the training camera's fields of view (90 x 74 deg).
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
from sim.view import depth_to_color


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


def predict_images(
    paths: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    metric: bool = False,
    estimator: DepthEstimator | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Predict every image; returns the files written (coloured, then 16-bit when ``metric``).

    All inputs are read (and their stems checked to be unique) before anything is written.
    """
    if not paths:
        raise DepthInputError("no input images given")
    stems: dict[str, Path] = {}
    for p in map(Path, paths):
        if p.stem in stems:
            raise DepthInputError(f"{p} and {stems[p.stem]} have the same stem {p.stem!r}; outputs would collide")
        stems[p.stem] = p
    images = {stem: read_rgb(p) for stem, p in stems.items()}
    est = estimator or DepthEstimator.load(checkpoint)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if metric:
        (out / "depth_mm").mkdir(exist_ok=True)
    written: list[Path] = []
    for stem, rgb in images.items():
        depth = est.predict_image(rgb)  # (H, W) metres
        color = depth_to_color(depth, est.generator.config.max_depth_m)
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
