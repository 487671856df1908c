"""The gymnasium environment: one drone, one world, the paper's actions, observation and reward.

One step is one decision (``CommandConfig.decision_period_s``, 0.2 s): the action becomes a
:class:`flight.VelocityCommand` through :func:`flight.action_to_command` (the same mapping the
plugin flies), people walk, JSBSim integrates the quadrotor under its cascaded controller, then the
ray caster measures ``d`` (nearest obstacle surface from the drone's centre) and renders the next
84x84 depth observation. Collision is ``d <= 0.292 m``: reward -10 and the episode ends. Episodes
are truncated after 1000 steps. In the energy hallway reaching the goal also ends the episode.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces

from flight.actions import Action, VelocityCommand
from flight.camera import CameraModel
from flight.commands import CommandConfig, action_to_command
from flight.observation import ObservationConfig, depth_to_observation
from flight.reward import DRONE_RADIUS_M, MAX_EPISODE_STEPS, is_collision, step_reward
from sim.dynamics import DynamicsConfig, VehicleState
from sim.errors import SimError
from sim.humans import Crowd
from sim.raycast import SceneGrid
from sim.scene import World
from sim.simworld import SimulatedWorld
from sim.worlds.catalog import resolve_world

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an environment apart from the world."""

    commands: CommandConfig = field(default_factory=CommandConfig)
    """Action -> command mapping, decision period and avoidance altitude."""
    camera: CameraModel = field(default_factory=CameraModel)
    """The drone's camera; the observation is rendered from it at 84x84."""
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    """Depth -> observation scaling."""
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    """JSBSim rate and controller limits."""
    max_episode_steps: int = MAX_EPISODE_STEPS
    """Truncation (paper: 1000)."""
    rgb_size: tuple[int, int] | None = None
    """(width, height) of an RGB image added to the observation (Dict space); None = depth only."""
    spawn_clearance_m: float = 1.0
    """Smallest ``d`` accepted for a random spawn pose."""
    spawn_attempts: int = 2000
    """Random spawn poses tried before giving up."""


