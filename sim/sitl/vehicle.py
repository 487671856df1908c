"""The SITL vehicle: the simulated world seen through MAVLink 2 exactly like a PX4 SITL drone.

:class:`SitlVehicle` owns a :class:`sim.simworld.SimulatedWorld` (scene, people, the JSBSim quadrotor,
the camera), a :class:`sim.battery.Battery`, the PX4-like :class:`sim.sitl.px4.Commander` and two UDP
links, and runs them all in one thread of its own.

Links
=====
As PX4 SITL does it, the vehicle *binds its own local port* per link and *sends to* a remote port:

============  ====================  ======================  ==============================
link          local (bound) port    sends to                who listens there
============  ====================  ======================  ==============================
``api``       14580                 127.0.0.1:14540         MAVSDK ``udpin://0.0.0.0:14540``
``gcs``       18570                 127.0.0.1:14550         QGroundControl / MAVProxy
============  ====================  ======================  ==============================

(all configurable in :class:`SitlConfig`; a local port of 0 takes any free one).  Every client that
sends a valid MAVLink frame to a link becomes a *peer* of it and gets everything that link sends
(until it is silent for 10 s wall time); with no live peer the link sends to its configured remote.
Each peer address has its own parser and every datagram is parsed as whole frames, so a client
sending garbage cannot disturb another one.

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
=======================  ======  ======  ================================================

``REQUEST_MESSAGE`` answers AUTOPILOT_VERSION (PARAM_ENCODE_BYTEWISE, COMMAND_INT, MAVLINK2, ...),
HOME_POSITION or any streamed message once.  Stream rates are capped at :data:`MAX_STREAM_RATE_HZ`;
HEARTBEAT cannot be changed.  STATUSTEXT goes out on both links for every event.

Commands (COMMAND_LONG and COMMAND_INT, each answered by COMMAND_ACK)
=====================================================================
COMPONENT_ARM_DISARM (param1 exactly 0 or 1; param2 21196 forces), NAV_TAKEOFF (param7 AMSL, NaN =
``MIS_TAKEOFF_ALT``), NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_LOITER_UNLIM (hold), DO_SET_MODE (PX4
main/sub modes of :class:`sim.sitl.px4.FlightMode`), SET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
REQUEST_AUTOPILOT_CAPABILITIES and PREFLIGHT_REBOOT_SHUTDOWN (param1 = 1: re-place the vehicle at its
start, clear a crash).  Malformed parameters are DENIED, every other command UNSUPPORTED.  The
SET_MODE message is honoured too.  Commands addressed to another system or component are ignored.

Offboard setpoints: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED / BODY_OFFSET_NED
(velocity + yaw rate, type_mask 0x05C7 as ``set_velocity_body`` sends) and MAV_FRAME_LOCAL_NED
(velocity, or position, with yaw or yaw rate).  A setpoint with a NaN/inf in a used field is ignored;
values are clamped to +-1e4 first, then horizontal speed to ``MPC_XY_VEL_MAX`` and the airframe's
limits (:class:`sim.dynamics.DynamicsConfig`: 5 m/s horizontal, 3 up, 1.5 down, 120 deg/s yaw).

Frames and heights: LOCAL_POSITION_NED is the world frame turned NED (x north = world y, y east =
world x, z down = -height), its origin the world origin on the floor; GLOBAL_POSITION_INT adds the
offsets to ``origin_lat_deg/origin_lon_deg`` (flat Earth) and ``origin_alt_m``.  Heights are those
of the gym environment: the centre of gravity above the floor (about 0.12 m when landed, 1.2 m at
the avoidance altitude), so ``relative_alt`` reads 0.12 m on the ground, not 0.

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

Camera hook
===========
:meth:`SitlVehicle.latest_camera_pose` and :meth:`SitlVehicle.render_camera` are thread-safe: a
streamer renders frames from the current state (scene, people and pose snapshotted per physics step)
from its own thread.  :meth:`SitlVehicle.add_listener` registers a callback run after every physics
step with the new :class:`VehicleSnapshot` (keep it short: it runs on the vehicle thread).
"""

from __future__ import annotations

import contextlib
import logging
import math
import selectors
import socket
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import common as mavlink2

