"""The one camera definition: field of view, image size and mounting on the body.

Frames (used across the project):

* World: ENU, metres; x east, y north, z up from the floor. Yaw is counter-clockwise from +x.
* Body: FLU (forward, left, up). Attitude is (roll, pitch, yaw) with roll positive right-wing-down,
  pitch positive nose-up, yaw as in the world frame (so ``yaw_ned = pi/2 - yaw_enu``).
* Camera rays are given in the camera's FLU frame with a forward component of exactly 1, so a ray
  parameter ``t`` *is* the planar (z-) depth a Kinect-style sensor reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from flight.errors import ConfigError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class CameraModel:
    """A forward pinhole camera rigidly mounted on the drone."""

    width: int = 320
    """Image width in pixels of the native stream (the SITL renders and streams this size)."""
    height: int = 240
    """Image height in pixels."""
    hfov_deg: float = 90.0
    """Horizontal field of view (deg). The vertical FOV follows from the aspect ratio."""
    mount_forward_m: float = 0.10
    """Camera position ahead of the drone's centre (m, body x)."""
    mount_up_m: float = 0.0
    """Camera position above the drone's centre (m, body z)."""
    mount_pitch_deg: float = 0.0
    """Camera tilt, positive up (deg)."""
    min_depth_m: float = 0.3
    """Nearest valid depth (m); nearer returns are invalid, as on an RGB-D sensor."""
    max_depth_m: float = 10.0
    """Farthest valid depth (m)."""
    vfov_override_deg: float | None = None
    """Vertical FOV (deg) when the image was resampled anisotropically (see :meth:`resized`);
    ``None`` derives it from the horizontal FOV and the aspect ratio (square pixels)."""

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise ConfigError(f"CameraModel size must be at least 8x8, got {self.width}x{self.height}")
        if not 10.0 <= self.hfov_deg <= 170.0:
            raise ConfigError(f"CameraModel.hfov_deg must be in [10, 170], got {self.hfov_deg}")
        if not 0.0 < self.min_depth_m < self.max_depth_m:
            raise ConfigError(
                f"CameraModel depth range must satisfy 0 < min < max, got {self.min_depth_m}..{self.max_depth_m}"
            )

    @property
    def aspect(self) -> float:
        """Width over height."""
        return self.width / self.height

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view (deg) implied by the horizontal FOV and the aspect ratio."""
        if self.vfov_override_deg is not None:
            return self.vfov_override_deg
        half = math.atan(math.tan(math.radians(self.hfov_deg) / 2.0) / self.aspect)
        return math.degrees(2.0 * half)

    def focal_px(self, width: int | None = None) -> float:
        """Focal length in pixels for an image ``width`` pixels wide (default: native)."""
        w = self.width if width is None else width
        return (w / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    def resized(self, width: int, height: int) -> CameraModel:
        """The same camera rendered at another size, keeping the horizontal *and* vertical FOV.

        Rendering the 84x84 observation directly is equivalent to resizing the native image to
        84x84 (anisotropic squash), which is what the plugin's preprocessing does.
        """
        return replace(self, width=width, height=height, vfov_override_deg=self.vfov_deg)

    def ray_directions(self, width: int | None = None, height: int | None = None) -> FloatArray:
        """(H, W, 3) camera-frame (FLU) ray directions through pixel centres, forward component 1.

        Row 0 is the top of the image, column 0 its left edge.
        """
        w = self.width if width is None else width
        h = self.height if height is None else height
        tan_h = math.tan(math.radians(self.hfov_deg) / 2.0)
        tan_v = math.tan(math.radians(self.vfov_deg) / 2.0)
        u = ((np.arange(w) + 0.5) / w) * 2.0 - 1.0  # -1 left .. +1 right
        v = ((np.arange(h) + 0.5) / h) * 2.0 - 1.0  # -1 top .. +1 bottom
        dirs = np.empty((h, w, 3), dtype=np.float64)
        dirs[..., 0] = 1.0
        dirs[..., 1] = -u[None, :] * tan_h  # left is +y
        dirs[..., 2] = -v[:, None] * tan_v  # up is +z
        return dirs

    def pose_in_world(
        self, position: tuple[float, float, float] | FloatArray, roll: float, pitch: float, yaw: float
    ) -> tuple[FloatArray, FloatArray]:
        """Camera origin (3,) and camera-to-world rotation (3, 3) for a body pose in the world."""
        r_body = body_to_world(roll, pitch, yaw)
        r_mount = body_to_world(0.0, math.radians(self.mount_pitch_deg), 0.0)
        origin = np.asarray(position, dtype=np.float64) + r_body @ np.array(
            [self.mount_forward_m, 0.0, self.mount_up_m]
        )
        return origin, r_body @ r_mount


def body_to_world(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Rotation (3, 3) of an FLU body into the ENU world: ``Rz(yaw) @ Ry(-pitch) @ Rx(roll)``."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(-pitch), math.sin(-pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx
