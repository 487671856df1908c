"""``uav-oa fly``: the flight state machine around the pipeline and the supervisor.

connect -> wait until healthy and armable (progress every 5 s) -> check the PX4 parameters a flight
needs -> set the take-off altitude -> arm (retried every ``arm_retry_s`` until ``ready_timeout_s``)
-> take off to the avoidance altitude -> stream zero setpoints (> 0.5 s) -> start offboard -> climb the
rest where PX4 ended its take-off short (judged by the rangefinder, :mod:`flight.height`) -> avoid -> on any
stop: zero velocity, stop offboard (Hold), land, wait for disarm. ``finally`` makes the vehicle safe on every
exception, and the supervisor thread can land it on its own.

The steps live apart: :mod:`gcs_plugin.launch_steps` (parameters, arming, take-off, mode waits),
:mod:`gcs_plugin.flight_end` (the landing or the pilot's), :mod:`gcs_plugin.flight_listeners` (phases, status,
decision listeners) and :mod:`gcs_plugin.operator_stop` (signals, the stop file).
"""

from __future__ import annotations

import asyncio
import logging
import math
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
from flight.metrics import energy_per_metre, flown_distance
from flight.phases import Phase
from flight.safety import Decision, SupervisorConfig, SupervisorInputs
from gcs_plugin.camera_info import CameraFit
from gcs_plugin.controllers import Controller, make_controller
from gcs_plugin.errors import PilotTookOverError, PluginError
from gcs_plugin.flight_end import make_safe, record_until_disarm
from gcs_plugin.flight_listeners import LiveFeed, fan_out
from gcs_plugin.flight_log import FlightLog
from gcs_plugin.frame_checks import check_frame
from gcs_plugin.height_watch import HeightWatch
from gcs_plugin.launch_steps import (
    arm_with_retries,
    check_parameters,
    climb_in_offboard,
    reached_altitude,
    takeoff_done,
    wait_for_mode,
)
from gcs_plugin.link import LinkConfig, TelemetrySnapshot, VehicleLink
from gcs_plugin.live_publisher import LivePublisher
from gcs_plugin.live_server import LiveConfig
from gcs_plugin.network_files import check_options, depth_torch_option, exported_depth, require_torch
from gcs_plugin.pipeline import CommandGate, DecisionLoop, DecisionRecord, DepthFn, Perception
from gcs_plugin.status_line import StatusFields
from gcs_plugin.supervision import SupervisorThread
from gcs_plugin.video import FrameSource
from models.onnx_runtime import DEFAULT_BACKEND, OnnxRuntimeError
from sim.sitl.px4 import COLLISION_TEXT

log = logging.getLogger(__name__)

PILOT_TOOK_OVER = "pilot took over"
"""``end_reason`` when the mode left OFFBOARD other than by the plugin's command (a contract)."""
POSITION_JUMP_M_S = 10.0
"""The plugin commands at most 1 m/s forward; a step of the reported position faster than this is a jump (a SITL
respawn, an EKF reset), left out of the flown distance."""


def path_sample(snap: TelemetrySnapshot) -> tuple[float, tuple[float, float, float]]:
    """One sample of the flown path: the newest position and *its* reception time, not the time it was read. Why:
    when the telemetry stalls (a loaded ground station), positions arrive late and then at once; stamped when
    read, a second of flight would fall between two reads 0.1 s apart and be left out as a jump (faster than
    :data:`POSITION_JUMP_M_S`), shortening the distance and raising the Wh/m."""
    return (snap.position_time if snap.position_time is not None else time.monotonic()), snap.position_ned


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
    height_sources: dict[str, int] = field(default_factory=dict)
    """Decisions whose altitude hold followed each height source (``rangefinder``, ``estimator``)."""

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


