"""Camera frames for the in-process benchmarks (``bench pipeline``, ``bench live``, the soak): rendered by the
simulator along random-policy flights, so every benchmark measures the same kind of input."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from sim.env import UavOAEnv


def render_frames(world: str, count: int, camera: CameraModel, seed: int = 0) -> list[npt.NDArray[np.uint8]]:
    """``count`` camera frames of ``world`` along random-policy flights (people walking), at the camera's size."""
    env = UavOAEnv(world)
    rng = np.random.default_rng(seed)
    frames: list[npt.NDArray[np.uint8]] = []
    try:
        env.reset(seed=seed)
        while len(frames) < count:
            frames.append(env.render_camera(camera.width, camera.height)[0])
            _obs, _r, terminated, truncated, _info = env.step(int(rng.integers(3)))
            if terminated or truncated:
                env.reset()
    finally:
        env.close()
    return frames


__all__ = ["render_frames"]
