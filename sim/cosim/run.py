"""``uav-oa cosim``: follow the autopilot, render and stream its camera in a world, detect collisions.

The camera goes out through the SITL's own camera service (:class:`sim.stream.service.CameraStreamer`),
with the same transports and defaults as ``uav-oa sitl``; what the plugin receives cannot tell the two
apart. Collisions are judged on every pose (>= 50 Hz): an obstacle or wall within the drone's radius
while airborne, the floor hit while descending fast, or the ceiling; ``on_collision`` then lands
(NAV_LAND) or holds (DO_SET_MODE AUTO.LOITER) the autopilot, or does nothing. The camera's height is the
autopilot's downward rangefinder's where it sends one (PX4 SIH does), its estimate's otherwise.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from flight.height import RANGE_MAX_AGE_S, range_height
from flight.reward import DRONE_RADIUS_M
from sim.cosim.alignment import FrameAlignment, WorldPose, arming_origin
from sim.cosim.follower import MAV_CMD_DO_SET_MODE, MAV_CMD_NAV_LAND, AutopilotPose, CosimError, PoseFollower
from sim.raycast import render_rgbd
from sim.scene import World
from sim.simworld import SimulatedWorld
from sim.stream.service import CameraStreamConfig, CameraStreamer
from sim.worlds.catalog import resolve_world

log = logging.getLogger(__name__)

ON_COLLISION = ("land", "hold", "none")
POSE_GAP_S = 0.2
"""No pose for this long is a gap (written to the events)."""
PATH_STEP_M = 0.05
"""``true_path_m`` grows in steps of at least this (m)."""
FLOOR_HIT_SPEED_M_S = 1.0
VZ_WINDOW_S = 0.25
"""The descent speed of the floor test is taken over this long."""
"""Touching the floor faster than this is a collision, not a landing."""


@dataclass(frozen=True)
class CosimConfig:
    world: str | Path | World = "Env-5"
    autopilot: str = "udpin://0.0.0.0:14550"
    """The autopilot's ground-station link (PX4 SITL sends it to UDP 14550)."""
    spawn: tuple[float, float, float] | None = None
    """(x, y, yaw) the vehicle stands on at arming; None: the centre of the world's spawn region, facing
    the middle of its yaw range."""
    on_collision: str = "land"
    events: Path | None = None
    """JSON Lines of collisions, pose gaps and state changes."""
    pose_rate_hz: float = 50.0
    pose_timeout_s: float = 60.0
    """Longest wait for the first pose (a PX4 SITL boots in a few seconds)."""
    duration_s: float | None = None
    camera: CameraStreamConfig = field(default_factory=CameraStreamConfig)
    camera_model: CameraModel = field(default_factory=CameraModel)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.on_collision not in ON_COLLISION:
            raise CosimError(f"--on-collision must be one of {', '.join(ON_COLLISION)}, got {self.on_collision!r}")
        if not 1.0 <= self.pose_rate_hz <= 250.0:
            raise CosimError(f"the pose rate must be in [1, 250] Hz, got {self.pose_rate_hz!r}")
        if self.spawn is not None and not all(math.isfinite(v) for v in self.spawn):
            raise CosimError(f"--spawn must be three finite numbers x,y,yaw, got {self.spawn!r}")


def parse_spawn(text: str) -> tuple[float, float, float]:
    """``"x,y,yaw"`` (metres, radians) -> a tuple; CosimError naming the text otherwise."""
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise CosimError(f"--spawn {text!r}: expected x,y,yaw (metres, metres, radians), e.g. 0,0,1.57") from None
    return x, y, yaw