def _distance(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


async def run_flight(config: FlyConfig, hooks: FlightHooks | None = None) -> FlightSummary:
    """Fly once; every exit path leaves the vehicle landed (or landing) and the threads stopped."""
    hk = hooks or FlightHooks()
    summary = FlightSummary()
    live = LivePublisher(config.live) if config.live is not None else None
    flight_log = (FlightLog(config.bag, profile=config.record, live=live)
                  if config.bag is not None or live is not None else None)
    feed = LiveFeed(hk.on_progress)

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
                           feed: LiveFeed, status: Callable[[str], None], controller: Controller,
                           depth_fn: DepthFn | None, source: FrameSource, flight_log: FlightLog | None,
                           fault: list[str]) -> bool:
    """Arm, take off, avoid, and end safe: every step from the arming command on is inside the one
    ``finally`` that lands the vehicle, or that leaves it alone once the pilot has it. Returns landed."""
    offboard_started = False
    perception: Perception | None = None
    decisions: DecisionLoop | None = None
    supervisor: SupervisorThread | None = None
    gate: CommandGate | None = None
    heights: HeightWatch | None = None
    vehicle_told = threading.Event()  # the supervisor's land / RTL was accepted: leave it alone
    returning = threading.Event()  # ... and it was an RTL (a longer wait for the disarm)
    positions: list[tuple[float, float, float]] = []
    times: list[float] = []
    if flight_log is not None:
        link.ground_listeners.append(lambda z, n: flight_log.event(
            "state", f"take-off point at estimator z {z:.3f} m (median of {n} samples over the last "
            f"{link.config.ground_window_s:g} s on the ground); heights are above it", time.monotonic(),
            ground_z_m=z, samples=n))
        link.authority_listeners.append(lambda state, reason: flight_log.event(
            "state", reason, time.monotonic(), authority=state.value))
    try:
        feed.go(Phase.ARMING)
        await arm_with_retries(link, config.ready_timeout_s, config.arm_retry_s, status)
        feed.go(Phase.TAKING_OFF)
        status(f"armed; taking off (take-off point at estimator z {link.snapshot.ground_z_m})")
        await link.takeoff()
        target = config.commands.altitude_m
        taken_off = await link.wait_until(lambda s: reached_altitude(s, target) or takeoff_done(link, s),
                                          config.takeoff_timeout_s,
                                          f"take-off to {target:g} m above the take-off point", progress=status)
        if not reached_altitude(taken_off, target):  # PX4 judged its take-off by its own altitude (baro, AMSL)
            status(f"PX4 ended its take-off at {taken_off.hold_height().height_m:.2f} m above the take-off point "
                   f"(asked {target:g} m); the plugin climbs the rest in offboard before avoiding")
        home = link.snapshot.position_ned
        gate = CommandGate(link.send_velocity, max_frame_age_s=config.supervisor.stale_frame_s)
        perception = Perception(source, config.camera, depth_fn, frame_map=config.camera_fit,
                                on_result=None if flight_log is None else flight_log.perceived).start()
        heights = HeightWatch(lambda now: link.snapshot.hold_height(now),
                              None if flight_log is None else lambda text, now: flight_log.event("state", text, now))
        decisions = DecisionLoop(perception, controller, gate, heights, config.commands,
                                 on_decision=fan_out(None if flight_log is None else flight_log.decision,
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
        authority = await wait_for_mode(link)
        if authority is Authority.REFUSED:
            raise PluginError(f"PX4 did not switch to OFFBOARD: {link.authority.reason}")
        await climb_in_offboard(link, config.commands, config.takeoff_timeout_s, hk.stop, status)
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
            t_position, position = path_sample(link.snapshot)
            positions.append(position)
            times.append(t_position)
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
                flight_log.setpoint(VelocityCommand.zero(), time.monotonic())  # make_safe sends it now
        if pilot:
            summary.end_reason = PILOT_TOOK_OVER
            feed.go(Phase.PILOT)
            status(f"{PILOT_TOOK_OVER}: {link.authority.reason}; the plugin sends nothing more and records "
                   "until the disarm")
            landed = await record_until_disarm(link, hk.stop, status)
        else:
            feed.go(Phase.MAKING_SAFE)
            status(f"ending flight ({summary.end_reason or 'error'}): hold, land, disarm")
            landed = await make_safe(link, offboard_started, status, land_timeout_s=config.land_timeout_s,
                                     rtl_timeout_s=config.rtl_timeout_s, already_landing=vehicle_told.is_set(),
                                     returning=returning.is_set() and vehicle_told.is_set())
        feed.end(pilot=pilot, disarmed=not link.snapshot.armed)
        if heights is not None:
            summary.height_sources = dict(heights.sources)
            summary.warnings.extend(heights.summary_warnings())
        if decisions is not None:
            summary.steps = decisions.decisions
            lat = np.asarray(decisions.latencies) * 1e3
            if lat.size:
                summary.latency_ms_mean = float(lat.mean())
                summary.latency_ms_p50 = float(np.percentile(lat, 50))
                summary.latency_ms_p99 = float(np.percentile(lat, 99))
        summary.distance_m = flown_distance(times, positions, POSITION_JUMP_M_S)
        if flight_log is not None and flight_log.energy_wh > 0:
            summary.energy_wh = flight_log.energy_wh
            summary.energy_wh_per_m = energy_per_metre(flight_log.energy_wh, summary.distance_m)
    return landed
