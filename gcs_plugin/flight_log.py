"""What a flight writes into its bag: the adapter between the plugin's parts and the recorder.

Everything after :meth:`FlightLog.open` is called from the plugin's threads and never raises into
them: a recorder problem costs the bag, not the flight.

The images are nearly all of a bag (measured in docs/performance.md, "Recording cost"): a ``full``
recording keeps every camera frame (JPEG) and every decision's depth (float metres, 300 KB at
320x240), about 100 MB per minute of avoidance. :data:`RECORD_PROFILES` name lighter ones for long
flights; every profile keeps the small topics whole and stays readable by ``uav-oa analyze``.
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import numpy.typing as npt

from flight.actions import VelocityCommand
from flight.frames import ned_to_enu
from gcs_plugin.link import TelemetrySnapshot
from gcs_plugin.pipeline import DecisionRecord, Perceived
from gcs_plugin.recorder import BagRecorder, RecorderConfig
from gcs_plugin.video import Frame

log = logging.getLogger(__name__)

JPEG_QUALITY = 85
"""Quality of the recorded camera JPEGs (the frames arrive decoded; a 320x240 frame is ~8 KB)."""


@dataclass(frozen=True)
class RecordProfile:
    """Which images a bag keeps; odometry, battery, commands, actions, Q-values and events are always whole."""

    camera: Literal["every", "decisions", "none"]
    """``every`` frame as it arrives, only the frames a ``decision`` was made on (``--replay`` still has
    each one), or ``none``."""
    depth_period_s: float | None
    """A decision's depth at most this often (0: every decision; None: no depth)."""
    depth_encoding: Literal["32FC1", "16UC1"] = "32FC1"
    """Float metres, or millimetres at half the bytes (``uav-oa analyze`` reads both)."""


RECORD_PROFILES: dict[str, RecordProfile] = {
    "full": RecordProfile("every", 0.0, "32FC1"),
    "light": RecordProfile("decisions", 1.0, "16UC1"),
    "no-images": RecordProfile("none", None),
}
"""``uav-oa fly --record``'s choices (:data:`gcs_plugin.cli_options.RECORD_CHOICES` lists the same names)."""


def folder_bytes(path: Path) -> int:
    """Bytes of the files under ``path`` (0 if it does not exist)."""
    total = 0
    for root, _dirs, files in os.walk(path):
        for name in files:
            try:
                total += os.path.getsize(os.path.join(root, name))
            except OSError:  # a file moved away while walking (a segment being closed)
                continue
    return total


