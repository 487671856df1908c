"""``uav-oa fly``: the flight state machine around the pipeline and the supervisor.

connect -> wait until healthy and armable (progress every 5 s) -> check the PX4 parameters a flight
needs -> set the take-off altitude -> arm (retried every ``arm_retry_s`` until ``ready_timeout_s``)
-> take off to the avoidance altitude -> stream zero setpoints (> 0.5 s) -> start offboard ->
avoid -> on any stop: zero velocity, stop offboard (Hold), land, wait for disarm. ``finally``
makes the vehicle safe on every exception, and the supervisor thread can land it on its own.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flight.actions import VelocityCommand
from flight.authority import Authority
from flight.camera import CameraModel
from flight.commands import CommandConfig
from flight.metrics import energy_per_metre, path_length
from flight.phases import FlightPhases, IllegalPhaseChangeError, Phase
from flight.safety import Decision, SupervisorConfig, SupervisorInputs
from gcs_plugin.camera_info import CameraFit
from gcs_plugin.controllers import Controller, make_controller
from gcs_plugin.errors import LinkError, PilotTookOverError, PluginError
from gcs_plugin.flight_log import FlightLog
from gcs_plugin.frame_checks import check_frame
from gcs_plugin.link import LinkConfig, TelemetrySnapshot, VehicleLink
from gcs_plugin.live_publisher import LivePublisher
from gcs_plugin.live_server import LiveConfig
from gcs_plugin.network_files import check_options, depth_torch_option, exported_depth, require_torch
from gcs_plugin.pipeline import CommandGate, DecisionLoop, DecisionRecord, DepthFn, Perception
from gcs_plugin.status_line import FpsMeter, StatusFields
from gcs_plugin.supervision import SupervisorThread
from gcs_plugin.video import FrameSource
from models.onnx_runtime import DEFAULT_BACKEND, OnnxRuntimeError
from sim.sitl.px4 import COLLISION_TEXT

log = logging.getLogger(__name__)

PILOT_TOOK_OVER = "pilot took over"
"""``end_reason`` when the mode left OFFBOARD other than by the plugin's command (a contract)."""

REQUIRED_PARAMS: dict[str, tuple[str, Callable[[float], bool]]] = {
    "COM_RCL_EXCEPT": ("bit 2 (offboard) set, so offboard flies without RC", lambda v: int(v) & 4 != 0),
    "COM_OF_LOSS_T": ("<= 1.0 s, so a dead ground station is noticed fast", lambda v: 0 < v <= 1.0),
    "COM_OBL_RC_ACT": ("a hold or land action (5 Hold, 4 Land) on offboard loss", lambda v: int(v) in (4, 5)),
    "NAV_DLL_ACT": ("a data-link-loss action (not 0 = disabled)", lambda v: int(v) != 0),
}
"""PX4 parameters a real flight needs, what they should be, and the check."""


