"""The SITL vehicle: the simulated world seen through MAVLink 2 exactly like a PX4 SITL drone.

:class:`SitlVehicle` owns a :class:`sim.simworld.SimulatedWorld` (scene, people, the JSBSim quadrotor,
the camera), a :class:`sim.battery.Battery`, the PX4-like :class:`sim.sitl.px4.Commander` and two UDP
links, and runs them all in one thread of its own.  What happens on the wire has modules of its own:

* :mod:`sim.sitl.links` -- the two UDP links, their ports and peers;
* :mod:`sim.sitl.telemetry` -- the streams it sends, their rates, frames and heights;
* :mod:`sim.sitl.inbound` -- how it answers commands, setpoints, mode changes and parameters
  (the parameter table: :mod:`sim.sitl.params`).

Physics
=======
The world steps at ``physics_rate_hz`` (50 Hz) of simulated time, paced by
:class:`sim.sitl.clock.SimClock` (``speedup``).  Every step the commander turns the current mode into a
:class:`flight.actions.VelocityCommand` (offboard: the client's setpoint) and
``SimulatedWorld.advance(command, dt, rng)`` flies it: the same controller path as the gym
environment.  A collision (``distance_to_obstacle(position) <= DRONE_RADIUS_M`` while airborne) is
announced once with :data:`sim.sitl.px4.COLLISION_TEXT` and the motors stop (see :mod:`sim.sitl.px4`).
With ``SitlConfig.on_collision = "respawn"`` an armed vehicle is put back instead, so a long flight outlives
its crashes: at rest, at its height, at the start pose (else a clear pose drawn from the spawn region),
still armed, in its mode, with its battery; announced as :func:`sim.sitl.px4.respawn_text` and counted
(:attr:`SitlVehicle.respawns`).
Which timers speed up and which of MAVSDK's stay wall-clock: :mod:`sim.sitl.clock`.

Each pass of the vehicle thread reads what the links received (answered at once, in order), steps the
physics up to the clock, then sends the streams that are due.

Camera hook
===========
:meth:`SitlVehicle.latest_camera_pose` and :meth:`SitlVehicle.render_camera` are thread-safe: a
streamer renders frames from the current state (scene, people and pose snapshotted per physics step)
from its own thread.  :meth:`SitlVehicle.add_listener` registers a callback run after every physics
step with the new :class:`VehicleSnapshot` (keep it short: it runs on the vehicle thread).
"""

from __future__ import annotations

import logging
import math
import selectors
import threading
import time
from collections.abc import Callable
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from flight.commands import CommandConfig
from flight.reward import DRONE_RADIUS_M
from sim.battery import Battery
from sim.dynamics import VehicleState
from sim.raycast import render_rgbd
from sim.scene import Region, World
from sim.simworld import SimulatedWorld
from sim.sitl.clock import SimClock
from sim.sitl.config import SitlConfig
from sim.sitl.estimator import EstimatorOffset, flown_command
from sim.sitl.inbound import Inbound
from sim.sitl.links import Link
from sim.sitl.params import ParamStore
from sim.sitl.px4 import (
    COLLISION_TEXT,
    Commander,
    Event,
    FlightMode,
    Observation,
    Severity,
)
from sim.sitl.snapshot import VehicleSnapshot
from sim.sitl.streams import API_LINK_RATES_HZ, GCS_LINK_RATES_HZ, MAX_STREAM_RATE_HZ, STREAM_IDS
from sim.sitl.telemetry import Telemetry
from sim.worlds.catalog import resolve_world

__all__ = [
    "API_LINK_RATES_HZ",
    "COLLISION_TEXT",
    "GCS_LINK_RATES_HZ",
    "MAX_STREAM_RATE_HZ",
    "SitlConfig",
    "SitlVehicle",
    "VehicleSnapshot",
]

log = logging.getLogger(__name__)

RESPAWN_MIN_HEIGHT_M = 0.3
"""A respawn puts the vehicle at least this high (CG above the floor): a crash low down still respawns airborne."""
RESPAWN_DRAWS = 200
"""Poses drawn from the spawn region when the start pose is not clear (a person standing on it)."""
START_CHECK_HEIGHT_M = CommandConfig.altitude_m
"""A drawn start pose needs its clearance at the height the vehicle will fly at: the avoidance altitude."""


