"""The telemetry streams of the SITL vehicle by name: their MAVLink ids, default rates per link and rate limits.

Shared by the vehicle's configuration (:class:`sim.sitl.config.SitlConfig` checks its rate tables against
them) and by :mod:`sim.sitl.telemetry` and :mod:`sim.sitl.inbound`, which send and re-rate the streams;
what each stream carries is described in :mod:`sim.sitl.telemetry`.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["API_LINK_RATES_HZ", "GCS_LINK_RATES_HZ", "MAX_STREAM_RATE_HZ", "MIN_STREAM_RATE_HZ", "STREAM_IDS"]

M = mavlink2

API_LINK_RATES_HZ: tuple[tuple[str, float], ...] = (
    ("HEARTBEAT", 1.0),
    ("SYS_STATUS", 5.0),
    ("EXTENDED_SYS_STATE", 5.0),
    ("BATTERY_STATUS", 1.0),
    ("ATTITUDE", 50.0),
    ("ATTITUDE_QUATERNION", 50.0),
    ("LOCAL_POSITION_NED", 30.0),
    ("GLOBAL_POSITION_INT", 50.0),
    ("GPS_RAW_INT", 5.0),
    ("VFR_HUD", 4.0),
    ("HOME_POSITION", 0.5),
    ("DISTANCE_SENSOR", 10.0),
)
"""Default streams of the offboard-API link (PX4 'onboard'-like), Hz of wall time."""

GCS_LINK_RATES_HZ: tuple[tuple[str, float], ...] = (
    ("HEARTBEAT", 1.0),
    ("SYS_STATUS", 1.0),
    ("EXTENDED_SYS_STATE", 1.0),
    ("BATTERY_STATUS", 0.5),
    ("ATTITUDE", 20.0),
    ("ATTITUDE_QUATERNION", 10.0),
    ("LOCAL_POSITION_NED", 5.0),
    ("GLOBAL_POSITION_INT", 5.0),
    ("GPS_RAW_INT", 1.0),
    ("VFR_HUD", 4.0),
    ("HOME_POSITION", 0.5),
)

MAX_STREAM_RATE_HZ = 200.0
"""Fastest rate SET_MESSAGE_INTERVAL may ask for (faster requests are clamped)."""
MIN_STREAM_RATE_HZ = 1.0 / 3600.0
"""Slowest rate (slower requests are clamped)."""

STREAM_IDS: dict[str, int] = {
    "HEARTBEAT": M.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": M.MAVLINK_MSG_ID_SYS_STATUS,
    "EXTENDED_SYS_STATE": M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "BATTERY_STATUS": M.MAVLINK_MSG_ID_BATTERY_STATUS,
    "ATTITUDE": M.MAVLINK_MSG_ID_ATTITUDE,
    "ATTITUDE_QUATERNION": M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "LOCAL_POSITION_NED": M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "GLOBAL_POSITION_INT": M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "GPS_RAW_INT": M.MAVLINK_MSG_ID_GPS_RAW_INT,
    "VFR_HUD": M.MAVLINK_MSG_ID_VFR_HUD,
    "HOME_POSITION": M.MAVLINK_MSG_ID_HOME_POSITION,
    "DISTANCE_SENSOR": M.MAVLINK_MSG_ID_DISTANCE_SENSOR,
}
"""Stream name (as in :class:`sim.sitl.config.SitlConfig`'s rate tables) -> MAVLink message id."""