@dataclass(frozen=True)
class FlyConfig:
    """One flight."""

    link: LinkConfig = field(default_factory=LinkConfig)
    video_url: str = "jpeg+udp://0.0.0.0:5601"
    """Camera source: an .sdp (RTP/H.264, PX4's UDP 5600), udp:// MPEG-TS, rtsp://, a file, a V4L2
    device or the SITL's jpeg+udp://."""
    depth_source: str = "predicted"
    """``predicted`` (the depth network on the camera) or ``true`` (the SITL's true-depth stream)."""
    depth_url: str = "depth+udp://0.0.0.0:5602"
    """The true-depth stream (``depth_source = true``)."""
    policy: str = "darqn"
    checkpoint: Path | None = None
    """Controller weights (default: the shipped ones)."""
    int8: bool = False
    """Fly the network with its encoder's big layer in int8 (~1.2x faster control step, same actions on
    ~99 % of steps; :mod:`models.control.quantize`). Off by default: control is ~1 ms of a ~20 ms frame."""
    depth_checkpoint: Path | None = None
    """Depth-network weights (default: the shipped ones)."""
    backend: str = DEFAULT_BACKEND
    """Runtime of both networks: ``onnxruntime`` (depth ~1.5-3x, the controller's step ~2x torch at batch 1
    on 2 cores, the same float32 arithmetic) or ``torch``; ``int8`` keeps the controller in torch."""
    models: Path | None = None
    """Exported networks (a folder from ``uav-oa export onnx``) both networks fly from with ONNX Runtime alone;
    None: the shipped exports. ``checkpoint``, ``depth_checkpoint``, ``int8`` and ``backend = "torch"`` load
    ``.pt`` files with PyTorch instead (:mod:`gcs_plugin.network_files`)."""
    duration_s: float = 60.0
    """Avoidance time before landing."""
    camera: CameraModel = field(default_factory=CameraModel)
    camera_fit: CameraFit | None = None
    """A calibrated camera (``--camera-info``) whose frames are remapped to ``camera``; None: the frames are
    centre-cropped to it (a camera of the model's field of view)."""
    commands: CommandConfig = field(default_factory=CommandConfig)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    ready_timeout_s: float = 60.0
    """Longest wait for health/armable (a real PX4 SITL takes ~35 s) and arming."""
    arm_retry_s: float = 2.0
    """Arming is retried this often until ``ready_timeout_s``."""
    takeoff_timeout_s: float = 30.0
    land_timeout_s: float = 60.0
    """Longest wait for the disarm after a land command."""
    rtl_timeout_s: float = 300.0
    """Longest wait for the disarm after a geofence RTL: PX4 climbs to RTL_RETURN_ALT (60 m by default),
    flies home and descends, which takes minutes where a land takes seconds."""
    video_open_timeout_s: float = 10.0
    stop_file: Path | None = None
    """Operator stop: the flight lands when this file appears."""
    seed: int | None = None
    """Seed of the random policy."""
    bag: Path | None = None
    """Where the flight's ROS 2 bag (MCAP) is written, created once the vehicle is connected; None: no bag."""
    record: str = "full"
    """What the bag keeps of the images: a :data:`gcs_plugin.flight_log.RECORD_PROFILES` name."""
    live: LiveConfig | None = None
    """``--live``: a Foxglove WebSocket server showing the bag's topics as they happen; None: none."""


@dataclass
class FlightSummary:
    """What a flight did (``uav-oa demo --json`` prints it)."""

    steps: int = 0
    collisions: int = 0
    distance_m: float = 0.0
    energy_wh: float | None = None
    energy_wh_per_m: float | None = None
    latency_ms_mean: float | None = None
    latency_ms_p50: float | None = None
    latency_ms_p99: float | None = None
    duration_s: float = 0.0
    end_reason: str = ""
    landed: bool = False
    """The vehicle was seen disarmed at the end (False: the landing was never confirmed)."""
    transitions: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    bag: str | None = None
    """The bag folder, once it was created (the vehicle was connected)."""
    bag_mb: float | None = None
    """Megabytes the bag takes on disk."""
    bag_mb_per_min: float | None = None
    """... per minute of recording (connect to disarm)."""
    record: str | None = None
    """The recording profile (``--record``)."""

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class FlightHooks:
    """Test and UI hooks (all optional)."""

    on_status: Callable[[str], None] | None = None
    on_airborne: Callable[[FlightRun], None] | None = None
    """Called once avoidance has started (the failsafe tests freeze things from here)."""
    on_progress: Callable[[StatusFields], None] | None = None
    """The live status (state, perception fps, latency, action, battery), ~10 times a second while
    avoiding and at every state change, on the asyncio loop (``uav-oa fly``'s status line)."""
    on_decision: Callable[[DecisionRecord], None] | None = None
    """Every decision, on the decision thread: must return at once (``--view`` snapshots queue it)."""
    stop: threading.Event = field(default_factory=threading.Event)
    """Set to stop the flight (operator stop)."""


class FlightRun:
    """The moving parts of one flight, exposed for hooks and tests."""

    def __init__(self, link: VehicleLink, perception: Perception, decisions: DecisionLoop, gate: CommandGate,
                 supervisor: SupervisorThread) -> None:
        self.link = link
        self.perception = perception
        self.decisions = decisions
        self.gate = gate
        self.supervisor = supervisor


_GATE_STATES = {Decision.FLY: "avoiding", Decision.HOVER: "hover", Decision.LAND: "landing", Decision.RTL: "rtl"}