class SitlVehicle:
    """A PX4-like MAVLink vehicle flying the simulated world (see the module docstring).

    ``SitlVehicle(config)`` builds nothing yet; :meth:`start` loads the world and JSBSim, binds the
    links and starts the vehicle thread; :meth:`stop` ends it and closes everything (idempotent).
    Use it as a context manager (``with SitlVehicle(cfg) as v:`` starts and stops it).
    """

    def __init__(self, config: SitlConfig | None = None) -> None:
        self.config = config if config is not None else SitlConfig()
        self._lock = threading.RLock()
        self._stop_event = threading.Event()
        self._thread: threading.Thread | None = None
        self._links: list[Link] = []
        self._world: SimulatedWorld | None = None
        self._snapshot: VehicleSnapshot | None = None
        self._events: list[Event] = []
        self._listeners: list[Callable[[VehicleSnapshot], None]] = []
        self.message_listeners: list[Callable[[float, Any], None]] = []
        """Called with (``time.monotonic()``, message) for every valid MAVLink message received, on the
        physics thread: what reached the vehicle on the wire (the tests check who sent what when)."""
        self._params = ParamStore()
        for name, value in self.config.params:
            self._params.set(name, value)
        self._commander = Commander(self._params, self.config.commander)
        self._battery = Battery(self.config.battery)
        self._estimator = EstimatorOffset(self.config.estimator, self.config.seed)
        self._clock = SimClock(self.config.speedup)
        self._dt = 1.0 / self.config.physics_rate_hz
        self._sim_t = 0.0
        self._rng = np.random.default_rng(self.config.seed)
        self._start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._spawn: Region | None = None
        self._error: BaseException | None = None
        self.stats: dict[str, int] = {
            "rx_datagrams": 0,
            "rx_messages": 0,
            "rx_bad": 0,
            "rx_partial": 0,
            "rx_parser_errors": 0,
            "handler_errors": 0,
            "commands": 0,
            "setpoints": 0,
            "setpoints_rejected": 0,
            "ticks": 0,
            "tick_errors": 0,
            "tx_packets": 0,
            "tx_errors": 0,
        }
        """Counters (read them for diagnostics; updated by the vehicle thread)."""
        self._telemetry = Telemetry(self.config, self._commander, self._estimator, self._battery, self.stats)
        self._inbound = Inbound(
            self.config, self._commander, self._params, self.stats, self._after_change, self._announce, self._send_one
        )

    # ---- lifecycle ------------------------------------------------------------------------
    def __enter__(self) -> SitlVehicle:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()

    def start(self) -> SitlVehicle:
        """Load the world, place the drone on the floor at the start pose, bind the links, run."""
        if self._thread is not None or self._world is not None:
            raise RuntimeError("a SitlVehicle starts once; make a new one to run again")
        cfg = self.config
        world = resolve_world(cfg.world)
        self._spawn = world.spawn
        self._world = SimulatedWorld(world, cfg.camera, cfg.dynamics)
        try:
            self._world.reset_people(self._rng)
            self._start_pose = cfg.start_pose if cfg.start_pose is not None else self._draw_start(world)
            self._place_at_start()
            api_rates = {STREAM_IDS[n]: hz for n, hz in cfg.api_rates_hz}
            self._links.append(
                Link(
                    "api",
                    (cfg.bind_host, cfg.api_local_port),
                    (cfg.remote_host, cfg.api_port),
                    api_rates,
                    cfg.system_id,
                )
            )
            if cfg.gcs_port is not None:
                gcs_rates = {STREAM_IDS[n]: hz for n, hz in cfg.gcs_rates_hz}
                self._links.append(
                    Link(
                        "gcs",
                        (cfg.bind_host, cfg.gcs_local_port),
                        (cfg.remote_host, cfg.gcs_port),
                        gcs_rates,
                        cfg.system_id,
                    )
                )
        except BaseException:
            self._close_all()
            raise
        self._stop_event.clear()
        self._clock.start()
        self._thread = threading.Thread(target=self._run, name="sitl-vehicle", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the vehicle thread and close the sockets and JSBSim (idempotent)."""
        self._stop_event.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=10.0)
        self._close_all()

    def _close_all(self) -> None:
        for link in self._links:
            link.close()
        self._links = []
        if self._world is not None:
            self._world.close()

    @property
    def running(self) -> bool:
        """True while the vehicle thread runs."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def error(self) -> BaseException | None:
        """The exception that ended the vehicle thread, if one did."""
        return self._error

    def _draw_start(self, world: World) -> tuple[float, float, float]:
        assert self._world is not None
        region = world.spawn
        z = START_CHECK_HEIGHT_M
        for _ in range(2000):
            x = float(self._rng.uniform(*region.x))
            y = float(self._rng.uniform(*region.y))
            if self._world.distance_to_obstacle((x, y, z)) >= self.config.spawn_clearance_m:
                return x, y, float(self._rng.uniform(*region.yaw))
        return (sum(region.x) / 2.0, sum(region.y) / 2.0, 0.0)

    def _place_at_start(self) -> None:
        assert self._world is not None
        x, y, yaw = self._start_pose
        self._world.place_drone((x, y, yaw), 0.0, airborne=False)
        state = self._world.state
        self._commander.reset(self._sim_t, self._observation(state))
        self._estimator.reset(self._sim_t)
        self._update_snapshot(state)

    # ---- read-outs (thread-safe) ----------------------------------------------------------
    @property
    def snapshot(self) -> VehicleSnapshot:
        """The latest :class:`VehicleSnapshot`."""
        snap = self._snapshot
        if snap is None:
            raise RuntimeError("SitlVehicle not started")
        return snap

    @property
    def state(self) -> VehicleState:
        """The JSBSim state after the latest physics step."""
        return self.snapshot.state

    @property
    def mode(self) -> FlightMode:
        return self.snapshot.mode

    @property
    def armed(self) -> bool:
        return self.snapshot.armed

    @property
    def crashed(self) -> bool:
        return self.snapshot.crashed

    @property
    def collisions(self) -> int:
        """Collisions since start (each announced once with :data:`COLLISION_TEXT`)."""
        return self.snapshot.collisions

    @property
    def respawns(self) -> int:
        """Collisions since start that the vehicle was respawned after (each announced with ``respawn_text``)."""
        return self.snapshot.respawns

    @property
    def sim_time(self) -> float:
        """Simulated seconds since start (of the latest physics step)."""
        return self.snapshot.time_s

    @property
    def events(self) -> list[Event]:
        """Every STATUSTEXT sent so far, oldest first (a copy)."""
        with self._lock:
            return list(self._events)

    def event_texts(self) -> list[str]:
        return [e.text for e in self.events]

    @property
    def params(self) -> dict[str, float]:
        """Current parameter values (a copy)."""
        with self._lock:
            return self._params.as_dict()

    @property
    def local_ports(self) -> dict[str, int]:
        """Bound local port of each link (``api``, ``gcs``): where a client may send."""
        return {link.name: link.local_port for link in self._links}

    def stream_rates(self) -> dict[str, dict[str, float]]:
        """Current stream rates (Hz, wall time) per link: ``{"api": {"ATTITUDE": 50.0, ...}, ...}``."""
        names = {mid: name for name, mid in STREAM_IDS.items()}
        with self._lock:
            return {
                link.name: {names[mid]: 1.0 / iv for mid, iv in sorted(link.intervals.items()) if mid in names}
                for link in self._links
            }

    @property
    def start_pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) ENU where the vehicle started (and returns to on reboot)."""
        return self._start_pose

    @property
    def simulated_world(self) -> SimulatedWorld:
        """The world (read-only use from other threads: its static scene, camera and grid)."""
        if self._world is None:
            raise RuntimeError("SitlVehicle not started")
        return self._world

    @property
    def clock(self) -> SimClock:
        return self._clock

    # ---- camera hook ---------------------------------------------------------------------
    def latest_camera_pose(self) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], float]:
        """Camera origin (3,), camera-to-world rotation (3, 3) and the simulated time of the pose."""
        snap = self.snapshot
        s = snap.state
        origin, rot = self.simulated_world.camera.pose_in_world(s.position, s.roll, s.pitch, s.yaw)
        return origin, rot, snap.time_s

    def render_camera(self, width: int, height: int) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32], float]:
        """RGB (H, W, 3) uint8, planar depth (H, W) float32 (m) and the simulated time, rendered from
        the latest physics step.  Thread-safe; it does not block the vehicle thread (except for the
        GIL while the kernel runs)."""
        world = self.simulated_world
        snap = self.snapshot
        s = snap.state
        origin, rot = world.camera.pose_in_world(s.position, s.roll, s.pitch, s.yaw)
        rgb, depth = render_rgbd(
            world.grid,
            snap.people,
            world.planes,
            world.light,
            origin,
            rot,
            world.rays(width, height),
            world.camera.max_depth_m,
        )
        return rgb, depth, snap.time_s

    def add_listener(self, callback: Callable[[VehicleSnapshot], None]) -> None:
        """Call ``callback(snapshot)`` after every physics step (on the vehicle thread)."""
        with self._lock:
            self._listeners.append(callback)

    def remove_listener(self, callback: Callable[[VehicleSnapshot], None]) -> None:
        with self._lock:
            if callback in self._listeners:
                self._listeners.remove(callback)

    def wait_until(self, predicate: Callable[[SitlVehicle], bool], timeout_s: float, poll_s: float = 0.02) -> bool:
        """Poll ``predicate(self)`` until true or ``timeout_s`` wall seconds pass (tests, scripts)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate(self):
                return True
            if not self.running:
                return bool(predicate(self))
            time.sleep(poll_s)
        return bool(predicate(self))

    # ---- the vehicle thread --------------------------------------------------------------
    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        for link in self._links:
            sel.register(link.sock, selectors.EVENT_READ, link)
        try:
            while not self._stop_event.is_set():
                now_wall = time.monotonic()
                wake = self._clock.wall_time_of(self._sim_t + self._dt)
                for link in self._links:
                    if link.next_due:
                        wake = min(wake, min(link.next_due.values()))
                timeout = min(0.05, max(0.0, wake - now_wall))
                ready = sel.select(timeout)
                with self._lock:
                    for key, _ in ready:
                        self._drain(key.data)
                    self._physics()
                    self._telemetry.stream(self._links, time.monotonic(), self.snapshot, self._world)
        except BaseException as err:  # pragma: no cover - a bug: keep it for the caller to see
            log.exception("SITL vehicle thread died")
            self._error = err
        finally:
            sel.close()

    def _physics(self) -> None:
        target = self._clock.now()
        ticks = 0
        while self._sim_t + self._dt <= target + 1e-9 and ticks < 20 and not self._stop_event.is_set():
            self._tick()
            ticks += 1
        if self._sim_t + self._dt < target - self.config.max_lag_s:
            self._clock.slip_to(self._sim_t)

    def _observation(self, s: VehicleState) -> Observation:
        """What the commander flies on: the height and climb rate as the estimator has them, as PX4 does."""
        x, y, z = s.position
        ve, vn, vu = s.velocity
        z_seen, vu_seen = self._estimator.observed_height(z, vu)
        return Observation((x, y, z_seen), (ve, vn, vu_seen), s.yaw, s.on_ground)

    def _tick(self) -> None:
        world = self._world
        assert world is not None
        dt = self._dt
        if self._inbound.take_reboot():
            self._do_reboot()
        try:
            control = self._commander.update(self._sim_t, self._observation(world.state))
            if control.motors_armed != world.dynamics.armed:
                world.dynamics.set_armed(control.motors_armed)
            flown = flown_command(control.command, self._estimator.flight_drift_rate_m_s)
            state = world.advance(flown, dt, self._rng)
        except Exception:
            self.stats["tick_errors"] += 1
            log.exception("physics step failed; the vehicle is put back on the floor")
            x, y, _z = world.state.position if not world.dynamics.closed else (0.0, 0.0, 0.0)
            world.place_drone((x, y, 0.0), 0.0, airborne=False)
            self._commander.collision(self._sim_t)
            state = world.state
        self._sim_t += dt
        self._estimator.step(self._sim_t, dt, state.on_ground, self._commander.armed)
        self.stats["ticks"] += 1
        self._battery.draw(max(0.0, state.power_w) if math.isfinite(state.power_w) else 0.0, dt)
        if not state.on_ground and not self._commander.crashed:
            d = world.distance_to_obstacle(state.position)
            if d <= DRONE_RADIUS_M:
                state = self._collided(state)
        self._after_change(state)
        if self._listeners:
            snap = self._snapshot
            assert snap is not None
            for cb in list(self._listeners):
                try:
                    cb(snap)
                except Exception:
                    log.exception("SITL listener failed")

    def _update_snapshot(self, state: VehicleState) -> None:
        assert self._world is not None
        c = self._commander
        b = self._battery
        self._snapshot = VehicleSnapshot(
            time_s=self._sim_t,
            state=state,
            mode=c.mode,
            armed=c.armed,
            landed_state=c.landed_state,
            crashed=c.crashed,
            collisions=c.collisions,
            respawns=c.respawns,
            battery_voltage_v=b.voltage_v,
            battery_current_a=b.current_a,
            battery_remaining=b.remaining,
            battery_energy_wh=b.energy_wh,
            people=self._world.crowd.primitives.copy(),
        )

    def _announce(self) -> None:
        for ev in self._commander.drain_events():
            self._events.append(ev)
            self._telemetry.send_statustext(self._links, ev)
            log.info("[%.2f] %s", ev.time_s, ev.text)

    def _collided(self, state: VehicleState) -> VehicleState:
        """A crash, or with ``on_collision = "respawn"`` an armed vehicle put back clear of obstacles (a disarmed
        one, falling, would only fall again; no clear pose at all: a crash).  The state to fly on from."""
        if self.config.on_collision == "respawn" and self._commander.armed:
            height = max(state.position[2], RESPAWN_MIN_HEIGHT_M)
            pose = self._respawn_pose(height)
            if pose is not None:
                assert self._world is not None
                placed = self._world.place_drone(pose, height, airborne=True)
                self._commander.respawn(self._sim_t, self._observation(placed))
                return placed
        self._commander.collision(self._sim_t)
        return state

    def _respawn_pose(self, height: float) -> tuple[float, float, float] | None:
        """The start pose if it has ``spawn_clearance_m`` of room at ``height`` now, else the first clear draw from
        the world's spawn region (deterministic in the seed), else None."""
        world, region = self._world, self._spawn
        assert world is not None and region is not None
        x, y, yaw = self._start_pose
        for _ in range(1 + RESPAWN_DRAWS):
            if world.distance_to_obstacle((x, y, height)) >= self.config.spawn_clearance_m:
                return x, y, yaw
            x, y = float(self._rng.uniform(*region.x)), float(self._rng.uniform(*region.y))
            yaw = float(self._rng.uniform(*region.yaw))
        return None

    def _do_reboot(self) -> None:
        """Back to the start pose on the floor: disarmed, no crash, battery full (params kept)."""
        self._commander.events.append(Event(self._sim_t, Severity.INFO, "Rebooting"))
        self._battery.reset()
        self._place_at_start()

    # ---- the links ------------------------------------------------------------------------
    def _drain(self, link: Link) -> None:
        """Everything ``link`` received: each message to the message listeners, then answered."""
        for m in link.receive(self.stats):
            for listener in list(self.message_listeners):
                try:
                    listener(time.monotonic(), m)
                except Exception:
                    log.exception("SITL message listener failed")
            try:
                self._inbound.handle(link, m, self._sim_t)
            except Exception:
                self.stats["handler_errors"] += 1
                log.debug("handler failed for %s", m.get_type(), exc_info=True)

    def _after_change(self, state: VehicleState | None = None) -> None:
        """After a command or a step: announce the events and refresh the snapshot. No extra HEARTBEAT on a
        mode change: PX4 sends none, so a client sees the new mode up to 1 s after the COMMAND_ACK."""
        self._announce()
        assert self._world is not None
        self._update_snapshot(self._world.state if state is None else state)

    def _send_one(self, link: Link, msg_id: int) -> None:
        """Send telemetry message ``msg_id`` on ``link`` now (a REQUEST_MESSAGE's answer)."""
        self._telemetry.send_one(link, msg_id, self.snapshot, self._world)
