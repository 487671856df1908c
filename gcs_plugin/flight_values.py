"""The plugin's values as the arguments of our ROS messages, shared by the bag and the live stream.

One place turns a :class:`~gcs_plugin.link.TelemetrySnapshot` (PX4's NED, degrees) into the ENU pose and
battery values of :mod:`gcs_plugin.ros_messages`, and a colour frame into the recorded JPEG, so that the
bag (:mod:`gcs_plugin.flight_log`) and the live Foxglove server (:mod:`gcs_plugin.live_publisher`) show the
same numbers on the same topics.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import cv2

from flight.frames import ned_to_enu
from gcs_plugin.link import TelemetrySnapshot
from gcs_plugin.video import Frame

JPEG_QUALITY = 85
"""Quality of the camera JPEGs (the frames arrive decoded; a 320x240 frame is ~8 KB)."""


class OdometryValues(NamedTuple):
    """The arguments of :meth:`gcs_plugin.ros_messages.FlightMessages.odometry` (ENU, radians)."""

    position_enu: tuple[float, float, float]
    velocity_enu: tuple[float, float, float]
    yaw_rad: float
    roll_rad: float
    pitch_rad: float


class BatteryValues(NamedTuple):
    """The arguments of :meth:`gcs_plugin.ros_messages.FlightMessages.battery`."""

    voltage_v: float
    discharge_current_a: float
    remaining: float
    """0..1, NaN when PX4 does not say."""


def odometry_values(snap: TelemetrySnapshot) -> OdometryValues | None:
    """ENU pose and velocity from PX4's NED (yaw ENU = 90 deg - yaw NED); None until a position is known."""
    if not all(math.isfinite(v) for v in snap.position_ned):
        return None
    yaw_enu = math.pi / 2 - math.radians(snap.yaw_deg if math.isfinite(snap.yaw_deg) else 0.0)
    roll = math.radians(snap.roll_deg) if math.isfinite(snap.roll_deg) else 0.0
    pitch = math.radians(snap.pitch_deg) if math.isfinite(snap.pitch_deg) else 0.0
    vel = snap.velocity_ned if all(math.isfinite(v) for v in snap.velocity_ned) else (0.0, 0.0, 0.0)
    return OdometryValues(ned_to_enu(snap.position_ned), ned_to_enu(vel), yaw_enu, roll, pitch)


def battery_values(snap: TelemetrySnapshot) -> BatteryValues | None:
    """Voltage, discharge current and the remaining fraction (clipped to 0..1); None unless both V and I are known."""
    v, i = snap.battery_voltage_v, snap.battery_current_a
    if v is None or i is None or not (math.isfinite(v) and math.isfinite(i)):
        return None
    remaining = snap.battery_remaining if snap.battery_remaining is not None else math.nan
    return BatteryValues(v, i, min(max(remaining, 0.0), 1.0) if math.isfinite(remaining) else math.nan)


def camera_jpeg(frame: Frame) -> bytes | None:
    """A colour frame (RGB) as JPEG bytes; None for a depth frame or when OpenCV cannot encode it."""
    if frame.image.ndim != 3:
        return None
    bgr = cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR)
    ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    return jpeg.tobytes() if ok else None
