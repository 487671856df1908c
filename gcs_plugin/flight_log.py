"""What a flight writes into its bag and shows live: the adapter between the plugin's parts and the
recorder (and the live Foxglove server, :mod:`gcs_plugin.live_publisher`, when ``--live`` asks for it).

Everything after :meth:`FlightLog.open` is called from the plugin's threads and never raises into
them: a recorder problem costs the bag, not the flight; the live server only ever gets an offer that
returns at once.

The images are nearly all of a bag (measured in docs/performance.md, "Recording cost"): a ``full``
recording keeps every camera frame (JPEG) and every decision's depth (float metres, 300 KB at
320x240), about 100 MB per minute of avoidance. :data:`RECORD_PROFILES` name lighter ones for long
flights; every profile keeps the small topics whole and stays readable by ``uav-oa analyze``.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from flight.actions import VelocityCommand
from flight.height import RangeReading
from gcs_plugin.flight_values import battery_values, camera_jpeg, odometry_values
from gcs_plugin.link import TelemetrySnapshot
from gcs_plugin.pipeline import DecisionRecord, Perceived
from gcs_plugin.recorder import BagRecorder, RecorderConfig
from gcs_plugin.video import Frame

if TYPE_CHECKING:
    from gcs_plugin.live_publisher import LivePublisher

log = logging.getLogger(__name__)

SUPERVISOR_STATE_PERIOD_S = 1.0
"""The supervisor's state is recorded at each change and at least this often (a late viewer sees it)."""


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
"""``uav-oa fly --record``'s choices (:data:`uav_oa.cli_options.RECORD_CHOICES` lists the same names)."""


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
    every decision, every zero setpoint the supervisor sends (hover, land), odometry and battery, each downward
    rangefinder reading once, events.
    ``cmd_vel`` holds only setpoints that really went to the vehicle. ``profile`` (a
    :data:`RECORD_PROFILES` name) thins the images.

    The bag folder is created by :meth:`open` (``uav-oa fly``: once the vehicle is connected), so a
    flight that fails before leaves nothing on disk; the events logged until then are kept in memory
    and written first. The constructor only checks that the folder could be created.

    ``live`` (started by its owner) gets every value as it comes, events before :meth:`open` included,
    whatever the profile; ``path`` None: no bag, only ``live``.
    """

    def __init__(self, path: Path | None, config: RecorderConfig | None = None, battery_period_s: float = 1.0,
                 profile: str = "full", live: LivePublisher | None = None) -> None:
        """``battery_period_s``: at most one battery message this often from :meth:`on_telemetry`.
        Raises :class:`gcs_plugin.recorder.RecorderError` when ``path`` exists or cannot be created."""
        if profile not in RECORD_PROFILES:
            raise ValueError(f"recording profile must be one of {', '.join(RECORD_PROFILES)}, got {profile!r}")
        if path is not None:
            BagRecorder.check_path(path)
        self.path = path
        self.profile_name = profile
        self.profile = RECORD_PROFILES[profile]
        self.recorder = BagRecorder(path, config or RecorderConfig()) if path is not None else None
        self.live = live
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
        self._last_range: RangeReading | None = None
        self._armed: bool | None = None
        self._last_depth: float | None = None
        self._last_camera_frame: Frame | None = None
        self._state_lock = threading.Lock()
        self._last_state: tuple[str, float] | None = None

    def open(self) -> FlightLog:
        """Create the bag folder and write the events logged so far (without a bag: nothing to do)."""
        if self.recorder is None:
            return self
        self.recorder.open()
        self._opened_at = time.monotonic()
        pending, self._pending = self._pending, []
        for kind, message, now, values in pending:
            self._bag_event(kind, message, now, values)
        self.event("state", f"recording: {self.profile_name}", self._opened_at, record=self.profile_name)
        return self

    def close(self) -> None:
        """Close the bag (nothing at all if it was never opened) and measure what it cost; stop ``live``."""
        self._pending = []
        if self.live is not None:
            try:
                stats = self.live.close()
                log.info("live: published %d messages, %d dropped before sending", sum(stats.published.values()),
                         sum(stats.dropped.values()))
            except Exception as err:
                log.error("live: %s", err)
        if self._opened_at is None or self.recorder is None:
            return
        try:
            self.recorder.close()
        except Exception as err:
            log.error("bag %s: %s", self.path, err)
        self.recorded_s = time.monotonic() - self._opened_at
        self.bytes_written = folder_bytes(self.recorder.path)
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
            log.warning("could not record %s: %s", what, err)

    def perceived(self, p: Perceived) -> None:
        """A camera frame as it arrived (RGB frames only; true-depth frames go in as depth)."""
        if self.live is not None:
            self._safe("live images", self.live.perceived, p)
        if self.recorder is not None and self.profile.camera == "every":
            self._camera(p.frame)

    def _camera(self, frame: Frame) -> None:
        if self.recorder is None or frame.image.ndim != 3:
            return
        stamp = self.recorder.stamp_from_monotonic(frame.receive_time)
        jpeg = camera_jpeg(frame)
        if jpeg is not None:
            self._safe("camera", self.recorder.record_camera, jpeg, stamp, log_time_ns=stamp)

    def _decision_images(self, r: DecisionRecord, frame_stamp: int, now: int) -> None:
        """The images of a decision the profile keeps (a frame decided on twice goes in once)."""
        profile = self.profile
        if self.recorder is None:
            return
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
        """A decision: depth it saw, the command (if the gate let it out), action, Q-values, attention, latency."""
        if self.live is not None:
            self._safe("live decision", self.live.decision, r)
        rec = self.recorder
        if rec is None:
            return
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
        self._safe("latency", rec.record_latency, r.latency_s * 1e3, log_time_ns=now)

    def setpoint(self, command: VelocityCommand, now_monotonic: float) -> None:
        """A setpoint sent outside the decisions (the supervisor's zero velocity on hover or land)."""
        if self.live is not None:
            self._safe("live setpoint", self.live.setpoint, command, now_monotonic)
        if self.recorder is None:
            return
        t = self.recorder.stamp_from_monotonic(now_monotonic)
        self._safe("command", self.recorder.record_command, command, t, log_time_ns=t)

    def supervisor_state(self, state: str, now_monotonic: float) -> None:
        """The supervisor's decision (``fly``, ``hover``, ``land``, ``rtl``): kept when it changed or
        :data:`SUPERVISOR_STATE_PERIOD_S` after the last one (call it as often as convenient, any thread)."""
        with self._state_lock:
            last = self._last_state
            if last is not None and last[0] == state and now_monotonic - last[1] < SUPERVISOR_STATE_PERIOD_S:
                return
            self._last_state = (state, now_monotonic)
        if self.live is not None:
            self._safe("live supervisor state", self.live.supervisor_state, state, now_monotonic)
        if self.recorder is not None and self._opened_at is not None:
            t = self.recorder.stamp_from_monotonic(now_monotonic)
            self._safe("supervisor state", self.recorder.record_supervisor_state, state, log_time_ns=t)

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
        reading = snap.rangefinder
        if reading is not None and reading != self._last_range:  # telemetry updates far more often than it reads
            self._last_range = reading
            self.rangefinder(reading)

    def rangefinder(self, reading: RangeReading) -> None:
        """One downward rangefinder reading, at its receive time."""
        if self.live is not None:
            self._safe("live rangefinder", self.live.rangefinder, reading)
        rec = self.recorder
        if rec is not None:
            t = rec.stamp_from_monotonic(reading.time)
            self._safe("rangefinder", rec.record_rangefinder, reading.distance_m, reading.min_m, reading.max_m, t,
                       log_time_ns=t)

    def telemetry(self, snap: TelemetrySnapshot, now_monotonic: float, with_battery: bool,
                  integrate_energy: bool = True) -> None:
        """Odometry (and battery): ENU pose from PX4's NED; energy integrated from V x I if ``integrate_energy``."""
        if self.live is not None:
            self._safe("live telemetry", self.live.telemetry, snap, now_monotonic, with_battery)
        rec = self.recorder
        t = rec.stamp_from_monotonic(now_monotonic) if rec is not None else 0
        odo = odometry_values(snap)
        if odo is not None and rec is not None:
            self._safe("odometry", rec.record_odometry, *odo, t, log_time_ns=t)
        battery = battery_values(snap)
        if battery is not None:
            v, i = battery.voltage_v, battery.discharge_current_a
            if not integrate_energy:
                self._last_power = None  # a pause: the time until the next integrated sample does not count
            elif self._last_power is not None:
                t0, p0 = self._last_power
                self.energy_wh += max(p0, 0.0) * max(now_monotonic - t0, 0.0) / 3600.0
            if integrate_energy:
                self._last_power = (now_monotonic, v * i)
            if with_battery and rec is not None:
                self._safe("battery", rec.record_battery, *battery, t, log_time_ns=t)

    def event(self, kind: str, message: str, now_monotonic: float, **values: object) -> None:
        """An event, live at once; before :meth:`open` it waits in memory (with its own time) for the bag."""
        if self.live is not None:
            self._safe("live event", self.live.event, kind, message, now_monotonic, values)
        if self.recorder is None:
            return
        if self._opened_at is None:
            self._pending.append((kind, message, now_monotonic, values))
            return
        self._bag_event(kind, message, now_monotonic, values)

    def _bag_event(self, kind: str, message: str, now_monotonic: float, values: dict[str, object]) -> None:
        if self.recorder is None:
            return
        t = self.recorder.stamp_from_monotonic(now_monotonic)
        self._safe("event", self.recorder.record_event, kind, message, values, stamp_ns=t, log_time_ns=t)
