"""Frame -> depth -> observation -> History -> controller -> command, on two clocks.

* :class:`Perception` runs at frame rate on its own thread: the newest camera frame (older ones are
  dropped by :class:`gcs_plugin.video.FrameSource`) becomes metric depth (the depth network, or the
  SITL's true-depth stream) and the 84x84 observation; it keeps only the newest result.
* :class:`DecisionLoop` runs at the controller's decision period (0.2 s, as trained) on its own
  thread: it pushes the newest observation into the History, asks the controller, maps the action
  to a :class:`flight.VelocityCommand` at the current altitude and hands it to the
  :class:`CommandGate`.
* :class:`CommandGate` is the only sender of setpoints: it passes a command only while the
  supervisor says FLY, and sends zero velocity the moment it says anything else.

Inference never runs on the asyncio loop, so a frozen loop cannot hold a decision back (and a
frozen decision thread cannot hold the supervisor back).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from flight.actions import Action, VelocityCommand
from flight.camera import CameraModel
from flight.commands import CommandConfig, action_to_command
from flight.observation import History, ObservationConfig, depth_to_observation
from flight.periodic import run_periodic
from flight.safety import Decision as SafetyDecision
from gcs_plugin.controllers import Controller, Decision
from gcs_plugin.frame_checks import to_camera_model
from gcs_plugin.video import Frame, FrameSource
from gcs_plugin.worker import Worker

log = logging.getLogger(__name__)

DepthFn = Callable[[npt.NDArray[np.uint8]], npt.NDArray[np.float32]]
"""RGB uint8 (H, W, 3) at the camera model's size -> metric depth (H, W) float32."""
FrameMap = Callable[[npt.NDArray[np.uint8]], npt.NDArray[np.uint8]]
"""A camera's RGB uint8 frame -> the same view at the camera model's size and field of view."""


@dataclass(frozen=True)
class Perceived:
    """The newest perception result."""

    observation: npt.NDArray[np.float32]
    depth_m: npt.NDArray[np.float32]
    frame: Frame
    done_time: float
    """``time.monotonic()`` when depth and observation were ready."""


def true_depth_from_frame(frame: Frame) -> npt.NDArray[np.float32]:
    """A ``depth+udp://`` frame (uint16 mm, 0 = invalid) as metres (inf where invalid)."""
    mm = frame.image.astype(np.float32)
    return np.where(mm > 0, mm / 1000.0, np.inf).astype(np.float32)


class Perception(Worker):
    """Frames -> depth -> observation at frame rate, newest result wins (a thread)."""

    thread_name = "perception"

    def __init__(
        self,
        source: FrameSource,
        camera: CameraModel,
        depth_fn: DepthFn | None,
        observation: ObservationConfig | None = None,
        on_result: Callable[[Perceived], None] | None = None,
        frame_map: FrameMap | None = None,
    ) -> None:
        """``depth_fn`` None: frames already are true depth (``depth+udp://``); ``on_result`` sees every
        perceived frame on this thread (the recorder); ``frame_map`` brings a colour frame to the camera
        model (a calibrated camera's remap, :mod:`gcs_plugin.camera_info`) instead of the centre crop."""
        self.source = source
        self.camera = camera
        self.depth_fn = depth_fn
        self.frame_map = frame_map
        self.observation_config = observation or ObservationConfig()
        self._lock = threading.Lock()
        self._latest: Perceived | None = None
        super().__init__()
        self.frames = 0
        self.errors = 0
        self.frozen = threading.Event()
        """Test hook: while set, perception stalls (as a hung depth network would)."""
        self.on_result = on_result

    @property
    def latest(self) -> Perceived | None:
        with self._lock:
            return self._latest

    def process(self, frame: Frame) -> Perceived:
        """One frame through depth and observation (also used by replay and the benchmark)."""
        image = self.frame_map(frame.image) if self.frame_map is not None else to_camera_model(frame.image, self.camera)
        depth = true_depth_from_frame(frame) if self.depth_fn is None else self.depth_fn(image)
        if self.depth_fn is None and depth.shape != (self.camera.height, self.camera.width):
            depth = to_camera_model(depth, self.camera)
        obs = depth_to_observation(depth, self.observation_config)
        return Perceived(obs, depth, frame, time.monotonic())

    def feed(self, frame: Frame) -> Perceived:
        """Process ``frame`` on the caller's thread and publish it as :attr:`latest` (benchmarks, no reader)."""
        result = self.process(frame)
        self._publish(result)
        return result

    def _publish(self, result: Perceived) -> None:
        with self._lock:
            self._latest = result
        self.frames += 1

    def _loop(self) -> None:
        previous: Frame | None = None
        while not self._stop.is_set():
            while self.frozen.is_set() and not self._stop.is_set():
                time.sleep(0.01)
            try:
                frame = self.source.wait_next(previous, timeout_s=0.2)
            except Exception:  # no frame yet / stream dropped: the supervisor sees the age
                continue
            previous = frame
            try:
                result = self.process(frame)
            except Exception as err:  # a corrupt frame: skip it, never stop
                self.errors += 1
                if self.errors in (1, 10, 100, 1000):
                    log.warning("perception: frame %s skipped: %s", frame.seq, err)
                continue
            self._publish(result)
            if self.on_result is not None:
                try:
                    self.on_result(result)
                except Exception as err:  # the recorder must never stop perception
                    log.warning("perception listener failed: %s", err)


