"""Metric depth as a colour image: matplotlib's turbo map from 0 m to a maximum depth.

The one colouring of every depth picture (``uav-oa sim view``, the flight snapshots of ``--view``, the depth
reports and sample grids), in a module that needs matplotlib's colour maps alone (no pyplot, no simulator).
"""

from __future__ import annotations

import matplotlib
import numpy as np


def depth_to_color(depth: np.ndarray, max_depth: float = 10.0) -> np.ndarray:
    """Metric depth -> uint8 RGB (near = dark red/blue... jet-like via matplotlib's turbo)."""
    d = np.where(np.isfinite(depth), depth, max_depth)
    norm = np.clip(d / max_depth, 0.0, 1.0)
    rgba = matplotlib.colormaps["turbo"](norm)
    return (rgba[..., :3] * 255).astype(np.uint8)


__all__ = ["depth_to_color"]
