"""Simulated world for software-in-the-loop: scene, dynamics, cameras, worlds and the gym env.

Importing :mod:`sim` registers the gymnasium ids ``UavOA/Train-01-v0`` .. ``UavOA/Train-12-v0``,
``UavOA/Env-1-v0`` .. ``UavOA/Env-6-v0``, ``UavOA/Hallway-v0``, ``UavOA/Depth-NN-v0``,
``UavOA/Shift-NN-v0`` and ``UavOA/World-v0`` (``world=PATH`` opens any world file).
"""

from sim.registration import env_id, register_envs

ENV_IDS = register_envs()

__all__ = ["ENV_IDS", "env_id", "register_envs"]
