"""What a flight shows live: the plugin's values as our bag's messages, offered to the :class:`LiveServer`.

:class:`LivePublisher` has the same entry points as :class:`gcs_plugin.flight_log.FlightLog` (which calls
it): a perceived frame, a decision, a setpoint, telemetry, an event, the supervisor's state. Each returns
in microseconds on the flight's thread: it captures the values and hands the server a function that
builds the message later, on the server's thread, with the bag's own builders
(:class:`gcs_plugin.ros_messages.FlightMessages`, :mod:`gcs_plugin.flight_values`).

Images (camera JPEG, depth 32FC1 metres) go out at most ``image_hz`` each, from the perceived frames (not
the record profile: a light bag still streams its images live); camera and depth of one frame go out
together. Everything else goes out whole.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from flight.actions import VelocityCommand
from flight.height import RangeReading
from gcs_plugin import topics
from gcs_plugin.flight_values import battery_values, camera_jpeg, odometry_values
from gcs_plugin.link import TelemetrySnapshot
from gcs_plugin.live_policy import RateCap
from gcs_plugin.live_server import LiveConfig, LiveServer, LiveStats
from gcs_plugin.ros_messages import FlightMessages

if TYPE_CHECKING:  # types only: the live stream needs nothing of the pipeline (nor the networks behind it)
    from gcs_plugin.pipeline import DecisionRecord, Perceived


class LivePublisher:
    """The flight's live topics through one :class:`LiveServer` (started by :meth:`start`)."""

    def __init__(self, config: LiveConfig | None = None, server: LiveServer | None = None) -> None:
        self.server = server if server is not None else LiveServer(config)
        self.config = self.server.config
        self._messages = FlightMessages()  # used on the server's thread only
        self._images = RateCap(self.config.image_hz)
        self._mono_offset_ns = time.time_ns() - time.monotonic_ns()

    def start(self) -> LivePublisher:
        """Listen (:class:`gcs_plugin.live_server.LiveError` when the address cannot be used)."""
        self.server.start()
        return self

    def close(self) -> LiveStats:
        return self.server.close()

    @property
    def stats(self) -> LiveStats:
        return self.server.stats

    def stamp_from_monotonic(self, t_monotonic_s: float) -> int:
        """A ``time.monotonic()`` time on the bag's clock (ns of ``time.time_ns()``), as the recorder stamps."""
        return round(t_monotonic_s * 1e9) + self._mono_offset_ns

    # -- the flight's entry points (all return at once) --------------------------------------------
    def perceived(self, p: Perceived) -> None:
        """A perceived frame: its camera image and depth, if the image cap lets this frame through."""
        camera = p.frame.image.ndim == 3 and self.server.wants(topics.CAMERA)
        depth = self.server.wants(topics.DEPTH)
        if not (camera or depth) or not self._images.allow(p.done_time):
            return
        stamp = self.stamp_from_monotonic(p.frame.receive_time)
        msgs = self._messages
        if camera:
            frame = p.frame

            def camera_msg() -> Any:
                jpeg = camera_jpeg(frame)
                return None if jpeg is None else msgs.camera(jpeg, stamp)

            self.server.offer(topics.CAMERA, stamp, camera_msg)
        if depth:
            depth_m = p.depth_m
            self.server.offer(topics.DEPTH, stamp, lambda: msgs.depth(depth_m, stamp, "32FC1"))

    def decision(self, r: DecisionRecord) -> None:
        """A decision: the command (if the gate sent it), action, Q-values, attention and its latency."""
        now, frame_stamp = self.stamp_from_monotonic(r.time), self.stamp_from_monotonic(r.frame.receive_time)
        msgs, offer = self._messages, self.server.offer
        if r.sent:
            command = r.command
            offer(topics.CMD_VEL, now, lambda: msgs.command(command, frame_stamp))
        action = r.decision.action
        offer(topics.ACTION, now, lambda: msgs.action(action))
        if r.decision.q_values is not None:
            q = np.asarray(r.decision.q_values)
            offer(topics.Q_VALUES, now, lambda: msgs.float_array(topics.Q_VALUES, "action", q))
        if r.decision.attention is not None:
            attention = np.asarray(r.decision.attention)
            offer(topics.ATTENTION, now, lambda: msgs.float_array(topics.ATTENTION, "window", attention))
        latency_ms = r.latency_s * 1e3
        offer(topics.LATENCY, now, lambda: msgs.latency(latency_ms))

    def setpoint(self, command: VelocityCommand, now_monotonic: float) -> None:
        """A setpoint sent outside the decisions (the supervisor's zero on hover or land)."""
        t = self.stamp_from_monotonic(now_monotonic)
        self.server.offer(topics.CMD_VEL, t, lambda: self._messages.command(command, t))

    def telemetry(self, snap: TelemetrySnapshot, now_monotonic: float, with_battery: bool) -> None:
        """Odometry at every update; the battery when ``with_battery`` (the bag's period)."""
        t = self.stamp_from_monotonic(now_monotonic)
        msgs = self._messages
        odo = odometry_values(snap)
        if odo is not None:
            self.server.offer(topics.ODOMETRY, t, lambda: msgs.odometry(*odo, t))
        battery = battery_values(snap) if with_battery else None
        if battery is not None:
            self.server.offer(topics.BATTERY, t, lambda: msgs.battery(*battery, t))

    def rangefinder(self, reading: RangeReading) -> None:
        """A downward rangefinder reading, at its receive time."""
        t = self.stamp_from_monotonic(reading.time)
        self.server.offer(topics.RANGEFINDER, t, lambda: self._messages.rangefinder(
            reading.distance_m, reading.min_m, reading.max_m, t))

    def event(self, kind: str, message: str, now_monotonic: float, values: Mapping[str, object]) -> None:
        """An event (state change, failsafe, collision, warning, stop)."""
        t = self.stamp_from_monotonic(now_monotonic)
        kv = dict(values)
        self.server.offer(topics.EVENTS, t, lambda: self._messages.event(kind, message, kv, None, t))

    def supervisor_state(self, state: str, now_monotonic: float) -> None:
        """The supervisor's decision (``fly``, ``hover``, ``land``, ``rtl``)."""
        t = self.stamp_from_monotonic(now_monotonic)
        self.server.offer(topics.SUPERVISOR_STATE, t, lambda: self._messages.supervisor_state(state))