class _LiveFeed:
    """Builds :class:`StatusFields` for ``FlightHooks.on_progress``; a failing hook is logged once."""

    def __init__(self, hook: Callable[[StatusFields], None] | None) -> None:
        self.hook = hook
        self.t0 = time.monotonic()
        self.phases = FlightPhases(Phase.VIDEO, self.t0)
        self.link: VehicleLink | None = None
        self.run: FlightRun | None = None
        self._fps = FpsMeter(window_s=1.0)
        self._failed = False

    def go(self, phase: Phase) -> None:
        """The flight moves to ``phase`` (checked against :data:`flight.phases.NEXT`). A move the table refuses
        is a bug here, logged: bookkeeping never stands between the vehicle and its landing."""
        try:
            self.phases.go(phase, time.monotonic())
        except IllegalPhaseChangeError as err:
            log.error("%s", err)
        self.push()

    def end(self, *, pilot: bool, disarmed: bool) -> None:
        """The flight's way out from the phase it stopped in (:meth:`FlightPhases.end`)."""
        try:
            self.phases.end(pilot=pilot, disarmed=disarmed, now=time.monotonic())
        except IllegalPhaseChangeError as err:
            log.error("%s", err)
        self.push()

    def push(self) -> None:
        if self.hook is None:
            return
        try:
            self.hook(self._fields())
        except Exception as err:  # the status line must never stop the flight (nor its landing)
            if not self._failed:
                self._failed = True
                log.warning("live status failed: %s", err)

    def _fields(self) -> StatusFields:
        now = time.monotonic()
        state, fps, latency, action, steps, battery = self.phases.phase.value, None, None, None, 0, None
        if self.link is not None and self.link.snapshot.battery_remaining is not None:
            battery = 100.0 * self.link.snapshot.battery_remaining
        run = self.run
        if run is not None:
            fps = self._fps.update(run.perception.frames, now)
            last = run.decisions.last
            if last is not None:
                latency, action = last.latency_s * 1e3, last.decision.action.name
            steps = run.decisions.decisions
            if self.phases.phase is Phase.AVOIDING:
                state = _GATE_STATES.get(run.gate.decision, state)
        return StatusFields(state, now - self.t0, fps, latency, action, battery, steps)


def _fan_out(*listeners: Callable[[DecisionRecord], None] | None) -> Callable[[DecisionRecord], None] | None:
    """One decision listener calling each of ``listeners``; one failing does not starve the next."""
    active = [f for f in listeners if f is not None]
    if not active:
        return None

    def call(record: DecisionRecord) -> None:
        for f in active:
            try:
                f(record)
            except Exception as err:
                log.warning("decision listener failed: %s", err)

    return call


def _collision_text() -> str:
    return COLLISION_TEXT


def make_depth_fn(config: FlyConfig, threads: int | None = None) -> DepthFn | None:
    """The depth function for ``depth_source`` (None: the frames already are true depth): the exported network
    unless a ``.pt`` is asked for (:mod:`gcs_plugin.network_files`); ``threads``: its session's (default: the CPUs)."""
    if config.depth_source == "true":
        return None
    if config.depth_source != "predicted":
        raise PluginError(f"depth source must be 'predicted' or 'true', got {config.depth_source!r}")
    check_options(config.models, config.backend)
    option = depth_torch_option(config.depth_checkpoint, config.backend)
    if option is None:
        return exported_depth(config.models, config.camera, threads).predict
    require_torch(option)
    # deferred: the depth network loads torch, 1.4 s of start-up a true-depth flight never needs (measured 2026-12-20)
    try:
        from models.depth.estimator import DepthEstimator
    except ImportError as err:
        raise PluginError(f"predicted depth needs the depth network (models.depth): {err}") from err
    try:
        estimator = DepthEstimator.load(config.depth_checkpoint, camera=config.camera, threads=threads,
                                        backend=config.backend)
    except (OnnxRuntimeError, ValueError) as err:
        raise PluginError(f"depth network: {err}") from err
    fn: DepthFn = estimator.predict
    return fn


async def check_parameters(link: VehicleLink) -> list[str]:
    """Warnings for PX4 parameters that a real flight needs set differently (docs/px4.md lists them)."""
    warnings = []
    for name, (meaning, ok) in REQUIRED_PARAMS.items():
        try:
            value = await asyncio.wait_for(link.get_param(name), timeout=5.0)
        except Exception as err:
            warnings.append(f"could not read {name} ({err}); it should be {meaning}")
            continue
        if not ok(float(value)):
            warnings.append(f"{name} = {value}: it should be {meaning}")
    return warnings