class CommandGate:
    """The one place setpoints leave the plugin; obeys the supervisor's decision."""

    def __init__(self, send: Callable[[VelocityCommand], None], max_frame_age_s: float | None = None) -> None:
        """``max_frame_age_s``: a controller command from a frame taken longer ago than this is not sent
        (the supervisor's stale-frame limit), whatever the supervisor last said: a buffered frame that
        arrives late must never fly."""
        self._send = send
        self.max_frame_age_s = max_frame_age_s
        self.stale_refused = 0
        self._lock = threading.Lock()
        self.decision = SafetyDecision.HOVER
        self.sent: list[tuple[float, VelocityCommand, str]] = []
        """(monotonic time, command, why) of every setpoint sent, for the recorder and the tests."""
        self.errors = 0

    def _emit(self, cmd: VelocityCommand, why: str) -> None:
        try:
            self._send(cmd)
        except Exception as err:
            self.errors += 1
            log.error("command gate: could not send %s: %s", cmd, err)
            return
        self.sent.append((time.monotonic(), cmd, why))

    def submit(self, cmd: VelocityCommand, frame_time: float | None = None) -> bool:
        """The controller's command: sent now if the supervisor says FLY and the frame it came from (taken
        at ``frame_time``, monotonic) is fresh; True when sent."""
        with self._lock:
            if self.decision is not SafetyDecision.FLY:
                return False
            if (self.max_frame_age_s is not None and frame_time is not None
                    and time.monotonic() - frame_time > self.max_frame_age_s):
                self.stale_refused += 1
                return False
            self._emit(cmd, "controller")
            return True

    def set_decision(self, decision: SafetyDecision) -> None:
        """A supervisor decision: anything but FLY sends zero velocity at once."""
        with self._lock:
            changed = decision is not self.decision
            self.decision = decision
            if changed and decision is not SafetyDecision.FLY:
                self._emit(VelocityCommand.zero(), decision.value)


@dataclass
class DecisionRecord:
    """One decision, for the recorder and the live status."""

    time: float
    frame: Frame
    perceived: Perceived
    decision: Decision
    command: VelocityCommand
    sent: bool
    latency_s: float
    """Frame receive -> command handed to the gate."""


class DecisionLoop(Worker):
    """Advance the History and decide every ``commands.decision_period_s`` (a thread)."""

    thread_name = "decisions"

    def __init__(
        self,
        perception: Perception,
        controller: Controller,
        gate: CommandGate,
        altitude_fn: Callable[[], float],
        commands: CommandConfig | None = None,
        history_length: int = 10,
        on_decision: Callable[[DecisionRecord], None] | None = None,
    ) -> None:
        self.perception = perception
        self.controller = controller
        self.gate = gate
        self.altitude_fn = altitude_fn
        self.commands = commands or CommandConfig()
        size = perception.observation_config.size
        self.history = History(history_length, (size, size))
        self.on_decision = on_decision
        super().__init__()
        self.last_command_time: float | None = None
        self.decisions = 0
        self.latencies: list[float] = []
        self.last: DecisionRecord | None = None
        self.frozen = threading.Event()
        """Test hook: while set, decisions stall (as a hung network would)."""

    def start(self) -> DecisionLoop:
        self.controller.reset()
        self.history.reset()
        return super().start()

    def step(self) -> DecisionRecord | None:
        """One decision from the newest perception (None when there is none yet)."""
        perceived = self.perception.latest
        if perceived is None:
            return None
        self.history.push(perceived.observation)
        decision = self.controller.decide(self.history.frames, self.history.mask)
        command = action_to_command(Action(decision.action), self.altitude_fn(), self.commands)
        sent = self.gate.submit(command, perceived.frame.taken_time)
        now = time.monotonic()
        self.last_command_time = now
        record = DecisionRecord(now, perceived.frame, perceived, decision, command, sent,
                                now - perceived.frame.receive_time)
        self.latencies.append(record.latency_s)
        self.decisions += 1
        self.last = record
        if self.on_decision is not None:
            try:
                self.on_decision(record)
            except Exception as err:  # the recorder must never stop the controller
                log.warning("decision listener failed: %s", err)
        return record

    def _loop(self) -> None:
        run_periodic(self.step, self.commands.decision_period_s, self._stop,
                     on_error=lambda err: log.error("decision failed: %s", err), paused=self.frozen)
