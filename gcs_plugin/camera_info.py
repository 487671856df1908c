"""``uav-oa fly --camera-info FILE``: a real camera's frames remapped to the camera the networks were trained on.

The controller (and the depth network) learned on :class:`~flight.camera.CameraModel`'s 90 x 74 deg pinhole
camera; a frame from another lens shows the world at another size and bends its lines, and neither network
was trained on that. With the camera's calibration (a ROS ``camera_info`` YAML or an OpenCV FileStorage,
read by the depth sources' parser, :mod:`models.depth.real.calib`) every pixel of the model's frame is
taken from where its ray falls in the real frame, distortion undone, the real frame first area-averaged to
the model's angular resolution (:func:`models.depth.real.mapping.embed_image`). That needs a camera at
least as wide as the model in both directions; a narrower one would leave part of the trained view blank,
so it is refused before anything connects. The calibration must record its image size, which the
stream's frames must then have.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from gcs_plugin.errors import PluginError, VideoError
from models.depth.errors import DepthInputError
from models.depth.real.calib import load_calib
from models.depth.real.camera import Intrinsics
from models.depth.real.mapping import embed_image, embed_maps


@dataclass(frozen=True)
class CameraFit:
    """A calibrated camera and the model camera its frames are remapped to."""

    path: Path
    intrinsics: Intrinsics
    size: tuple[int, int]
    """``(width, height)`` of the frames the calibration describes."""
    camera: CameraModel

    @property
    def fov_deg(self) -> tuple[float, float]:
        """The real camera's horizontal and vertical field of view (deg)."""
        return self.intrinsics.undistorted_fov_deg(*self.size)

    def check_frame(self, image: npt.NDArray[Any], url: object) -> None:
        """:class:`VideoError` unless ``image`` has the calibration's size (call it on the first frame)."""
        h, w = image.shape[:2]
        if (w, h) != self.size:
            raise VideoError(url, f"frames are {w}x{h} but --camera-info {self.path} is for {self.size[0]}x"
                                  f"{self.size[1]}; calibrate the camera at the resolution it streams")

    def __call__(self, image: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        """A real frame ``(H, W, 3)`` -> the model camera's ``(camera.height, camera.width, 3)`` frame."""
        return embed_image(image, self.intrinsics, self.camera)


def load_camera_fit(path: str | Path, camera: CameraModel | None = None) -> CameraFit:
    """Read ``path`` and check that its camera can be remapped to ``camera`` (default: the training camera).

    Raises:
        PluginError: a file that does not parse, records no image size, has a principal point outside its
            image, or sees less than ``camera`` in either direction (the message names both fields of view).
    """
    p = Path(path)
    cam = camera or CameraModel()
    if not p.is_file():
        raise PluginError(f"--camera-info {p}: no such file")
    try:
        intr = load_calib(p)
        size = intr.size
        if size is None:
            raise DepthInputError(f"{p}: records no image size (image_width, image_height); the field of view "
                                  "needs it")
        intr.check_image(*size, str(p))
    except DepthInputError as err:
        raise PluginError(f"--camera-info: {err}") from err
    fit = CameraFit(p, intr, size, cam)
    mx, my = embed_maps(intr, cam)
    w, h = size
    inside = np.isfinite(mx) & np.isfinite(my) & (mx >= -0.5) & (mx <= w - 0.5) & (my >= -0.5) & (my <= h - 0.5)
    if not inside.all():
        hfov, vfov = fit.fov_deg
        raise PluginError(f"--camera-info {p}: the camera sees {hfov:.1f} x {vfov:.1f} deg, narrower than the "
                          f"controller's {cam.hfov_deg:g} x {cam.vfov_deg:.1f} deg training camera; it can fly only "
                          "a camera at least that wide (a controller trained for this camera would be needed)")
    return fit