class UavOAEnv(gym.Env[Any, np.int64]):
    """Monocular-camera obstacle avoidance in one world (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}  # noqa: RUF012 (gymnasium declares it so)

    def __init__(
        self,
        world: str | Path | World = "Env-1",
        config: EnvConfig | None = None,
        render_mode: str | None = None,
    ) -> None:
        self.config = config or EnvConfig()
        self.world = resolve_world(world)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        cfg = self.config
        n = cfg.observation.size
        depth_space = spaces.Box(0.0, 1.0, shape=(n, n), dtype=np.float32)
        if cfg.rgb_size is None:
            self.observation_space: spaces.Space[Any] = depth_space
        else:
            w, h = cfg.rgb_size
            self.observation_space = spaces.Dict(
                {"depth": depth_space, "rgb": spaces.Box(0, 255, shape=(h, w, 3), dtype=np.uint8)}
            )
        self.action_space: spaces.Space[np.int64] = spaces.Discrete(3)

        self.sim = SimulatedWorld(self.world, cfg.camera, cfg.dynamics)
        """The simulated world (scene, people, quadrotor, camera) this environment steps."""
        self._rgb_size = cfg.rgb_size
        self._steps = 0
        self._distance_travelled = 0.0
        self._energy_at_reset = 0.0
        self._state: VehicleState | None = None
        self._last_d = math.inf
        self.timing = {"physics_s": 0.0, "render_s": 0.0, "steps": 0}
        """Accumulated wall time of physics (people + JSBSim) and rendering, for ``uav-oa bench sim``."""

    # ---- gymnasium API ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        pose = None if options is None else options.get("pose")
        self.sim.reset_people(self.np_random)
        x, y, yaw = _parse_pose(pose) if pose is not None else self._random_spawn()
        self._state = self.sim.place_drone((x, y, yaw), self.config.commands.altitude_m)
        self._energy_at_reset = self._state.energy_wh
        self._steps = 0
        self._distance_travelled = 0.0
        self._last_d = self.distance_to_obstacle(self._state.position)
        return self._observe(), self._info(collision=False, command=VelocityCommand.zero())

    def step(self, action: np.int64 | int) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._state is None:
            raise SimError("step() called before reset()")
        if not self.action_space.contains(np.int64(action)):
            raise ValueError(f"action must be 0 (STRAIGHT), 1 (LEFT) or 2 (RIGHT), got {action!r}")
        act = Action(int(action))
        cfg = self.config
        dt = cfg.commands.decision_period_s
        before = self._state.position
        command = action_to_command(act, before[2], cfg.commands)
        t0 = time.perf_counter()
        self._state = self.sim.advance(command, dt, self.np_random)
        t1 = time.perf_counter()
        after = self._state.position
        self._distance_travelled += math.hypot(after[0] - before[0], after[1] - before[1])
        self._steps += 1
        d = self.distance_to_obstacle(after)
        self._last_d = d
        collision = is_collision(d, DRONE_RADIUS_M)
        reward = step_reward(act, d)
        goal = self.world.goal
        reached = goal is not None and math.hypot(after[0] - goal.x, after[1] - goal.y) <= goal.radius_m
        terminated = collision or reached
        truncated = (not terminated) and self._steps >= cfg.max_episode_steps
        info = self._info(collision=collision, command=command)
        info["goal_reached"] = bool(reached)
        obs = self._observe()
        self.timing["physics_s"] += t1 - t0
        self.timing["render_s"] += time.perf_counter() - t1
        self.timing["steps"] += 1
        return obs, float(reward), bool(terminated), bool(truncated), info

    def render(self) -> npt.NDArray[np.uint8] | None:
        """The camera's RGB view (160x120) for ``render_mode="rgb_array"``."""
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        rgb, _ = self.sim.rgbd(160, 120)
        return rgb

    def close(self) -> None:
        self.sim.close()
        super().close()

    # ---- helpers ------------------------------------------------------------------------------
    @property
    def vehicle_state(self) -> VehicleState:
        """The full JSBSim vehicle state after the last reset/step."""
        if self._state is None:
            raise SimError("the environment has not been reset")
        return self._state

    @property
    def crowd(self) -> Crowd:
        """The world's walking people."""
        return self.sim.crowd

    @property
    def grid(self) -> SceneGrid:
        """The static scene as the ray caster sees it."""
        return self.sim.grid

    def camera_pose(self) -> tuple[FloatArray, FloatArray]:
        """Camera origin and camera-to-world rotation at the current vehicle state."""
        return self.sim.camera_pose(self.vehicle_state)

    def render_camera(self, width: int, height: int) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
        """RGB (H, W, 3) and metric depth (H, W) from the drone's camera at any resolution."""
        return self.sim.rgbd(width, height)

    def distance_to_obstacle(self, point: npt.ArrayLike) -> float:
        """``d`` at any point: nearest obstacle surface, walls and people included, floor excluded."""
        return self.sim.distance_to_obstacle(point)

    def _observe(self) -> Any:
        n = self.config.observation.size
        obs = depth_to_observation(self.sim.depth(n, n), self.config.observation)
        if self._rgb_size is None:
            return obs
        rgb, _ = self.sim.rgbd(*self._rgb_size)
        return {"depth": obs, "rgb": rgb}

    def _info(self, *, collision: bool, command: VelocityCommand) -> dict[str, Any]:
        s = self.vehicle_state
        return {
            "position": np.asarray(s.position, dtype=np.float64).copy(),
            "yaw": float(s.yaw),
            "distance_to_obstacle": float(self._last_d),
            "collision": bool(collision),
            "energy_wh": float(s.energy_wh - self._energy_at_reset),
            "distance_travelled_m": float(self._distance_travelled),
            "steps": self._steps,
            "command": command,
            "time_s": float(s.time_s),
        }

    def _random_spawn(self) -> tuple[float, float, float]:
        region = self.world.spawn
        z = self.config.commands.altitude_m
        for _ in range(self.config.spawn_attempts):
            x = float(self.np_random.uniform(*region.x))
            y = float(self.np_random.uniform(*region.y))
            if self.distance_to_obstacle((x, y, z)) >= self.config.spawn_clearance_m:
                yaw = float(self.np_random.uniform(*region.yaw))
                return x, y, yaw
        raise SimError(
            f"world {self.world.name!r}: no spawn point with {self.config.spawn_clearance_m} m clearance "
            f"found in region x={region.x}, y={region.y} after {self.config.spawn_attempts} tries"
        )


def _parse_pose(pose: Any) -> tuple[float, float, float]:
    try:
        x, y, yaw = (float(v) for v in pose)
    except (TypeError, ValueError) as err:
        raise ValueError(f"options['pose'] must be (x, y, yaw) in metres and radians, got {pose!r}") from err
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise ValueError(f"options['pose'] must be finite, got {pose!r}")
    return x, y, yaw