async def _arm_with_retries(link: VehicleLink, config: FlyConfig, status: Callable[[str], None]) -> None:
    deadline = time.monotonic() + config.ready_timeout_s
    attempt = 0
    while True:
        attempt += 1
        try:
            await link.arm()
            return
        except LinkError as err:
            if time.monotonic() + config.arm_retry_s > deadline:
                raise LinkError(f"arming refused {attempt} times over {config.ready_timeout_s:g} s: {err}") from err
            status(f"arming refused ({err}); retry {attempt} in {config.arm_retry_s:g} s")
            await asyncio.sleep(config.arm_retry_s)


def _distance(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


async def run_flight(config: FlyConfig, hooks: FlightHooks | None = None) -> FlightSummary:
    """Fly once; every exit path leaves the vehicle landed (or landing) and the threads stopped."""
    hk = hooks or FlightHooks()
    summary = FlightSummary()
    live = LivePublisher(config.live) if config.live is not None else None
    flight_log = (FlightLog(config.bag, profile=config.record, live=live)
                  if config.bag is not None or live is not None else None)
    feed = _LiveFeed(hk.on_progress)

    def status(msg: str) -> None:
        log.info("fly: %s", msg)
        if flight_log is not None:
            flight_log.event("state", msg, time.monotonic())
        if hk.on_status is not None:
            hk.on_status(msg)
        feed.push()

    controller: Controller = make_controller(config.policy, config.checkpoint, config.seed, config.int8, config.backend,
                                             config.models)
    depth_fn = make_depth_fn(config)
    source_url = config.depth_url if config.depth_source == "true" else config.video_url
    source = FrameSource(source_url, open_timeout_s=config.video_open_timeout_s).start()
    collision_text = _collision_text()
    collisions = 0
    fault: list[str] = []
    t_start = time.monotonic()
    try:
        if live is not None:  # listens now: a port in use is an error before anything connects
            live.start()
        status(f"video: waiting for the first frame from {source_url}")
        try:
            first = await asyncio.to_thread(source.wait_next, None, config.video_open_timeout_s)
        except Exception as err:
            raise PluginError(f"no frame from {source_url} within {config.video_open_timeout_s:g} s: {err}") from err
        check_frame(first, config.camera, source_url, depth=depth_fn is None)
        if config.camera_fit is not None:
            config.camera_fit.check_frame(first.image, source_url)
        try:  # the whole perception path once, before anything flies (and the depth network warmed up)
            await asyncio.to_thread(Perception(source, config.camera, depth_fn, frame_map=config.camera_fit).process,
                                    first)
        except Exception as err:
            raise PluginError(f"video {source_url}: the first frame does not go through depth and observation: "
                              f"{err}") from err
        feed.go(Phase.CONNECTING)
        async with VehicleLink(config.link) as link:
            feed.link = link
            if flight_log is not None:  # the bag appears with a vehicle: a flight that never connected leaves none
                flight_log.open()
                if config.bag is not None:
                    summary.bag, summary.record = str(config.bag), config.record

            def on_text(text: str) -> None:
                nonlocal collisions
                if text == collision_text:
                    collisions += 1
                    fault.append("collision reported by the vehicle")
                    if flight_log is not None:
                        flight_log.event("collision", text, time.monotonic())

            link.text_listeners.append(on_text)
            if flight_log is not None:  # odometry and battery from connect to disarm, landing included
                link.telemetry_listeners.append(flight_log.on_telemetry)
            feed.go(Phase.WAITING)
            status(f"connected to autopilot sysid {link.sysid}; waiting until healthy and armable")
            await link.wait_until(lambda s: s.health_ok and s.armable, config.ready_timeout_s,
                                  "health and armable", progress=status)
            summary.warnings = await check_parameters(link)
            for w in summary.warnings:
                log.warning("PX4 parameter: %s", w)
            await link.set_takeoff_altitude(config.commands.altitude_m)
            if hk.stop.is_set():  # an operator stop before arming: nothing to land
                summary.end_reason = "operator stop before take-off"
                return summary
            summary.landed = await _fly_from_arming(link, config, hk, summary, feed, status, controller, depth_fn,
                                                    source, flight_log, fault)
    finally:
        if not feed.phases.phase.final:  # ended before arming (after it, _fly_from_arming ended the phases)
            feed.end(pilot=False, disarmed=True)
        source.close()
        if flight_log is not None:
            flight_log.event("stop", summary.end_reason or "error", time.monotonic())
            flight_log.close()
            _bag_cost(flight_log, summary)
        summary.collisions = collisions
        summary.duration_s = time.monotonic() - t_start
    return summary


def _bag_cost(flight_log: FlightLog, summary: FlightSummary) -> None:
    """What the closed bag cost on disk, into the summary (nothing for a bag never created)."""
    cost = flight_log.cost()
    if cost is not None:
        summary.bag_mb, summary.bag_mb_per_min = round(cost[0], 2), round(cost[1], 2)


async def _fly_from_arming(link: VehicleLink, config: FlyConfig, hk: FlightHooks, summary: FlightSummary,
                           feed: _LiveFeed, status: Callable[[str], None], controller: Controller,
                           depth_fn: DepthFn | None, source: FrameSource, flight_log: FlightLog | None,
                           fault: list[str]) -> bool:
    """Arm, take off, avoid, and end safe: every step from the arming command on is inside the one
    ``finally`` that lands the vehicle, or that leaves it alone once the pilot has it. Returns landed."""
    offboard_started = False
    perception: Perception | None = None
    decisions: DecisionLoop | None = None
    supervisor: SupervisorThread | None = None
    gate: CommandGate | None = None
    vehicle_told = threading.Event()  # the supervisor's land / RTL was accepted: leave it alone
    returning = threading.Event()  # ... and it was an RTL (a longer wait for the disarm)
    positions: list[tuple[float, float, float]] = []
    if flight_log is not None:
        link.ground_listeners.append(lambda z, n: flight_log.event(
            "state", f"take-off point at estimator z {z:.3f} m (median of {n} samples over the last "
            f"{link.config.ground_window_s:g} s on the ground); heights are above it", time.monotonic(),
            ground_z_m=z, samples=n))
        link.authority_listeners.append(lambda state, reason: flight_log.event(
            "state", reason, time.monotonic(), authority=state.value))
    try:
        feed.go(Phase.ARMING)
        await _arm_with_retries(link, config, status)
        feed.go(Phase.TAKING_OFF)
        status(f"armed; taking off (take-off point at estimator z {link.snapshot.ground_z_m})")
        await link.takeoff()
        target = config.commands.altitude_m
        taken_off = await link.wait_until(lambda s: s.altitude_m >= 0.9 * target or _takeoff_done(link, s),
                                          config.takeoff_timeout_s,
                                          f"take-off to {target:g} m above the take-off point", progress=status)
        if taken_off.altitude_m < 0.9 * target:  # PX4 judged its take-off by its own altitude (baro, AMSL)
            status(f"PX4 ended its take-off at {taken_off.altitude_m:.2f} m above the take-off point by local z "
                   f"(asked {target:g} m); the altitude hold climbs the rest in offboard")
        home = link.snapshot.position_ned
        gate = CommandGate(link.send_velocity, max_frame_age_s=config.supervisor.stale_frame_s)
        perception = Perception(source, config.camera, depth_fn, frame_map=config.camera_fit,
                                on_result=None if flight_log is None else flight_log.perceived).start()
        decisions = DecisionLoop(perception, controller, gate, lambda: link.snapshot.altitude_m, config.commands,
                                 on_decision=_fan_out(None if flight_log is None else flight_log.decision,
                                                      hk.on_decision))
        stop_event = hk.stop
        flight_start = time.monotonic()
        loop_decisions, loop_perception = decisions, perception

        def inputs(now: float) -> SupervisorInputs:
            link.poll_authority(now)  # ends mode grace periods even without new telemetry
            snap: TelemetrySnapshot = link.snapshot
            latest = loop_perception.latest
            telemetry_age = None if snap.position_time is None else now - snap.position_time
            vehicle_fault = fault[0] if fault else None
            if vehicle_fault is None and telemetry_age is not None and telemetry_age > 3.0:
                vehicle_fault = f"no telemetry for {telemetry_age:.1f} s"
            stop = stop_event.is_set() or (config.stop_file is not None and config.stop_file.exists())
            return SupervisorInputs(
                now=now,
                last_frame_time=None if latest is None else latest.frame.taken_time,
                last_command_time=loop_decisions.last_command_time,
                flight_start_time=flight_start,
                distance_from_home_m=_distance(snap.position_ned, home),
                battery_remaining=snap.battery_remaining,
                operator_stop=stop,
                vehicle_fault=vehicle_fault,
            )

        loop_gate = gate

        def on_latch(decision: Decision, reason: str) -> None:
            loop_gate.set_decision(decision)
            if link.pilot_has_it:  # the plugin's failsafes act only while it holds offboard
                return
            if decision is Decision.RTL:
                returning.set()
                link.return_to_launch_blocking()
            else:
                link.land_blocking()
            vehicle_told.set()

        def on_transition(tr: Any) -> None:
            summary.transitions.append(f"{tr.previous.value}->{tr.decision.value}: {tr.reason}")
            if flight_log is not None:
                flight_log.supervisor_state(tr.decision.value, tr.time)
                kind = "state" if tr.decision is Decision.FLY else "failsafe"
                flight_log.event(kind, f"{tr.previous.value} -> {tr.decision.value}: {tr.reason}", tr.time,
                                 decision=tr.decision.value)
                if tr.decision is not Decision.FLY and not link.pilot_has_it:  # the gate has just sent zero
                    flight_log.setpoint(VelocityCommand.zero(), tr.time)

        supervisor = SupervisorThread(inputs, gate.set_decision, on_latch, config.supervisor,
                                      on_transition=on_transition)
        run = FlightRun(link, perception, decisions, gate, supervisor)
        feed.run = run
        feed.go(Phase.OFFBOARD)
        link.send_velocity(VelocityCommand.zero())
        await asyncio.sleep(0.7)  # PX4 wants a setpoint stream before OFFBOARD
        await link.start_offboard()
        offboard_started = True
        authority = await _wait_for_mode(link)
        if authority is Authority.REFUSED:
            raise PluginError(f"PX4 did not switch to OFFBOARD: {link.authority.reason}")
        flight_start = time.monotonic()  # avoidance time counts once telemetry shows OFFBOARD
        if flight_log is not None:
            flight_log.measuring_energy = True  # Wh/m over the avoided path
        feed.go(Phase.AVOIDING)
        status(f"offboard; avoiding with {controller.name} for {config.duration_s:g} s")
        decisions.start()
        supervisor.start()
        if hk.on_airborne is not None:
            hk.on_airborne(run)
        while (time.monotonic() - flight_start < config.duration_s and not supervisor.latched.is_set()
               and not link.pilot_has_it):
            positions.append(link.snapshot.position_ned)
            if flight_log is not None:  # at each change (on_transition) and once a second
                flight_log.supervisor_state(supervisor.decision.value, time.monotonic())
            feed.push()
            await asyncio.sleep(0.1)
        summary.end_reason = supervisor.supervisor.reason if supervisor.latched.is_set() else "duration"
    except PilotTookOverError as err:
        log.warning("fly: %s", err)
    finally:
        for worker in (supervisor, decisions, perception):
            if worker is not None:
                worker.stop()
        pilot = link.pilot_has_it
        if gate is not None and not pilot:
            gate.set_decision(Decision.LAND)
        if flight_log is not None:
            flight_log.measuring_energy = False
            if not pilot:
                flight_log.setpoint(VelocityCommand.zero(), time.monotonic())  # _make_safe sends it now
        if pilot:
            summary.end_reason = PILOT_TOOK_OVER
            feed.go(Phase.PILOT)
            status(f"{PILOT_TOOK_OVER}: {link.authority.reason}; the plugin sends nothing more and records "
                   "until the disarm")
            landed = await _record_until_disarm(link, hk.stop, status)
        else:
            feed.go(Phase.MAKING_SAFE)
            status(f"ending flight ({summary.end_reason or 'error'}): hold, land, disarm")
            landed = await _make_safe(link, offboard_started, config, status,
                                      already_landing=vehicle_told.is_set(),
                                      returning=returning.is_set() and vehicle_told.is_set())
        feed.end(pilot=pilot, disarmed=not link.snapshot.armed)
        if decisions is not None:
            summary.steps = decisions.decisions
            lat = np.asarray(decisions.latencies) * 1e3
            if lat.size:
                summary.latency_ms_mean = float(lat.mean())
                summary.latency_ms_p50 = float(np.percentile(lat, 50))
                summary.latency_ms_p99 = float(np.percentile(lat, 99))
        summary.distance_m = path_length(np.asarray(positions)[:, :2]) if len(positions) > 1 else 0.0
        if flight_log is not None and flight_log.energy_wh > 0:
            summary.energy_wh = flight_log.energy_wh
            summary.energy_wh_per_m = energy_per_metre(flight_log.energy_wh, summary.distance_m)
    return landed


def _takeoff_done(link: VehicleLink, snap: TelemetrySnapshot) -> bool:
    """PX4 says the take-off is over: telemetry showed TAKEOFF (the authority holds the take-off) and now
    shows HOLD in the air. PX4 climbs to ``MIS_TAKEOFF_ALT`` by its own (barometric, AMSL) altitude, which
    on SIH differs from the local z by up to a metre."""
    cmd = link.authority.command
    return (cmd is not None and cmd.what == "takeoff" and link.authority.state is Authority.HELD
            and snap.flight_mode == "HOLD" and snap.landed_state == "IN_AIR")


async def _wait_for_mode(link: VehicleLink) -> Authority:
    """Until telemetry shows the commanded mode (HELD), the grace period ends (REFUSED), or the pilot acts."""
    while True:
        state = link.poll_authority()
        if state is not Authority.PENDING:
            return state
        await asyncio.sleep(0.05)


async def _record_until_disarm(link: VehicleLink, stop: threading.Event, status: Callable[[str], None]) -> bool:
    """The pilot has the vehicle: command nothing, keep the telemetry (and the bag) until the disarm, the
    vehicle being lost, or the operator's stop. Returns True when the disarm was seen."""
    try:
        await link.wait_until(lambda s: not s.armed or stop.is_set(), math.inf, "the pilot's landing and disarm",
                              progress=status, pilot_ok=True)
    except LinkError as err:
        log.error("%s", err)
    if link.snapshot.armed:
        status("stopped recording with the vehicle still armed: the pilot has it")
        return False
    status("disarmed by the pilot or PX4")
    return True

async def _make_safe(link: VehicleLink, offboard_started: bool, config: FlyConfig,
                     status: Callable[[str], None], already_landing: bool = False, returning: bool = False) -> bool:
    """Zero velocity, leave offboard, land, wait for disarm; each step tolerates the previous failing.

    ``already_landing``: the vehicle accepted the supervisor's land or RTL; it is not switched to Hold
    (offboard stop) and back, which would interrupt the descent and cancel an RTL. A vehicle whose
    telemetry is gone gets no commands that would only time out (PX4 lands on its own on data-link
    loss when ``NAV_DLL_ACT`` is set). Returns True when the disarm was seen.
    """
    try:
        link.send_velocity(VelocityCommand.zero())
    except LinkError as err:
        log.error("could not send zero velocity: %s", err)
    seen = link.snapshot.position_time
    if seen is not None and time.monotonic() - seen > link.config.lost_after_s:
        log.error("vehicle lost: no telemetry for %.1f s; it is not commanded any more, PX4's data-link-loss "
                  "failsafe (NAV_DLL_ACT) must bring it down", time.monotonic() - seen)
        return False
    if offboard_started and not already_landing:
        try:
            await asyncio.wait_for(link.stop_offboard(), timeout=5.0)
        except Exception as err:
            log.error("could not stop offboard: %s", err)
    snap = link.snapshot
    if snap.armed and not already_landing:
        try:  # also on the ground: the landed state telemetry lags a take-off, and PX4 disarms after a land
            await asyncio.wait_for(link.land(), timeout=5.0)
        except Exception as err:
            log.error("could not command land: %s", err)
    try:
        timeout, what = (config.rtl_timeout_s, "return to launch and disarm") if returning else (
            config.land_timeout_s, "landing and disarm")
        await link.wait_until(lambda s: not s.armed, timeout, what, progress=status)
        status("landed and disarmed")
        return True
    except LinkError as err:
        log.error("%s", err)
        return False


def install_signal_stop(stop: threading.Event) -> Callable[[], None]:
    """SIGINT/SIGTERM set ``stop`` (a safe landing follows); returns a function restoring the handlers."""
    previous: dict[int, Any] = {}

    def handler(signum: int, _frame: object) -> None:
        log.warning("signal %s: stopping the flight (land)", signum)
        stop.set()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)

    def restore() -> None:
        for sig, h in previous.items():
            signal.signal(sig, h)

    return restore


def stop_file_default() -> Path:
    """Where an operator can drop a file to stop the flight (``uav-oa fly --stop-file``)."""
    return Path(os.environ.get("TMPDIR", "/tmp")) / "uav-oa.stop"