from flight.camera import CameraModel
from flight.errors import ConfigError
from flight.frames import quaternion_from_euler
from flight.reward import DRONE_RADIUS_M
from sim.battery import Battery, BatteryConfig
from sim.dynamics import DynamicsConfig, VehicleState
from sim.raycast import render_rgbd
from sim.scene import Region, World
from sim.simworld import SimulatedWorld
from sim.sitl.clock import SimClock
from sim.sitl.estimator import EstimatorConfig, EstimatorOffset
from sim.sitl.px4 import (
    COLLISION_TEXT,
    DISARM_FORCE_MAGIC,
    Commander,
    CommanderConfig,
    Event,
    FlightMode,
    LandedState,
    Observation,
    OffboardSetpoint,
    ParamStore,
    Result,
    SetpointKind,
    Severity,
)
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

M = mavlink2

API_LINK_RATES_HZ: tuple[tuple[str, float], ...] = (
    ("HEARTBEAT", 1.0),
    ("SYS_STATUS", 5.0),
    ("EXTENDED_SYS_STATE", 5.0),
    ("BATTERY_STATUS", 1.0),
    ("ATTITUDE", 50.0),
    ("ATTITUDE_QUATERNION", 50.0),
    ("LOCAL_POSITION_NED", 30.0),
    ("GLOBAL_POSITION_INT", 50.0),
    ("GPS_RAW_INT", 5.0),
    ("VFR_HUD", 4.0),
    ("HOME_POSITION", 0.5),
)
"""Default streams of the offboard-API link (PX4 'onboard'-like), Hz of wall time."""

GCS_LINK_RATES_HZ: tuple[tuple[str, float], ...] = (
    ("HEARTBEAT", 1.0),
    ("SYS_STATUS", 1.0),
    ("EXTENDED_SYS_STATE", 1.0),
    ("BATTERY_STATUS", 0.5),
    ("ATTITUDE", 20.0),
    ("ATTITUDE_QUATERNION", 10.0),
    ("LOCAL_POSITION_NED", 5.0),
    ("GLOBAL_POSITION_INT", 5.0),
    ("GPS_RAW_INT", 1.0),
    ("VFR_HUD", 4.0),
    ("HOME_POSITION", 0.5),
)
"""Default streams of the ground-station link (PX4 'normal'-like), Hz of wall time."""

ON_COLLISION = ("crash", "respawn")
"""What a collision does (:attr:`SitlConfig.on_collision`)."""
RESPAWN_MIN_HEIGHT_M = 0.3
"""A respawn puts the vehicle at least this high (CG above the floor): a crash low down still respawns airborne."""
RESPAWN_DRAWS = 200
"""Poses drawn from the spawn region when the start pose is not clear (a person standing on it)."""

MAX_STREAM_RATE_HZ = 200.0
"""Fastest rate SET_MESSAGE_INTERVAL may ask for (faster requests are clamped)."""
MIN_STREAM_RATE_HZ = 1.0 / 3600.0
"""Slowest rate (slower requests are clamped)."""
PEER_TIMEOUT_S = 10.0
"""A peer silent this long (wall time) is forgotten."""

