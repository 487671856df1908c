"""A real camera's pinhole intrinsics (and lens distortion), checked against the images they describe."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
import numpy.typing as npt

from models.depth.errors import DepthInputError
from models.depth.real.spec import parse_floats

SUPPORTED_HFOV_DEG = (50.0, 100.0)
"""Horizontal fields of view the depth network serves: the range the randomised training data draws
(:mod:`models.depth.randomize`). Each image is mapped into the network's 90-degree camera, so a camera
outside it is one the network has never been shown: narrower fills less than 47 % of the input's width,
wider loses more than 16 % of its own width at the sides."""


@dataclass(frozen=True)
class Intrinsics:
    """``fx, fy, cx, cy`` in pixels (OpenCV's convention: pixel centres at integer coordinates).

    ``distortion`` holds OpenCV's coefficients ``k1, k2, p1, p2[, k3, ...]`` (empty: none);
    ``size`` is ``(width, height)`` where a calibration file records it, which the images must then have.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = ()
    size: tuple[int, int] | None = None
    origin: str = field(default="intrinsics=", compare=False)
    """Where they came from (``intrinsics=`` or the calibration file), for error messages (not compared)."""

    def __post_init__(self) -> None:
        values = (self.fx, self.fy, self.cx, self.cy, *self.distortion)
        if not all(math.isfinite(v) for v in values):
            raise DepthInputError(f"{self.origin}: intrinsics must be finite numbers, got {values}")
        if self.fx <= 0 or self.fy <= 0:
            raise DepthInputError(f"{self.origin}: focal lengths must be > 0, got fx={self.fx:g}, fy={self.fy:g}")

    @property
    def matrix(self) -> npt.NDArray[np.float64]:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def distorted(self) -> bool:
        """Whether any distortion coefficient is non-zero."""
        return any(c != 0.0 for c in self.distortion)

    def fov_deg(self, width: int, height: int) -> tuple[float, float]:
        """Horizontal and vertical field of view (deg) of an undistorted ``width x height`` image."""
        return (math.degrees(2.0 * math.atan(width / (2.0 * self.fx))),
                math.degrees(2.0 * math.atan(height / (2.0 * self.fy))))

    def undistorted_fov_deg(self, width: int, height: int) -> tuple[float, float]:
        """Horizontal and vertical field of view (deg) through the principal point of a ``width x height``
        image, lens distortion undone (the edges of the pixels' footprint, ``-0.5`` to ``size - 0.5``)."""
        u = np.array([-0.5, width - 0.5, self.cx, self.cx])
        v = np.array([self.cy, self.cy, -0.5, height - 0.5])
        if self.distorted:
            pts = np.stack([u, v], axis=-1).reshape(-1, 1, 2)
            xy = cv2.undistortPoints(pts, self.matrix, np.asarray(self.distortion)).reshape(-1, 2)
            x, y = xy[:, 0], xy[:, 1]
        else:
            x, y = (u - self.cx) / self.fx, (v - self.cy) / self.fy
        return (math.degrees(math.atan(-x[0]) + math.atan(x[1])), math.degrees(math.atan(-y[2]) + math.atan(y[3])))

    def check_supported(self, width: int, height: int, where: str) -> None:
        """Raise unless a ``width x height`` image of this camera is within :data:`SUPPORTED_HFOV_DEG`."""
        hfov, _ = self.undistorted_fov_deg(width, height)
        lo, hi = SUPPORTED_HFOV_DEG
        if not lo <= hfov <= hi:
            raise DepthInputError(f"{where}: {self.origin} gives this {width}x{height} image a horizontal field of "
                                  f"view of {hfov:.1f} deg, outside the {lo:g}-{hi:g} deg the depth network supports "
                                  f"(fx={self.fx:g} px; check its units and the image size)")

    def check_image(self, width: int, height: int, where: str) -> None:
        """Raise unless these intrinsics can describe a ``width x height`` image (``where``: the file)."""
        if self.size is not None and self.size != (width, height):
            raise DepthInputError(f"{where}: image is {width}x{height} but {self.origin} is for "
                                  f"{self.size[0]}x{self.size[1]}")
        if not (0.0 <= self.cx <= width - 1 and 0.0 <= self.cy <= height - 1):
            raise DepthInputError(f"{where}: principal point cx={self.cx:g}, cy={self.cy:g} ({self.origin}) lies "
                                  f"outside the {width}x{height} image")


def parse_intrinsics(text: str, where: str = "") -> Intrinsics:
    """``fx,fy,cx,cy`` (the ``intrinsics=`` option) -> :class:`Intrinsics` without distortion (``where``
    prefixes the error: the source)."""
    fx, fy, cx, cy = parse_floats(text, 4, f"{where}intrinsics=fx,fy,cx,cy")
    return Intrinsics(fx, fy, cx, cy)
