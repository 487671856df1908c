"""Flight logic shared by simulation, training and real flight.

This package is the single definition of the action contract, the velocity commands sent through
MAVSDK, the camera, the observation, the reward and the flight metrics, so that what is trained is
exactly what flies.
"""

from flight.actions import Action, VelocityCommand
from flight.camera import CameraModel
from flight.commands import CommandConfig, action_to_command
from flight.observation import History, ObservationConfig, depth_to_observation
from flight.reward import COLLISION_REWARD, DRONE_RADIUS_M, SIGMA_M, is_collision, step_reward

__all__ = [
    "COLLISION_REWARD",
    "DRONE_RADIUS_M",
    "SIGMA_M",
    "Action",
    "CameraModel",
    "CommandConfig",
    "History",
    "ObservationConfig",
    "VelocityCommand",
    "action_to_command",
    "depth_to_observation",
    "is_collision",
    "step_reward",
]
