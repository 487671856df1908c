"""What defines one SITL vehicle: :class:`SitlConfig`, checked when it is made (a bad value is a ConfigError).

The vehicle that flies it is :class:`sim.sitl.vehicle.SitlVehicle` (which re-exports this class).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from flight.camera import CameraModel
from flight.errors import ConfigError
from sim.battery import BatteryConfig
from sim.dynamics import DynamicsConfig
from sim.scene import World
from sim.sitl.estimator import EstimatorConfig
from sim.sitl.params import ParamStore
from sim.sitl.px4 import CommanderConfig
from sim.sitl.streams import API_LINK_RATES_HZ, GCS_LINK_RATES_HZ, MAX_STREAM_RATE_HZ, STREAM_IDS

__all__ = ["ON_COLLISION", "SitlConfig"]

ON_COLLISION = ("crash", "respawn")
"""What a collision does (:attr:`SitlConfig.on_collision`)."""


@dataclass(frozen=True)
class SitlConfig:
    """Everything that defines one SITL vehicle.  Ports: see :mod:`sim.sitl.links`."""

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
    """Parameter values at start (name, value), over the defaults of :data:`sim.sitl.params.PARAMS`."""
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
                if name not in STREAM_IDS:
                    raise ConfigError(f"unknown stream {name!r}; known: {sorted(STREAM_IDS)}")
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
