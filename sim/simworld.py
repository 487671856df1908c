"""One simulated drone in one world: the part the gym environment and the SITL vehicle share.

It owns the static scene (ray-caster grid), the walking people, the JSBSim quadrotor and the
camera, and answers the two questions both users ask every step: where is the nearest obstacle
(``d``), and what does the camera see.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from flight.actions import VelocityCommand
from flight.camera import CameraModel
from sim.dynamics import DynamicsConfig, QuadrotorDynamics, VehicleState
from sim.humans import Crowd
from sim.raycast import SceneGrid, build_grid, nearest_obstacle_distance, render_depth, render_rgbd
from sim.scene import World, compile_primitives, light_array, planes_array

FloatArray = npt.NDArray[np.float64]


class SimulatedWorld:
    """World + people + quadrotor + camera. A context manager: ``close()`` releases JSBSim."""

    def __init__(
        self,
        world: World,
        camera: CameraModel | None = None,
        dynamics: DynamicsConfig | None = None,
        people_height_m: float = 1.2,
    ) -> None:
        self.world = world
        self.camera = camera or CameraModel()
        self.grid: SceneGrid = build_grid(compile_primitives(world.boxes, world.cylinders, world.spheres))
        self.planes = planes_array(world)
        self.light = light_array(world)
        no_dynamic = compile_primitives()
        self.crowd = Crowd(
            world.humans,
            lambda x, y: nearest_obstacle_distance(self.grid, no_dynamic, np.array([x, y, people_height_m])),
            world.bounds(),
        )
        self.dynamics = QuadrotorDynamics(dynamics or DynamicsConfig())
        self._rays: dict[tuple[int, int], FloatArray] = {}

    def __enter__(self) -> SimulatedWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release JSBSim (idempotent)."""
        self.dynamics.close()

    # ---- motion -------------------------------------------------------------------------------
    def reset_people(self, rng: np.random.Generator) -> None:
        """People back to their starts, facing random directions."""
        self.crowd.reset(rng)

    def place_drone(self, pose: tuple[float, float, float], altitude_m: float, airborne: bool = True) -> VehicleState:
        """The drone at ``pose`` = (x, y, yaw), hovering at ``altitude_m`` at rest (or landed, motors off)."""
        x, y, yaw = pose
        self.dynamics.reset(x, y, altitude_m if airborne else 0.0, yaw, airborne=airborne)
        return self.dynamics.state

    def advance(self, command: VelocityCommand, duration_s: float, rng: np.random.Generator) -> VehicleState:
        """People walk and the quadrotor tracks ``command`` for ``duration_s`` seconds."""
        self.crowd.step(duration_s, rng)
        self.dynamics.step(command, duration_s)
        return self.dynamics.state

    @property
    def state(self) -> VehicleState:
        """The quadrotor's current state."""
        return self.dynamics.state

    # ---- perception ---------------------------------------------------------------------------
    def distance_to_obstacle(self, point: npt.ArrayLike) -> float:
        """``d`` at a point: nearest obstacle surface, people included, floor and ceiling excluded."""
        return nearest_obstacle_distance(self.grid, self.crowd.primitives, np.asarray(point, dtype=np.float64))

    def rays(self, width: int, height: int) -> FloatArray:
        """Cached camera rays at a size (the FOV of :attr:`camera`, any pixel count)."""
        key = (width, height)
        if key not in self._rays:
            self._rays[key] = self.camera.resized(width, height).ray_directions()
        return self._rays[key]

    def camera_pose(self, state: VehicleState | None = None) -> tuple[FloatArray, FloatArray]:
        """Camera origin and camera-to-world rotation for a vehicle state (default: current)."""
        s = state or self.dynamics.state
        return self.camera.pose_in_world(s.position, s.roll, s.pitch, s.yaw)

    def depth(self, width: int, height: int, state: VehicleState | None = None) -> npt.NDArray[np.float32]:
        """(H, W) planar depth (m) from the drone's camera; ``inf`` beyond the sensor's range."""
        origin, rot = self.camera_pose(state)
        return render_depth(
            self.grid, self.crowd.primitives, self.planes, origin, rot, self.rays(width, height),
            self.camera.max_depth_m,
        )

    def rgbd(
        self, width: int, height: int, state: VehicleState | None = None
    ) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
        """(H, W, 3) RGB and (H, W) depth from the drone's camera."""
        origin, rot = self.camera_pose(state)
        return render_rgbd(
            self.grid, self.crowd.primitives, self.planes, self.light, origin, rot, self.rays(width, height),
            self.camera.max_depth_m,
        )
