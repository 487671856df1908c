"""What a flight writes into its bag: the adapter between the plugin's parts and the recorder.

Everything here is called from the plugin's threads and never raises into them: a recorder
problem costs the bag, not the flight.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import cv2
import numpy as np

from flight.actions import VelocityCommand
from gcs_plugin.link import TelemetrySnapshot
from gcs_plugin.pipeline import DecisionRecord, Perceived
from gcs_plugin.recorder import BagRecorder, RecorderConfig

log = logging.getLogger(__name__)


def ned_to_enu(ned: tuple[float, float, float]) -> tuple[float, float, float]:
    """(north, east, down) -> (x east, y north, z up)."""
    n, e, d = ned
    return (e, n, -d)


class FlightLog:
    """Owns the :class:`BagRecorder` of one flight; integrates battery energy on the way.

    What goes in (topics: :mod:`gcs_plugin.topics`): camera frames as they arrive (colour sources only:
    a true-depth flight has no camera image, so its bag has no camera topic), the depth and command of
    every decision, every zero setpoint the supervisor sends (hover, land), odometry and battery, events.
    ``cmd_vel`` holds only setpoints that really went to the vehicle.
    """

    def __init__(self, path: Path, config: RecorderConfig | None = None, battery_period_s: float = 1.0) -> None:
        """``battery_period_s``: at most one battery message this often from :meth:`on_telemetry`."""
        self.path = path
        self.recorder = BagRecorder(path, config or RecorderConfig())
        self.energy_wh = 0.0
        self.battery_period_s = battery_period_s
        self.measuring_energy = False
        """:meth:`on_telemetry` integrates V x I into :attr:`energy_wh` while this is True (``uav-oa fly``:
        while avoiding, so that Wh/m is over the avoided path, not take-off and landing)."""
        self._last_power: tuple[float, float] | None = None
        self._last_battery: float | None = None
        self._armed: bool | None = None

    def open(self) -> FlightLog:
        self.recorder.open()
        return self

    def close(self) -> None:
        try:
            self.recorder.close()
        except Exception as err:
            log.error("bag %s: %s", self.path, err)

    def _safe(self, what: str, fn: object, *args: object, **kw: object) -> None:
        try:
            fn(*args, **kw)  # type: ignore[operator]
        except Exception as err:
            log.warning("bag: could not record %s: %s", what, err)

    def perceived(self, p: Perceived) -> None:
        """A camera frame as it arrived (RGB frames only; true-depth frames go in as depth)."""
        stamp = self.recorder.stamp_from_monotonic(p.frame.receive_time)
        if p.frame.image.ndim == 3:
            ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(p.frame.image, cv2.COLOR_RGB2BGR),
                                    [cv2.IMWRITE_JPEG_QUALITY, 85])
            if ok:
                self._safe("camera", self.recorder.record_camera, jpeg.tobytes(), stamp, log_time_ns=stamp)

    def decision(self, r: DecisionRecord) -> None:
        """A decision: depth it saw, the command (if the gate let it out), action, Q-values and attention."""
        rec = self.recorder
        frame_stamp = rec.stamp_from_monotonic(r.frame.receive_time)
        now = rec.stamp_from_monotonic(r.time)
        self._safe("depth", rec.record_depth, r.perceived.depth_m, frame_stamp, log_time_ns=now)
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
        t = self.recorder.stamp_from_monotonic(now_monotonic)
        self._safe("event", self.recorder.record_event, kind, message, values, stamp_ns=t, log_time_ns=t)
