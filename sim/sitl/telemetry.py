"""What the SITL vehicle sends: its telemetry streams, their rates and the encoding of each message.

Streams (per link, wall-clock rates, Hz; ``SET_MESSAGE_INTERVAL`` changes them per link)
=========================================================================================
=======================  ======  ======  ================================================
message                  api     gcs     source
=======================  ======  ======  ================================================
HEARTBEAT                1       1       mode (PX4 custom_mode), armed, system status
SYS_STATUS               5       1       sensors present/enabled/healthy, pre-arm, battery
EXTENDED_SYS_STATE       5       1       landed state
BATTERY_STATUS           1       0.5     :class:`sim.battery.Battery` fed the model's power
ATTITUDE                 50      20      roll, pitch, yaw (NED), body rates
ATTITUDE_QUATERNION      50      10      the same as a quaternion (NED)
LOCAL_POSITION_NED       30      5       world position/velocity in NED (origin: world origin)
GLOBAL_POSITION_INT      50      5       origin lat/lon + local offset, heading
GPS_RAW_INT              5       1       3D fix, 14 satellites
VFR_HUD                  4       4       speeds, heading, throttle, climb
HOME_POSITION            0.5     0.5     the floor point where the vehicle last armed
DISTANCE_SENSOR          10      0       a downward rangefinder, true height, as PX4 SIH's
=======================  ======  ======  ================================================

``REQUEST_MESSAGE`` answers AUTOPILOT_VERSION (PARAM_ENCODE_BYTEWISE, COMMAND_INT, MAVLINK2, ...),
HOME_POSITION or any streamed message once (:data:`REQUESTABLE`).  Stream rates are capped at
:data:`MAX_STREAM_RATE_HZ`; HEARTBEAT cannot be changed.  STATUSTEXT goes out on both links for every event.

Frames and heights: LOCAL_POSITION_NED is the world frame turned NED (x north = world y, y east =
world x, z down = -height), its origin the world origin on the floor, moved by the estimator's offset
(:mod:`sim.sitl.estimator`); GLOBAL_POSITION_INT adds the offsets to ``origin_lat_deg/origin_lon_deg``
(flat Earth) and ``origin_alt_m``.  Heights are those of the gym environment: the centre of gravity above
the floor (about 0.12 m when landed, 1.2 m at the avoidance altitude), so ``relative_alt`` reads 0.12 m on
the ground, not 0. DISTANCE_SENSOR is the truth the estimator's height is not: mounted under the vehicle
(0 cm on the ground, as PX4 SIH's reads; range 0-100 m, orientation ``PITCH_270``), along the body's down axis.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from flight.frames import quaternion_from_euler
from sim.battery import Battery
from sim.dynamics import GROUND_CG_HEIGHT_M
from sim.simworld import SimulatedWorld
from sim.sitl.config import SitlConfig
from sim.sitl.estimator import EstimatorOffset
from sim.sitl.links import Link
from sim.sitl.px4 import Commander, Event, FlightMode
from sim.sitl.snapshot import VehicleSnapshot
from sim.sitl.streams import API_LINK_RATES_HZ, GCS_LINK_RATES_HZ, MAX_STREAM_RATE_HZ, MIN_STREAM_RATE_HZ, STREAM_IDS

__all__ = [
    "API_LINK_RATES_HZ",
    "GCS_LINK_RATES_HZ",
    "MAX_STREAM_RATE_HZ",
    "MIN_STREAM_RATE_HZ",
    "REQUESTABLE",
    "STREAM_IDS",
    "Telemetry",
]

log = logging.getLogger(__name__)

M = mavlink2

REQUESTABLE = {*STREAM_IDS.values(), M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}
"""Message ids REQUEST_MESSAGE may ask for."""

_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)
_CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
_FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # "v1.15.0 release", PX4's encoding
_EARTH_RADIUS_M = 6378137.0
_UINT16_MAX = 0xFFFF


def _clip_int(v: float, lo: int, hi: int) -> int:
    """``v`` rounded into a MAVLink integer field's [lo, hi]; 0 for a NaN or inf."""
    if not math.isfinite(v):
        return 0
    return int(min(hi, max(lo, round(v))))