_STREAM_IDS: dict[str, int] = {
    "HEARTBEAT": M.MAVLINK_MSG_ID_HEARTBEAT,
    "SYS_STATUS": M.MAVLINK_MSG_ID_SYS_STATUS,
    "EXTENDED_SYS_STATE": M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "BATTERY_STATUS": M.MAVLINK_MSG_ID_BATTERY_STATUS,
    "ATTITUDE": M.MAVLINK_MSG_ID_ATTITUDE,
    "ATTITUDE_QUATERNION": M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "LOCAL_POSITION_NED": M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "GLOBAL_POSITION_INT": M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "GPS_RAW_INT": M.MAVLINK_MSG_ID_GPS_RAW_INT,
    "VFR_HUD": M.MAVLINK_MSG_ID_VFR_HUD,
    "HOME_POSITION": M.MAVLINK_MSG_ID_HOME_POSITION,
}
_REQUESTABLE = {*_STREAM_IDS.values(), M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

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


FTP_NAK = 129
FTP_OPEN_OPCODES = (4, 6, 7)
"""MAVLink FTP OpenFileRO, CreateFile, OpenFileWO."""
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_ERR_FILE_NOT_FOUND = 10


@dataclass(frozen=True)
class SitlConfig:
    """Everything that defines one SITL vehicle.  Ports: see the :mod:`module docstring <sim.sitl.vehicle>`."""

    world: str | Path | World = "Env-1"
    """A shipped world name (``Env-1``), a world file, or a :class:`sim.scene.World` built in code."""
    seed: int = 0
    """Seeds the people's walk and the start-pose draw."""
    speedup: float = 1.0
    """Simulated seconds per wall second (world and vehicle timers; see :mod:`sim.sitl.clock`)."""
    start_pose: tuple[float, float, float] | None = None
    """(x, y, yaw) ENU of the start on the floor; None draws one from the world's spawn region with
    at least ``spawn_clearance_m`` of clearance (deterministic in ``seed``)."""
    spawn_clearance_m: float = 1.0
    """Clearance of a drawn start pose (m)."""
    remote_host: str = "127.0.0.1"
    """Where both links send until a peer has spoken."""
    api_port: int = 14540
    """Remote port of the offboard-API link (MAVSDK)."""
    api_local_port: int = 14580
    """Local port the API link binds (0: any free port)."""
    gcs_port: int | None = 14550
    """Remote port of the ground-station link; None: no GCS link."""
    gcs_local_port: int = 18570
    """Local port the GCS link binds (0: any free port)."""
    bind_host: str = "0.0.0.0"
    """Address the links bind."""
    system_id: int = 1
    """MAVLink system id (the component is always 1, MAV_COMP_ID_AUTOPILOT1)."""
    origin_lat_deg: float = 47.397742
    """Latitude of the world origin (PX4 SITL's default home)."""
    origin_lon_deg: float = 8.545594
    """Longitude of the world origin."""
    origin_alt_m: float = 488.0
    """Altitude AMSL of the floor."""
    physics_rate_hz: float = 50.0
    """Physics (commander + world) steps per simulated second."""
    max_lag_s: float = 0.25
    """Simulated time the physics may fall behind the clock before the clock slips."""
    api_rates_hz: tuple[tuple[str, float], ...] = API_LINK_RATES_HZ
    """Initial streams of the API link: (message name, Hz); a name missing or 0 is not streamed."""
    gcs_rates_hz: tuple[tuple[str, float], ...] = GCS_LINK_RATES_HZ
    """Initial streams of the GCS link."""
    params: tuple[tuple[str, float], ...] = ()
    """Parameter values at start (name, value), over the defaults of :data:`sim.sitl.px4.PARAMS`."""
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    """JSBSim vehicle and its limits (the same defaults as the gym environment)."""
    camera: CameraModel = field(default_factory=CameraModel)
    """The forward camera (:meth:`SitlVehicle.render_camera`)."""
    battery: BatteryConfig = field(default_factory=BatteryConfig)
    """The pack BATTERY_STATUS reports."""
    commander: CommanderConfig = field(default_factory=CommanderConfig)
    """Gains and delays of the modes the vehicle flies itself."""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    """How the local frame it reports differs from the world, as PX4's does (:mod:`sim.sitl.estimator`);
    ``EstimatorConfig.exact()`` for none."""
    on_collision: str = "crash"
    """``crash``: PX4's way, the motors stop and the vehicle stays down until a reboot.  ``respawn`` (a simulation
    feature, for flights longer than the controller survives): an armed vehicle is put back in the air, clear of
    obstacles, and flies on (see the module docstring)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.speedup, int | float) and math.isfinite(self.speedup) and 0.01 <= self.speedup <= 100):
            raise ConfigError(f"SitlConfig.speedup must be in [0.01, 100], got {self.speedup!r}")
        if not (isinstance(self.physics_rate_hz, int | float) and 10.0 <= self.physics_rate_hz <= 500.0):
            raise ConfigError(f"SitlConfig.physics_rate_hz must be in [10, 500], got {self.physics_rate_hz!r}")
        for name in ("api_port", "gcs_port"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int) and 1 <= v <= 65535):
                raise ConfigError(f"SitlConfig.{name} must be a port 1..65535, got {v!r}")
        for name in ("api_local_port", "gcs_local_port"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 0 <= v <= 65535):
                raise ConfigError(f"SitlConfig.{name} must be a port 0..65535, got {v!r}")
        if not (isinstance(self.system_id, int) and 1 <= self.system_id <= 254):
            raise ConfigError(f"SitlConfig.system_id must be 1..254, got {self.system_id!r}")
        if not (-89.0 <= self.origin_lat_deg <= 89.0 and -180.0 <= self.origin_lon_deg <= 180.0):
            raise ConfigError("SitlConfig origin latitude/longitude out of range")
        for table in (self.api_rates_hz, self.gcs_rates_hz):
            for name, hz in table:
                if name not in _STREAM_IDS:
                    raise ConfigError(f"unknown stream {name!r}; known: {sorted(_STREAM_IDS)}")
                if not (math.isfinite(hz) and 0.0 <= hz <= MAX_STREAM_RATE_HZ):
                    raise ConfigError(f"stream rate of {name} must be in [0, {MAX_STREAM_RATE_HZ}], got {hz!r}")
        store = ParamStore()
        for name, value in self.params:
            if name not in store or not store.set(name, value):
                raise ConfigError(f"SitlConfig.params: bad parameter {name}={value!r}")
        if self.start_pose is not None and not all(math.isfinite(v) for v in self.start_pose):
            raise ConfigError(f"SitlConfig.start_pose must be finite, got {self.start_pose!r}")
        if self.on_collision not in ON_COLLISION:
            raise ConfigError(f"SitlConfig.on_collision must be one of {ON_COLLISION}, got {self.on_collision!r}")


@dataclass(frozen=True)
class VehicleSnapshot:
    """The vehicle after one physics step (immutable; safe to keep and read from any thread)."""

    time_s: float
    """Simulated time since start (s)."""
    state: VehicleState
    """JSBSim state."""
    mode: FlightMode
    armed: bool
    landed_state: LandedState
    crashed: bool
    collisions: int
    respawns: int
    """Collisions the vehicle was put back in the air after (``on_collision = "respawn"``)."""
    battery_voltage_v: float
    battery_current_a: float
    battery_remaining: float
    """0..1."""
    battery_energy_wh: float
    """Energy drawn since start (Wh)."""
    people: npt.NDArray[np.float64]
    """Compiled primitives of the people at this step (a private copy)."""


class _Link:
    """One UDP endpoint: socket, peers, per-peer parsers, stream schedule, sequence numbers."""

    def __init__(
        self,
        name: str,
        bind: tuple[str, int],
        remote: tuple[str, int],
        rates: Mapping[int, float],
        system_id: int,
        max_peers: int = 8,
    ) -> None:
        self.name = name
        # no SO_REUSEADDR: on UDP it would let a second vehicle bind the same port and answer the same
        # client as a ghost with the same system id (a stale SITL left running); a port in use is an error
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):  # best effort: room for bursts
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        try:
            self.sock.bind(bind)
        except OSError as err:
            self.sock.close()
            raise OSError(err.errno, f"cannot bind the {name} link to UDP {bind[0]}:{bind[1]}: {err.strerror} "
                          "(is another SITL, PX4 or uav-oa sitl, running?)") from err
        self.sock.setblocking(False)
        self.local_port: int = self.sock.getsockname()[1]
        self.remote = remote
        self.max_peers = max_peers
        self.peers: dict[tuple[str, int], float] = {}
        """Addresses that sent a valid frame -> wall time of the last one."""
        self.parsers: dict[tuple[str, int], Any] = {}
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.default_intervals: dict[int, float] = {mid: 1.0 / hz for mid, hz in rates.items() if hz > 0}
        self.intervals: dict[int, float] = dict(self.default_intervals)
        self.next_due: dict[int, float] = {}
        self.tx_errors = 0
        self.tx_packets = 0

    def close(self) -> None:
        self.sock.close()

    def parser_for(self, addr: tuple[str, int]) -> Any:
        parser = self.parsers.get(addr)
        if parser is None:
            if len(self.parsers) >= 4 * self.max_peers:
                self.parsers.pop(next(iter(self.parsers)))
            parser = mavlink2.MAVLink(None, srcSystem=0, srcComponent=0)
            parser.robust_parsing = True
            self.parsers[addr] = parser
        return parser

    def drop_parser(self, addr: tuple[str, int]) -> None:
        self.parsers.pop(addr, None)

    def heard(self, addr: tuple[str, int], now: float) -> None:
        """``addr`` sent a valid frame: it is (still) a peer."""
        if addr not in self.peers and len(self.peers) >= self.max_peers:
            del self.peers[min(self.peers, key=self.peers.__getitem__)]
        self.peers[addr] = now

    def expire(self, now: float) -> None:
        for addr in [a for a, t in self.peers.items() if now - t > PEER_TIMEOUT_S]:
            del self.peers[addr]
            self.parsers.pop(addr, None)

    def targets(self) -> list[tuple[str, int]]:
        return list(self.peers) if self.peers else [self.remote]

    def send(self, msg: Any) -> None:
        try:
            buf = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256  # pack() does not advance it; ground stations count gaps
        except Exception:  # a value out of a field's range: never let it stop the stream
            self.tx_errors += 1
            log.debug("could not pack %s", msg.get_type(), exc_info=True)
            return
        for addr in self.targets():
            try:
                self.sock.sendto(buf, addr)
                self.tx_packets += 1
            except OSError:
                self.tx_errors += 1

    def set_interval(self, msg_id: int, interval_s: float | None) -> None:
        """None: back to the default; inf: off."""
        if interval_s is None:
            if msg_id in self.default_intervals:
                self.intervals[msg_id] = self.default_intervals[msg_id]
            else:
                self.intervals.pop(msg_id, None)
        elif math.isinf(interval_s):
            self.intervals.pop(msg_id, None)
        else:
            self.intervals[msg_id] = interval_s
        self.next_due.pop(msg_id, None)


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def _as_int(v: Any, lo: int, hi: int) -> int | None:
    """``v`` as an integer in [lo, hi] if it is exactly one, else None."""
    if not _finite(v) or v != int(v):
        return None
    i = int(v)
    return i if lo <= i <= hi else None


def _clip_int(v: float, lo: int, hi: int) -> int:
    if not math.isfinite(v):
        return 0
    return int(min(hi, max(lo, round(v))))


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
        self._links: list[_Link] = []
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
        self._reboot_pending = False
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
            api_rates = {_STREAM_IDS[n]: hz for n, hz in cfg.api_rates_hz}
            self._links.append(
                _Link(
                    "api",
                    (cfg.bind_host, cfg.api_local_port),
                    (cfg.remote_host, cfg.api_port),
                    api_rates,
                    cfg.system_id,
                )
            )
            if cfg.gcs_port is not None:
                gcs_rates = {_STREAM_IDS[n]: hz for n, hz in cfg.gcs_rates_hz}
                self._links.append(
                    _Link(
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
        z = 1.2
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
        names = {mid: name for name, mid in _STREAM_IDS.items()}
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
                    self._telemetry(time.monotonic())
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
        return Observation(s.position, s.velocity, s.yaw, s.on_ground)

    def _tick(self) -> None:
        world = self._world
        assert world is not None
        dt = self._dt
        if self._reboot_pending:
            self._reboot_pending = False
            self._do_reboot()
        try:
            control = self._commander.update(self._sim_t, self._observation(world.state))
            if control.motors_armed != world.dynamics.armed:
                world.dynamics.set_armed(control.motors_armed)
            state = world.advance(control.command, dt, self._rng)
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
            text = ev.text.encode("utf-8", "replace")[:50]
            for link in self._links:
                link.send(link.mav.statustext_encode(int(ev.severity), text))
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

    # ---- receiving ------------------------------------------------------------------------
    def _drain(self, link: _Link) -> None:
        for _ in range(256):
            try:
                data, addr = link.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            self.stats["rx_datagrams"] += 1
            parser = link.parser_for(addr)
            try:
                msgs = parser.parse_buffer(data) or []
                leftover = parser.buf_len() > 0
            except Exception:
                self.stats["rx_parser_errors"] += 1
                link.drop_parser(addr)
                continue
            if leftover:  # UDP carries whole frames: a partial one is garbage, start clean
                self.stats["rx_partial"] += 1
                link.drop_parser(addr)
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    self.stats["rx_bad"] += 1
                    continue
                self.stats["rx_messages"] += 1
                link.heard(addr, time.monotonic())
                for listener in list(self.message_listeners):
                    try:
                        listener(time.monotonic(), m)
                    except Exception:
                        log.exception("SITL message listener failed")
                try:
                    self._handle(link, m)
                except Exception:
                    self.stats["handler_errors"] += 1
                    log.debug("handler failed for %s", m.get_type(), exc_info=True)
        link.expire(time.monotonic())

    def _for_us(self, target_system: int, target_component: int | None) -> bool:
        if target_system not in (0, self.config.system_id):
            return False
        return target_component is None or target_component in (0, 1)

    def _handle(self, link: _Link, m: Any) -> None:
        sysid = m.get_srcSystem()
        if sysid == self.config.system_id and m.get_srcComponent() == 1:
            return  # our own echo
        mid = m.get_msgId()
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            if m.type != M.MAV_TYPE_QUADROTOR or m.autopilot == M.MAV_AUTOPILOT_INVALID:
                self._commander.link_heartbeat(self._sim_t)
        elif mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            if self._for_us(m.target_system, m.target_component):
                self.stats["commands"] += 1
                self._command(link, m, mid == M.MAVLINK_MSG_ID_COMMAND_INT)
        elif mid == M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            if self._for_us(m.target_system, m.target_component):
                if self._setpoint(m):
                    self.stats["setpoints"] += 1
                else:
                    self.stats["setpoints_rejected"] += 1
        elif mid == M.MAVLINK_MSG_ID_SET_MODE:
            if self._for_us(m.target_system, None):
                result = self._set_mode(m.base_mode, m.custom_mode >> 16 & 0xFF, m.custom_mode >> 24 & 0xFF)
                self._after_change()
                self._ack(link, M.MAVLINK_MSG_ID_SET_MODE, result, m)
        elif mid == M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL:
            if self._for_us(m.target_system, m.target_component):
                self._ftp_nak(link, m)
        elif mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            if self._for_us(m.target_system, m.target_component):
                for i in range(len(self._params)):
                    self._send_param(link, i)
        elif mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            if self._for_us(m.target_system, m.target_component):
                self._param_read(link, m)
        elif mid == M.MAVLINK_MSG_ID_PARAM_SET and self._for_us(m.target_system, m.target_component):
            self._param_set(link, m)

    def _ftp_nak(self, link: _Link, m: Any) -> None:
        """MAVLink FTP is not served: every request gets a NAK at once (FileNotFound for an open, as PX4
        answers for a file it lacks; UnknownCommand otherwise), so a ground station falls back to
        PARAM_REQUEST_LIST at once instead of waiting ~11 s for replies that never come."""
        req = bytes(m.payload)
        seq = int.from_bytes(req[0:2], "little")
        session, opcode = req[2], req[3]
        error = FTP_ERR_FILE_NOT_FOUND if opcode in FTP_OPEN_OPCODES else FTP_ERR_UNKNOWN_COMMAND
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2], reply[3], reply[4], reply[5] = session, FTP_NAK, 1, opcode
        reply[12] = error
        link.send(link.mav.file_transfer_protocol_encode(0, m.get_srcSystem() & 0xFF, m.get_srcComponent() & 0xFF,
                                                          list(reply)))

    # ---- commands -------------------------------------------------------------------------
    def _ack(self, link: _Link, command: int, result: Result, m: Any) -> None:
        link.send(
            link.mav.command_ack_encode(
                command & 0xFFFF, int(result), 0, 0, m.get_srcSystem() & 0xFF, m.get_srcComponent() & 0xFF
            )
        )

    def _command(self, link: _Link, m: Any, is_int: bool) -> None:
        cmd = int(m.command)
        p = (m.param1, m.param2, m.param3, m.param4)
        p7 = m.z if is_int else m.param7
        after: Callable[[], None] | None = None
        now = self._sim_t
        c = self._commander
        result: Result
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = _as_int(p[0], 0, 1)
            if arm is None:
                result = Result.DENIED
            elif arm == 1:
                result = c.arm(now)
            else:
                result = c.disarm(now, force=_finite(p[1]) and int(p[1]) == DISARM_FORCE_MAGIC)
        elif cmd == M.MAV_CMD_NAV_TAKEOFF:
            alt = None
            if _finite(p7):
                relative = is_int and int(m.frame) in (
                    M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                )
                # COMMAND_LONG's param7 is AMSL (PX4): height above home = AMSL - (floor AMSL + home's height)
                alt = float(p7) if relative else float(p7) - self.config.origin_alt_m - c.home[2]
            result = c.takeoff(now, alt)
        elif cmd == M.MAV_CMD_NAV_LAND:
            result = c.land(now)
        elif cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = c.return_to_launch(now)
        elif cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
            result = c.hold(now)
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            base = _as_int(p[0], 0, 255)
            main = _as_int(p[1], 0, 255)
            sub = _as_int(p[2], 0, 255) if _finite(p[2]) else 0
            ok = base is not None and main is not None and sub is not None
            result = self._set_mode(base or 0, main or 0, sub or 0) if ok else Result.DENIED
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(link, p[0], p[1])
        elif cmd == M.MAV_CMD_REQUEST_MESSAGE:
            msg_id = _as_int(p[0], 0, 0xFFFFFF)
            if msg_id is None:
                result = Result.DENIED
            elif msg_id in _REQUESTABLE:
                result = Result.ACCEPTED
                after = lambda: self._send_one(link, msg_id)  # noqa: E731
            else:
                result = Result.UNSUPPORTED
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            if _as_int(p[0], 1, 1) is None:
                result = Result.DENIED
            else:
                result = Result.ACCEPTED
                after = lambda: self._send_one(link, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)  # noqa: E731
        elif cmd == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            what = _as_int(p[0], 0, 3)
            if what == 1:
                result = c.reboot(now)
                if result is Result.ACCEPTED:
                    self._reboot_pending = True
            elif what == 0:
                result = Result.ACCEPTED
            else:
                result = Result.DENIED
        else:
            result = Result.UNSUPPORTED
        self._after_change()  # the snapshot shows the command's effect before the client sees the ACK
        self._ack(link, cmd, result, m)
        if after is not None:
            after()

    def _after_change(self, state: VehicleState | None = None) -> None:
        """After a command or a step: announce the events and refresh the snapshot. No extra HEARTBEAT on a
        mode change: PX4 sends none, so a client sees the new mode up to 1 s after the COMMAND_ACK."""
        self._announce()
        assert self._world is not None
        self._update_snapshot(self._world.state if state is None else state)

    def _set_mode(self, base_mode: int, main: int, sub: int) -> Result:
        if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Result.DENIED
        mode = FlightMode.from_px4(main, sub)
        if mode is None:
            self._commander.events.append(
                Event(self._sim_t, Severity.WARNING, f"Mode {main}/{sub} not available in SITL")
            )
            return Result.DENIED
        return self._commander.set_mode(self._sim_t, mode)

    def _set_interval(self, link: _Link, p1: Any, p2: Any) -> Result:
        msg_id = _as_int(p1, 0, 0xFFFFFF)
        if msg_id is None or not _finite(p2):
            return Result.DENIED
        if msg_id not in _STREAM_IDS.values():
            return Result.UNSUPPORTED
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return Result.DENIED
        us = float(p2)
        if us == -1.0:
            link.set_interval(msg_id, math.inf)
        elif us == 0.0:
            link.set_interval(msg_id, None)
        elif us > 0.0:
            interval = min(1.0 / MIN_STREAM_RATE_HZ, max(1.0 / MAX_STREAM_RATE_HZ, us * 1e-6))
            link.set_interval(msg_id, interval)
        else:
            return Result.DENIED
        return Result.ACCEPTED

    def _setpoint(self, m: Any) -> bool:
        tm = int(m.type_mask)
        frame = int(m.coordinate_frame)
        pos_used = (tm & 0b111) == 0
        vel_used = (tm & 0b111000) == 0
        if (tm & 0b111) not in (0, 0b111) or (tm & 0b111000) not in (0, 0b111000):
            return False  # per-axis masks: not supported
        yaw = None if tm & 0x400 else float(m.yaw)
        yaw_rate = None if tm & 0x800 else float(m.yaw_rate)
        if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            if not vel_used or pos_used:
                return False
            sp = OffboardSetpoint(SetpointKind.BODY_VELOCITY, (m.vx, m.vy, m.vz), yaw_rate, None)
        elif frame == M.MAV_FRAME_LOCAL_NED:
            if pos_used:
                sp = OffboardSetpoint(SetpointKind.LOCAL_POSITION, (m.x, m.y, m.z), yaw_rate, yaw)
            elif vel_used:
                sp = OffboardSetpoint(SetpointKind.LOCAL_VELOCITY, (m.vx, m.vy, m.vz), yaw_rate, yaw)
            else:
                return False
        else:
            return False
        return self._commander.setpoint(self._sim_t, sp)

    # ---- parameters -----------------------------------------------------------------------
    def _send_param(self, link: _Link, index: int) -> None:
        spec = self._params.by_index(index)
        if spec is None:
            return
        value = ParamStore.encode(spec, self._params.get(spec.name))
        link.send(link.mav.param_value_encode(spec.name.encode(), value, int(spec.type), len(self._params), index))

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, bytes | bytearray):
            raw = raw.decode("ascii", "replace")
        return str(raw).split("\x00", 1)[0].strip()

    def _param_read(self, link: _Link, m: Any) -> None:
        idx = int(m.param_index)
        if idx >= 0:
            self._send_param(link, idx)
            return
        name = self._param_name(m.param_id)
        if name in self._params:
            self._send_param(link, self._params.index(name))

    def _param_set(self, link: _Link, m: Any) -> None:
        name = self._param_name(m.param_id)
        if name not in self._params:
            return
        spec = self._params.spec(name)
        value = ParamStore.decode(m.param_value, int(m.param_type))
        if int(m.param_type) != int(spec.type) or value is None or not self._params.set(name, value):
            self._commander.events.append(Event(self._sim_t, Severity.WARNING, f"Param {name}: value refused"))
        elif name == "MIS_TAKEOFF_ALT" and self._commander.mode is not FlightMode.TAKEOFF:
            self._commander.takeoff_target_z = self._commander.home[2] + self._params.get(name)
        self._send_param(link, self._params.index(name))
        self._announce()

    # ---- telemetry ------------------------------------------------------------------------
    def _telemetry(self, now_wall: float) -> None:
        cache: dict[int, Any] = {}
        for link in self._links:
            for msg_id, interval in list(link.intervals.items()):
                due = link.next_due.get(msg_id)
                if due is None:
                    link.next_due[msg_id] = now_wall  # send at once
                    due = now_wall
                if now_wall + 1e-4 < due:
                    continue
                self._send_one(link, msg_id, cache)
                nxt = due + interval
                link.next_due[msg_id] = nxt if nxt > now_wall else now_wall + interval
            for msg_id in [k for k in link.next_due if k not in link.intervals]:
                del link.next_due[msg_id]
        self.stats["tx_packets"] = sum(link.tx_packets for link in self._links)
        self.stats["tx_errors"] = sum(link.tx_errors for link in self._links)

    def _send_one(self, link: _Link, msg_id: int, cache: dict[int, Any] | None = None) -> None:
        msg = cache.get(msg_id) if cache is not None else None
        if msg is None:
            try:
                msg = self._build(link.mav, msg_id)
            except Exception:
                self.stats["tx_errors"] += 1
                log.debug("could not build message %d", msg_id, exc_info=True)
                return
            if msg is None:
                return
            if cache is not None:
                cache[msg_id] = msg
        link.send(msg)

    def _geodetic(self, x: float, y: float) -> tuple[int, int]:
        lat0 = math.radians(self.config.origin_lat_deg)
        lat = self.config.origin_lat_deg + math.degrees(y / _EARTH_RADIUS_M)
        lon = self.config.origin_lon_deg + math.degrees(x / (_EARTH_RADIUS_M * math.cos(lat0)))
        return _clip_int(lat * 1e7, -900000000, 900000000), _clip_int(lon * 1e7, -1800000000, 1800000000)

    def _build(self, mav: Any, msg_id: int) -> Any:
        snap = self.snapshot
        s = snap.state
        c = self._commander
        t_ms = int(snap.time_s * 1000.0) & 0xFFFFFFFF
        t_us = int(snap.time_s * 1e6)
        ox, oy, oz = self._estimator.offset_enu
        x, y, z = s.position[0] + ox, s.position[1] + oy, s.position[2] + oz  # the estimator's, not the truth
        ve, vn, vu = s.velocity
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
                _clip_int((s.position[2] - c.home[2]) * 1000.0, -(2**31), 2**31 - 1),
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
            hover = self._world.dynamics.mass_kg * 9.81 / 4.0 if self._world is not None else 1.0
            thrust = sum(s.rotor_thrusts_n) / 4.0
            throttle = _clip_int(50.0 * thrust / hover, 0, 100)
            return mav.vfr_hud_encode(
                ground, ground, _clip_int(heading_deg, 0, 359), throttle, self.config.origin_alt_m + z, vu
            )
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            hx, hy, hz, _hyaw = c.home
            hx, hy, hz = hx + ox, hy + oy, hz + oz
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
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            uid = 0x5349544C00000000 | self.config.system_id  # "SITL"
            return mav.autopilot_version_encode(
                _CAPABILITIES, _FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18
            )
        return None