class Cosim:
    """The running co-simulation (:meth:`start`, :meth:`stop`, :meth:`summary`)."""

    def __init__(self, config: CosimConfig) -> None:
        self.config = config
        world = resolve_world(config.world)
        self.sim = SimulatedWorld(world, config.camera_model)
        region = world.spawn
        self.spawn = config.spawn or (sum(region.x) / 2.0, sum(region.y) / 2.0, sum(region.yaw) / 2.0)
        if self.sim.distance_to_obstacle((self.spawn[0], self.spawn[1], 1.0)) <= DRONE_RADIUS_M:
            raise CosimError(f"spawn {self.spawn} of world {world.name} is inside an obstacle: give --spawn")
        self.rest_z = float(self.sim.place_drone(self.spawn, 0.0, airborne=False).position[2])
        self.follower = PoseFollower(config.autopilot, config.pose_rate_hz)
        self.alignment: FrameAlignment | None = None
        self._ground: deque[AutopilotPose] = deque(maxlen=500)
        self._lock = threading.Lock()
        self._world_pose = WorldPose(self.spawn[0], self.spawn[1], self.rest_z, 0.0, 0.0, self.spawn[2])
        self._pose_time = time.monotonic()
        self._path_anchor: tuple[float, float] | None = None
        self._heights: deque[tuple[float, float]] = deque()
        self._in_contact: str | None = None
        self._clear_since: float | None = None
        self._armed = False
        self._events: IO[str] | None = None
        self._rng = np.random.default_rng(config.seed)
        self._people_t = time.monotonic()
        self.collisions: list[dict[str, Any]] = []
        self.latencies_ms: list[float] = []
        self.true_path_m = 0.0
        self.pose_count = 0
        self.range_poses = 0
        """Poses placed at the rangefinder's height rather than the estimate's."""
        self._range_used: float | None = None
        self._height_offset: tuple[float, float] | None = None
        self.track: deque[tuple[float, int, tuple[float, float, float]]] = deque(maxlen=60_000)
        """(arrival ``time.monotonic()``, the autopilot's ``time_boot_ms``, local NED) of every pose: the
        autopilot's own clock runs slower than the wall's when its simulation is starved of CPU."""
        self._first_pose: float | None = None
        self._last_pose_t: float | None = None
        self.streamer: CameraStreamer | None = None

    # ---- life cycle --------------------------------------------------------------------------------
    def start(self) -> Cosim:
        if self.config.events is not None:
            self._events = self.config.events.open("a", encoding="utf-8")
        self.follower.listeners.append(self._on_pose)
        self.follower.start()
        self.event("state", message=f"waiting for the autopilot on {self.config.autopilot}")
        self.follower.wait_for_pose(self.config.pose_timeout_s)
        self.event("state", message="pose received; camera starts", spawn=list(self.spawn))
        self.streamer = CameraStreamer(self, self.config.camera).start()
        return self

    def stop(self) -> None:
        if self.streamer is not None:
            self.streamer.stop()
        self.follower.close()
        self.sim.close()
        if self._events is not None:
            self._events.close()
            self._events = None

    def event(self, kind: str, **values: Any) -> None:
        record = {"t": time.time(), "kind": kind, **values}
        log.info("cosim %s: %s", kind, values)
        with self._lock:
            if self._events is not None:
                self._events.write(json.dumps(record) + "\n")
                self._events.flush()

    # ---- poses -------------------------------------------------------------------------------------
    def _on_pose(self, pose: AutopilotPose) -> None:
        now = pose.position_time
        if self._last_pose_t is not None and now - self._last_pose_t > POSE_GAP_S:
            self.event("pose_gap", gap_s=round(now - self._last_pose_t, 3))
        self._last_pose_t = now
        self._first_pose = self._first_pose or now
        self.pose_count += 1
        self.track.append((now, pose.time_boot_ms, pose.ned))
        armed = self.follower.armed
        if armed != self._armed:
            self._armed = armed
            self.event("state", message="armed" if armed else "disarmed")
        if self.alignment is None:
            if not armed:
                self._ground.append(pose)
                return
            self.alignment = self._align(pose)
            self.event("state", message="frame aligned at arming", origin_ned=list(self.alignment.origin_ned),
                       yaw_ned=self.alignment.yaw_ned)
        wp = self._true_height(self.alignment.to_world(pose.ned, pose.roll, pose.pitch, pose.yaw_ned), pose, now)
        with self._lock:
            self._world_pose, self._pose_time = wp, now
        if self._path_anchor is None or not armed:
            self._path_anchor = (wp.x, wp.y)
        else:  # counted in steps of PATH_STEP_M: 50 Hz of estimator jitter is not a path
            step = math.hypot(wp.x - self._path_anchor[0], wp.y - self._path_anchor[1])
            if step >= PATH_STEP_M:
                self.true_path_m += step
                self._path_anchor = (wp.x, wp.y)
        self._check_collision(wp, now, armed)

    def _true_height(self, wp: WorldPose, pose: AutopilotPose, now: float) -> WorldPose:
        """The pose at the rangefinder's height where the autopilot sends one: PX4's estimated height drifts in
        flight (0.9 m in 5 s on SIH, docs/px4.md) and the camera must be where the vehicle is. Each new
        reading fixes the offset between the two heights (flat floor: the reading is the height above the spot
        the vehicle stood on); the 50 Hz estimate carries it between the 10 Hz readings, for at most
        RANGE_MAX_AGE_S."""
        reading = pose.rangefinder
        if reading is not None and reading.time != self._range_used:
            self._range_used = reading.time
            ranged = range_height(reading, math.degrees(pose.roll), math.degrees(pose.pitch), now)
            if ranged is not None:
                self._height_offset = (self.rest_z + ranged - wp.z, reading.time)
        if self._height_offset is None or now - self._height_offset[1] > RANGE_MAX_AGE_S:
            return wp
        self.range_poses += 1
        return replace(wp, z=wp.z + self._height_offset[0])

    def _align(self, at_arming: AutopilotPose) -> FrameAlignment:
        """Fixed from the poses of the last 2 s on the ground (:func:`arming_origin`)."""
        recent = [p for p in self._ground if p.position_time >= at_arming.position_time - 2.0] or [at_arming]
        origin, yaw = arming_origin([(p.ned, p.yaw_ned) for p in recent])
        return FrameAlignment(origin, yaw, self.spawn, self.rest_z)

    def _check_collision(self, wp: WorldPose, now: float, armed: bool) -> None:
        world = self.sim.world
        heights = self._heights
        heights.append((now, wp.z))
        while len(heights) > 2 and now - heights[1][0] >= VZ_WINDOW_S:
            heights.popleft()
        t0, z0 = heights[0]
        vz = (wp.z - z0) / (now - t0) if now - t0 >= 0.5 * VZ_WINDOW_S else 0.0  # over 0.25 s: 50 Hz jitter is no speed
        surface = None
        airborne = wp.z > self.rest_z + 0.1
        if armed and airborne and self.sim.distance_to_obstacle((wp.x, wp.y, wp.z)) <= DRONE_RADIUS_M:
            surface = "obstacle"
        elif armed and wp.z + 0.1 >= world.ceiling_z:
            surface = "ceiling"
        elif armed and wp.z <= self.rest_z + 0.02 and vz < -FLOOR_HIT_SPEED_M_S:
            surface = "floor"
        if surface is None:
            if self._in_contact is not None:
                self._clear_since = self._clear_since or now
                if now - self._clear_since > 0.5:
                    self._in_contact, self._clear_since = None, None
            return
        self._clear_since = None
        if self._in_contact is not None:
            return
        self._in_contact = surface
        record = {"surface": surface, "x": round(wp.x, 3), "y": round(wp.y, 3), "z": round(wp.z, 3),
                  "action": self.config.on_collision}
        self.collisions.append(record)
        self.event("collision", **record)
        if self.config.on_collision == "land":
            self.follower.command(MAV_CMD_NAV_LAND)
        elif self.config.on_collision == "hold":
            self.follower.command(MAV_CMD_DO_SET_MODE, 1, 4, 3)  # custom mode: AUTO.LOITER

    # ---- the camera (what CameraStreamer calls) ----------------------------------------------------
    def render_camera(self, width: int, height: int) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32], float]:
        with self._lock:
            wp, pose_time = self._world_pose, self._pose_time
        now = time.monotonic()
        self.sim.crowd.step(now - self._people_t, self._rng)
        self._people_t = now
        origin, rot = self.sim.camera.pose_in_world(np.array([wp.x, wp.y, wp.z]), wp.roll, wp.pitch, wp.yaw)
        rgb, depth = render_rgbd(self.sim.grid, self.sim.crowd.primitives, self.sim.planes, self.sim.light, origin,
                                 rot, self.sim.rays(width, height), self.sim.camera.max_depth_m)
        if self.alignment is not None:
            self.latencies_ms.append((time.monotonic() - pose_time) * 1e3)
        return rgb, depth, now

    @property
    def world_pose(self) -> WorldPose:
        with self._lock:
            return self._world_pose

    def summary(self) -> dict[str, Any]:
        span = (self._last_pose_t or 0.0) - (self._first_pose or 0.0)
        lat = np.asarray(self.latencies_ms)
        return {
            "collisions": len(self.collisions),
            "collision_surfaces": [c["surface"] for c in self.collisions],
            "frames": 0 if self.streamer is None else self.streamer.frames,
            "pose_rate_hz": round((self.pose_count - 1) / span, 2) if span > 0 else 0.0,
            "pose_to_frame_ms_p50": round(float(np.percentile(lat, 50)), 2) if lat.size else None,
            "pose_to_frame_ms_p99": round(float(np.percentile(lat, 99)), 2) if lat.size else None,
            "true_path_m": round(self.true_path_m, 3),
            "rangefinder_poses": self.range_poses,
            "aligned": self.alignment is not None,
        }


def run_cosim(config: CosimConfig, stop: threading.Event | None = None,
              on_start: Any = None) -> dict[str, Any]:
    """Run until ``stop`` is set or ``duration_s`` passes; the summary."""
    stop = stop or threading.Event()
    cosim = Cosim(config)
    try:
        cosim.start()
        if on_start is not None:
            on_start(cosim)
        end = math.inf if config.duration_s is None else time.monotonic() + config.duration_s
        while not stop.is_set() and time.monotonic() < end:
            stop.wait(0.2)
            if cosim.pose_count and cosim._last_pose_t is not None and time.monotonic() - cosim._last_pose_t > 5.0:
                cosim.event("state", message="no pose for 5 s: the autopilot is gone")
                break
    finally:
        cosim.stop()
    return cosim.summary()