class Telemetry:
    """The vehicle's outbound side: each link's streams sent when due, single messages on request, and
    STATUSTEXT, every message built from the latest snapshot and the commander, estimator and battery
    behind it."""

    def __init__(
        self,
        config: SitlConfig,
        commander: Commander,
        estimator: EstimatorOffset,
        battery: Battery,
        stats: dict[str, int],
    ) -> None:
        self.config = config
        self._commander = commander
        self._estimator = estimator
        self._battery = battery
        self.stats = stats
        """The vehicle's counters: ``tx_packets`` and ``tx_errors`` are kept here."""

    def stream(
        self, links: Sequence[Link], now_wall: float, snap: VehicleSnapshot, world: SimulatedWorld | None
    ) -> None:
        """Send every stream due at wall time ``now_wall`` (each message built once for all links)."""
        cache: dict[int, Any] = {}
        for link in links:
            for msg_id, interval in list(link.intervals.items()):
                due = link.next_due.get(msg_id)
                if due is None:
                    link.next_due[msg_id] = now_wall  # send at once
                    due = now_wall
                if now_wall + 1e-4 < due:
                    continue
                self.send_one(link, msg_id, snap, world, cache)
                nxt = due + interval
                link.next_due[msg_id] = nxt if nxt > now_wall else now_wall + interval
            for msg_id in [k for k in link.next_due if k not in link.intervals]:
                del link.next_due[msg_id]
        self.stats["tx_packets"] = sum(link.tx_packets for link in links)
        self.stats["tx_errors"] = sum(link.tx_errors for link in links)

    def send_one(
        self,
        link: Link,
        msg_id: int,
        snap: VehicleSnapshot,
        world: SimulatedWorld | None,
        cache: dict[int, Any] | None = None,
    ) -> None:
        """Send message ``msg_id`` on ``link`` now (from ``cache`` when it was built this round)."""
        msg = cache.get(msg_id) if cache is not None else None
        if msg is None:
            try:
                msg = self.build(link.mav, msg_id, snap, world)
            except Exception:
                self.stats["tx_errors"] += 1
                log.debug("could not build message %d", msg_id, exc_info=True)
                return
            if msg is None:
                return
            if cache is not None:
                cache[msg_id] = msg
        link.send(msg)

    @staticmethod
    def send_statustext(links: Sequence[Link], event: Event) -> None:
        """``event`` as a STATUSTEXT on every link (its text cut to the field's 50 bytes)."""
        text = event.text.encode("utf-8", "replace")[:50]
        for link in links:
            link.send(link.mav.statustext_encode(int(event.severity), text))

    def _geodetic(self, x: float, y: float) -> tuple[int, int]:
        lat0 = math.radians(self.config.origin_lat_deg)
        lat = self.config.origin_lat_deg + math.degrees(y / _EARTH_RADIUS_M)
        lon = self.config.origin_lon_deg + math.degrees(x / (_EARTH_RADIUS_M * math.cos(lat0)))
        return _clip_int(lat * 1e7, -900000000, 900000000), _clip_int(lon * 1e7, -1800000000, 1800000000)

    def build(self, mav: Any, msg_id: int, snap: VehicleSnapshot, world: SimulatedWorld | None) -> Any:
        """Message ``msg_id`` encoded with ``mav`` from ``snap`` (the commander, estimator and battery as they
        are now), or None for a message this vehicle does not send."""
        s = snap.state
        c = self._commander
        t_ms = int(snap.time_s * 1000.0) & 0xFFFFFFFF
        t_us = int(snap.time_s * 1e6)
        ox, oy, oz = self._estimator.offset_enu
        x, y, z = s.position[0] + ox, s.position[1] + oy, s.position[2] + oz  # the estimator's, not the truth
        ve, vn, vu = s.velocity
        vu += self._estimator.flight_drift_rate_m_s  # the estimated climb rate carries the drift's
        home_oz = oz - self._estimator.flight_drift_m  # the commander's home is in its own (drifted) heights
        yaw_ned = math.atan2(math.sin(math.pi / 2.0 - s.yaw), math.cos(math.pi / 2.0 - s.yaw))
        heading_deg = math.degrees(yaw_ned) % 360.0
        p, q, r = s.body_rates
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
            if snap.mode in (FlightMode.POSCTL,):
                base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            else:
                base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
            if snap.mode.is_auto:
                base |= M.MAV_MODE_FLAG_AUTO_ENABLED
            if snap.armed:
                base |= M.MAV_MODE_FLAG_SAFETY_ARMED
            if snap.crashed:
                status = M.MAV_STATE_EMERGENCY
            elif c.failsafe is not None:
                status = M.MAV_STATE_CRITICAL
            elif snap.armed:
                status = M.MAV_STATE_ACTIVE
            else:
                status = M.MAV_STATE_STANDBY
            return mav.heartbeat_encode(
                M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, snap.mode.custom_mode, status, 3
            )
        if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            health = _SENSORS | (M.MAV_SYS_STATUS_PREARM_CHECK if c.armable(snap.time_s) else 0)
            present = _SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK
            return mav.sys_status_encode(
                present,
                present,
                health,
                200,
                _clip_int(snap.battery_voltage_v * 1000.0, 0, 65534),
                _clip_int(snap.battery_current_a * 100.0, 0, 32767),
                _clip_int(snap.battery_remaining * 100.0, 0, 100),
                0,
                0,
                0,
                0,
                0,
                0,
            )
        if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, int(snap.landed_state))
        if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            cells = self.config.battery.cells
            cell_mv = _clip_int(snap.battery_voltage_v * 1000.0 / cells, 0, 65534)
            voltages = [cell_mv if i < cells else _UINT16_MAX for i in range(10)]
            return mav.battery_status_encode(
                0,
                M.MAV_BATTERY_FUNCTION_ALL,
                M.MAV_BATTERY_TYPE_LIPO,
                32767,
                voltages,
                _clip_int(snap.battery_current_a * 100.0, 0, 32767),
                _clip_int(self._battery.consumed_ah * 1000.0, 0, 2**31 - 1),
                _clip_int(snap.battery_energy_wh * 36.0, 0, 2**31 - 1),  # hJ
                _clip_int(snap.battery_remaining * 100.0, 0, 100),
                0,
                M.MAV_BATTERY_CHARGE_STATE_OK,
                [0, 0, 0, 0],
                0,
                0,
            )
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            return mav.attitude_encode(t_ms, s.roll, s.pitch, yaw_ned, p, q, r)
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            w, qx, qy, qz = quaternion_from_euler(s.roll, s.pitch, yaw_ned)  # body FRD -> NED
            return mav.attitude_quaternion_encode(t_ms, w, qx, qy, qz, p, q, r, [0.0, 0.0, 0.0, 0.0])
        if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return mav.local_position_ned_encode(t_ms, y, x, -z, vn, ve, -vu)
        if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon = self._geodetic(x, y)
            return mav.global_position_int_encode(
                t_ms,
                lat,
                lon,
                _clip_int((self.config.origin_alt_m + z) * 1000.0, -(2**31), 2**31 - 1),
                _clip_int((z - (c.home[2] + home_oz)) * 1000.0, -(2**31), 2**31 - 1),
                _clip_int(vn * 100.0, -32768, 32767),
                _clip_int(ve * 100.0, -32768, 32767),
                _clip_int(-vu * 100.0, -32768, 32767),
                _clip_int(heading_deg * 100.0, 0, 35999),
            )
        if msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon = self._geodetic(x, y)
            ground = math.hypot(ve, vn)
            cog = _clip_int((math.degrees(math.atan2(ve, vn)) % 360.0) * 100.0, 0, 35999) if ground > 0.2 else 65535
            alt_mm = _clip_int((self.config.origin_alt_m + z) * 1000.0, -(2**31), 2**31 - 1)
            return mav.gps_raw_int_encode(
                t_us,
                M.GPS_FIX_TYPE_3D_FIX,
                lat,
                lon,
                alt_mm,
                70,
                100,
                _clip_int(ground * 100.0, 0, 65534),
                cog,
                14,
                alt_mm,
                500,
                800,
                200,
                0,
                0,
            )
        if msg_id == M.MAVLINK_MSG_ID_VFR_HUD:
            ground = math.hypot(ve, vn)
            hover = world.dynamics.mass_kg * 9.81 / 4.0 if world is not None else 1.0
            thrust = sum(s.rotor_thrusts_n) / 4.0
            throttle = _clip_int(50.0 * thrust / hover, 0, 100)
            return mav.vfr_hud_encode(
                ground, ground, _clip_int(heading_deg, 0, 359), throttle, self.config.origin_alt_m + z, vu
            )
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            hx, hy, hz, _hyaw = c.home
            hx, hy, hz = hx + ox, hy + oy, hz + home_oz
            lat, lon = self._geodetic(hx, hy)
            return mav.home_position_encode(
                lat,
                lon,
                _clip_int((self.config.origin_alt_m + hz) * 1000.0, -(2**31), 2**31 - 1),
                hy,
                hx,
                -hz,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                t_us,
            )
        if msg_id == M.MAVLINK_MSG_ID_DISTANCE_SENSOR:
            tilt = max(0.1, math.cos(s.roll) * math.cos(s.pitch))
            slant_cm = 100.0 * max(0.0, s.position[2] - GROUND_CG_HEIGHT_M) / tilt
            return mav.distance_sensor_encode(t_ms, 0, 10000, _clip_int(slant_cm, 0, 10000),
                                              M.MAV_DISTANCE_SENSOR_LASER, 0, M.MAV_SENSOR_ROTATION_PITCH_270, 0)
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            uid = 0x5349544C00000000 | self.config.system_id  # "SITL"
            return mav.autopilot_version_encode(
                _CAPABILITIES, _FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18
            )
        return None
