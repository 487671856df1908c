"""The autopilot's pose, from its ground-station link (pymavlink, its own thread).

PX4's ground-station link sends LOCAL_POSITION_NED at about 1 Hz and no ATTITUDE_QUATERNION by default,
so the follower asks for both with SET_MESSAGE_INTERVAL (and asks again while they come slower than
half the rate asked), and for DISTANCE_SENSOR: a downward rangefinder's reading is the height the estimate's
may not be (:mod:`flight.height`). It sends no HEARTBEAT: it is not a ground station, and a heartbeat from it would
keep PX4's data-link-loss failsafe from ever noticing a dead ground station.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from flight.frames import Quaternion, euler_from_quaternion
from flight.height import RangeReading
from sim.errors import SimError

log = logging.getLogger(__name__)

LOCAL_POSITION_NED = 32
ATTITUDE_QUATERNION = 31
DISTANCE_SENSOR = 132
MAV_SENSOR_ROTATION_PITCH_270 = 25
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_NAV_LAND = 21
MAV_CMD_DO_SET_MODE = 176
SYSTEM_ID = 247
"""This tool's MAVLink system id (not MAVSDK's 245, not a ground station's 255)."""


class CosimError(SimError):
    """The co-simulation cannot run: no autopilot, no pose, a bad option."""


def pymavlink_url(url: str) -> str:
    """``udpin://0.0.0.0:14550`` (MAVSDK style) -> ``udpin:0.0.0.0:14550`` (pymavlink); CosimError if neither."""
    for scheme in ("udpin", "udpout", "tcp", "tcpin"):
        if url.startswith(f"{scheme}://"):
            return f"{scheme}:{url[len(scheme) + 3:]}"
        if url.startswith(f"{scheme}:"):
            return url
    raise CosimError(f"--autopilot {url!r}: expected udpin://HOST:PORT (the autopilot's ground-station link), "
                     "udpout://HOST:PORT or tcp://HOST:PORT")


@dataclass(frozen=True)
class AutopilotPose:
    """The newest pose: local NED position, attitude, and when each arrived (``time.monotonic()``)."""

    ned: tuple[float, float, float]
    roll: float
    pitch: float
    yaw_ned: float
    time_boot_ms: int
    position_time: float
    attitude_time: float
    rangefinder: RangeReading | None = None
    """The newest downward rangefinder reading, if the autopilot sends one."""


class PoseFollower:
    """Reads the autopilot's pose and state on a thread; :attr:`pose` is the newest (thread-safe)."""

    def __init__(self, url: str, rate_hz: float = 50.0) -> None:
        self.url = pymavlink_url(url)
        self.rate_hz = rate_hz
        self._conn: Any = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._ned: tuple[float, float, float] | None = None
        self._ned_time = 0.0
        self._boot_ms = 0
        self._att: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._att_time = 0.0
        self._range: RangeReading | None = None
        self.target: tuple[int, int] | None = None
        """(system, component) of the autopilot, once heard."""
        self.armed = False
        self.custom_mode = 0
        self.position_times: deque[float] = deque(maxlen=2000)
        self.listeners: list[Any] = []
        """Called with every new :class:`AutopilotPose` (on the follower's thread)."""
        self._last_request = 0.0

    # ---- life cycle ----------------------------------------------------------------------------
    def start(self) -> PoseFollower:
        try:
            self._conn = mavutil.mavlink_connection(self.url, source_system=SYSTEM_ID, source_component=1,
                                                    dialect="common", autoreconnect=True)
        except Exception as err:
            raise CosimError(f"cannot open the autopilot link {self.url}: {err}") from err
        self._thread = threading.Thread(target=self._run, name="cosim-follower", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._conn is not None:
            self._conn.close()

    def wait_for_pose(self, timeout_s: float) -> AutopilotPose:
        """The first pose with position and attitude; CosimError naming what never came."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            pose = self.pose
            if pose is not None and pose.attitude_time > 0:
                return pose
            time.sleep(0.05)
        what = "no HEARTBEAT from an autopilot" if self.target is None else (
            "no LOCAL_POSITION_NED" if self._ned is None else "no ATTITUDE_QUATERNION")
        raise CosimError(f"{what} on {self.url} within {timeout_s:g} s (is the autopilot's ground-station link "
                         "sending there?)")

    @property
    def pose(self) -> AutopilotPose | None:
        with self._lock:
            if self._ned is None:
                return None
            return AutopilotPose(self._ned, *self._att, self._boot_ms, self._ned_time, self._att_time, self._range)

    def position_rate_hz(self, window_s: float = 2.0) -> float:
        now = time.monotonic()
        times = [t for t in list(self.position_times) if t >= now - window_s]
        return (len(times) - 1) / (times[-1] - times[0]) if len(times) > 2 and times[-1] > times[0] else 0.0

    # ---- commands to the autopilot ----------------------------------------------------------------
    def command(self, command: int, *params: float) -> None:
        """A COMMAND_LONG to the autopilot (no wait for the ACK)."""
        if self._conn is None or self.target is None:
            return
        p = [*params, *[0.0] * (7 - len(params))]
        self._conn.mav.command_long_send(self.target[0], self.target[1], command, 0, *p)

    def _request_streams(self) -> None:
        interval_us = 1e6 / self.rate_hz
        for msg_id in (LOCAL_POSITION_NED, ATTITUDE_QUATERNION, DISTANCE_SENSOR):
            self.command(MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
        self._last_request = time.monotonic()

    # ---- the thread ------------------------------------------------------------------------------
    def _run(self) -> None:
        conn = self._conn
        while not self._stop.is_set():
            try:
                msg = conn.recv_match(blocking=True, timeout=0.2)
            except Exception as err:  # a bad datagram must not end the follower
                log.debug("cosim follower: %s", err)
                continue
            now = time.monotonic()
            if self.target is not None and now - self._last_request > 2.0 and \
                    self.position_rate_hz() < 0.5 * self.rate_hz:
                self._request_streams()
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "HEARTBEAT":
                if msg.type == 6 or msg.autopilot == 8:  # a ground station, or not an autopilot
                    continue
                if self.target is None:
                    self.target = (msg.get_srcSystem(), msg.get_srcComponent())
                    self._request_streams()
                self.armed = bool(msg.base_mode & 128)
                self.custom_mode = int(msg.custom_mode)
            elif kind == "LOCAL_POSITION_NED":
                with self._lock:
                    self._ned = (float(msg.x), float(msg.y), float(msg.z))
                    self._ned_time = now
                    self._boot_ms = int(msg.time_boot_ms)
                self.position_times.append(now)
                self._notify()
            elif kind == "DISTANCE_SENSOR" and int(msg.orientation) == MAV_SENSOR_ROTATION_PITCH_270:
                with self._lock:  # centimetres on the wire
                    self._range = RangeReading(msg.current_distance / 100.0, msg.min_distance / 100.0,
                                               msg.max_distance / 100.0, now)
            elif kind == "ATTITUDE_QUATERNION":
                roll, pitch, yaw = euler_from_quaternion(
                    Quaternion(float(msg.q1), float(msg.q2), float(msg.q3), float(msg.q4)))
                if all(math.isfinite(v) for v in (roll, pitch, yaw)):
                    with self._lock:
                        self._att = (roll, pitch, yaw)
                        self._att_time = now

    def _notify(self) -> None:
        pose = self.pose
        if pose is None:
            return
        for listener in list(self.listeners):
            try:
                listener(pose)
            except Exception:
                log.exception("cosim pose listener failed")