class FlightLog:
    """Owns the :class:`BagRecorder` of one flight; integrates battery energy on the way.

    What goes in (topics: :mod:`gcs_plugin.topics`): camera frames as they arrive (colour sources only:
    a true-depth flight has no camera image, so its bag has no camera topic), the depth and command of
    every decision, every zero setpoint the supervisor sends (hover, land), odometry and battery, events.
    ``cmd_vel`` holds only setpoints that really went to the vehicle. ``profile`` (a
    :data:`RECORD_PROFILES` name) thins the images.

    The bag folder is created by :meth:`open` (``uav-oa fly``: once the vehicle is connected), so a
    flight that fails before leaves nothing on disk; the events logged until then are kept in memory
    and written first. The constructor only checks that the folder could be created.
    """

    def __init__(self, path: Path, config: RecorderConfig | None = None, battery_period_s: float = 1.0,
                 profile: str = "full") -> None:
        """``battery_period_s``: at most one battery message this often from :meth:`on_telemetry`.
        Raises :class:`gcs_plugin.recorder.RecorderError` when ``path`` exists or cannot be created."""
        if profile not in RECORD_PROFILES:
            raise ValueError(f"recording profile must be one of {', '.join(RECORD_PROFILES)}, got {profile!r}")
        BagRecorder.check_path(path)
        self.path = path
        self.profile_name = profile
        self.profile = RECORD_PROFILES[profile]
        self.recorder = BagRecorder(path, config or RecorderConfig())
        self.energy_wh = 0.0
        self.battery_period_s = battery_period_s
        self.measuring_energy = False
        """:meth:`on_telemetry` integrates V x I into :attr:`energy_wh` while this is True (``uav-oa fly``:
        while avoiding, so that Wh/m is over the avoided path, not take-off and landing)."""
        self.bytes_written: int | None = None
        """Bytes of the closed bag on disk (None until :meth:`close` of an opened log)."""
        self.recorded_s: float | None = None
        """Seconds from :meth:`open` to :meth:`close`."""
        self._pending: list[tuple[str, str, float, dict[str, object]]] = []
        self._opened_at: float | None = None
        self._last_power: tuple[float, float] | None = None
        self._last_battery: float | None = None
        self._armed: bool | None = None
        self._last_depth: float | None = None
        self._last_camera_frame: Frame | None = None

    def open(self) -> FlightLog:
        """Create the bag folder and write the events logged so far."""
        self.recorder.open()
        self._opened_at = time.monotonic()
        pending, self._pending = self._pending, []
        for kind, message, now, values in pending:
            self.event(kind, message, now, **values)
        self.event("state", f"recording: {self.profile_name}", self._opened_at, record=self.profile_name)
        return self

    def close(self) -> None:
        """Close the bag (nothing at all if it was never opened) and measure what it cost."""
        self._pending = []
        if self._opened_at is None:
            return
        try:
            self.recorder.close()
        except Exception as err:
            log.error("bag %s: %s", self.path, err)
        self.recorded_s = time.monotonic() - self._opened_at
        self.bytes_written = folder_bytes(self.path)
        log.info("bag %s: %s (--record %s)", self.path, self.cost_text(), self.profile_name)

    def cost(self) -> tuple[float, float] | None:
        """(MB on disk, MB per minute of recording) of the closed bag; None before :meth:`close` of an opened log."""
        if self.bytes_written is None or self.recorded_s is None:
            return None
        mb = self.bytes_written / 1e6
        return mb, mb / max(self.recorded_s, 1e-3) * 60.0

    def cost_text(self) -> str:
        """``"36.8 MB in 32 s, 69.0 MB per minute"`` of a closed bag ("" before)."""
        cost = self.cost()
        if cost is None or self.recorded_s is None:
            return ""
        return f"{cost[0]:.1f} MB in {self.recorded_s:.0f} s, {cost[1]:.1f} MB per minute"

    def _safe(self, what: str, fn: object, *args: object, **kw: object) -> None:
        try:
            fn(*args, **kw)  # type: ignore[operator]
        except Exception as err:
            log.warning("bag: could not record %s: %s", what, err)

    def perceived(self, p: Perceived) -> None:
        """A camera frame as it arrived (RGB frames only; true-depth frames go in as depth)."""
        if self.profile.camera == "every":
            self._camera(p.frame)

    def _camera(self, frame: Frame) -> None:
        if frame.image.ndim != 3:
            return
        stamp = self.recorder.stamp_from_monotonic(frame.receive_time)
        ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR),
                                [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if ok:
            self._safe("camera", self.recorder.record_camera, jpeg.tobytes(), stamp, log_time_ns=stamp)

    def _decision_images(self, r: DecisionRecord, frame_stamp: int, now: int) -> None:
        """The images of a decision the profile keeps (a frame decided on twice goes in once)."""
        profile = self.profile
        if profile.camera == "decisions" and r.frame is not self._last_camera_frame:
            self._last_camera_frame = r.frame
            self._camera(r.frame)
        period = profile.depth_period_s
        if period is None or (self._last_depth is not None and r.time - self._last_depth < period):
            return
        self._last_depth = r.time
        depth: npt.NDArray[np.float32] = r.perceived.depth_m
        self._safe("depth", self.recorder.record_depth, depth, frame_stamp, log_time_ns=now,
                   encoding=profile.depth_encoding)

    def decision(self, r: DecisionRecord) -> None:
        """A decision: depth it saw, the command (if the gate let it out), action, Q-values and attention."""
        rec = self.recorder
        frame_stamp = rec.stamp_from_monotonic(r.frame.receive_time)
        now = rec.stamp_from_monotonic(r.time)
        self._decision_images(r, frame_stamp, now)
        if r.sent:  # held back by a hover or land: the vehicle got the supervisor's zero instead
            self._safe("command", rec.record_command, r.command, frame_stamp, log_time_ns=now)
        self._safe("action", rec.record_action, r.decision.action, log_time_ns=now)
        if r.decision.q_values is not None:
            self._safe("q-values", rec.record_q_values, np.asarray(r.decision.q_values), log_time_ns=now)
        if r.decision.attention is not None:
            self._safe("attention", rec.record_attention, np.asarray(r.decision.attention), log_time_ns=now)

    def setpoint(self, command: VelocityCommand, now_monotonic: float) -> None:
        """A setpoint sent outside the decisions (the supervisor's zero velocity on hover or land)."""
        t = self.recorder.stamp_from_monotonic(now_monotonic)
        self._safe("command", self.recorder.record_command, command, t, log_time_ns=t)

    def on_telemetry(self, snap: TelemetrySnapshot) -> None:
        """A :attr:`gcs_plugin.link.VehicleLink.telemetry_listeners` entry: odometry at every update, battery
        at most every ``battery_period_s``."""
        now = snap.position_time if snap.position_time is not None else time.monotonic()
        if snap.armed != self._armed:  # the window ``uav-oa analyze`` measures in: arm to disarm
            if self._armed is not None or snap.armed:
                self.event("state", "armed" if snap.armed else "disarmed", now, armed=snap.armed)
            self._armed = snap.armed
        with_battery = self._last_battery is None or now - self._last_battery >= self.battery_period_s
        if with_battery and snap.battery_voltage_v is not None:
            self._last_battery = now
        self.telemetry(snap, now, with_battery=with_battery, integrate_energy=self.measuring_energy)

    def telemetry(self, snap: TelemetrySnapshot, now_monotonic: float, with_battery: bool,
                  integrate_energy: bool = True) -> None:
        """Odometry (and battery): ENU pose from PX4's NED; energy integrated from V x I if ``integrate_energy``."""
        rec = self.recorder
        t = rec.stamp_from_monotonic(now_monotonic)
        if all(math.isfinite(v) for v in snap.position_ned):
            yaw_enu = math.pi / 2 - math.radians(snap.yaw_deg if math.isfinite(snap.yaw_deg) else 0.0)
            roll = math.radians(snap.roll_deg) if math.isfinite(snap.roll_deg) else 0.0
            pitch = math.radians(snap.pitch_deg) if math.isfinite(snap.pitch_deg) else 0.0
            vel = snap.velocity_ned if all(math.isfinite(v) for v in snap.velocity_ned) else (0.0, 0.0, 0.0)
            self._safe("odometry", rec.record_odometry, ned_to_enu(snap.position_ned), ned_to_enu(vel), yaw_enu,
                       roll, pitch, t, log_time_ns=t)
        v, i = snap.battery_voltage_v, snap.battery_current_a
        if v is not None and i is not None and math.isfinite(v) and math.isfinite(i):
            if not integrate_energy:
                self._last_power = None  # a pause: the time until the next integrated sample does not count
            elif self._last_power is not None:
                t0, p0 = self._last_power
                self.energy_wh += max(p0, 0.0) * max(now_monotonic - t0, 0.0) / 3600.0
            if integrate_energy:
                self._last_power = (now_monotonic, v * i)
            if with_battery:
                remaining = snap.battery_remaining if snap.battery_remaining is not None else math.nan
                self._safe("battery", rec.record_battery, v, i, min(max(remaining, 0.0), 1.0)
                           if math.isfinite(remaining) else math.nan, t, log_time_ns=t)

    def event(self, kind: str, message: str, now_monotonic: float, **values: object) -> None:
        """An event; before :meth:`open` it waits in memory (with its own time) for the bag."""
        if self._opened_at is None:
            self._pending.append((kind, message, now_monotonic, values))
            return
        t = self.recorder.stamp_from_monotonic(now_monotonic)
        self._safe("event", self.recorder.record_event, kind, message, values, stamp_ns=t, log_time_ns=t)
