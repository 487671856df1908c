"""Walking people: a random walk at walking speed that does not avoid the drone.

Each person keeps a heading that drifts randomly (Gaussian turn each step) and picks a new random
heading whenever the next position would bring the body into static geometry or out of the
walkable bounds, as in the paper's cafe ("movement paths are completely random").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.scene import C_AABB_MAX, C_AABB_MIN, C_CENTER, Human, compile_primitives

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class WalkConfig:
    """Random-walk parameters."""

    heading_noise_rad_per_sqrt_s: float = 0.8
    """Standard deviation of the heading drift per sqrt(second)."""
    clearance_m: float = 0.05
    """Gap kept between a body and static geometry."""
    retries: int = 8
    """New headings tried when blocked before standing still for this step."""


class Crowd:
    """The people of one world: positions and headings, and their primitives for the ray caster."""

    def __init__(
        self,
        humans: tuple[Human, ...],
        clearance_fn: Callable[[float, float], float],
        bounds: tuple[float, float, float, float],
        config: WalkConfig | None = None,
    ) -> None:
        """``clearance_fn(x, y)`` is the distance from a point at body height to static geometry."""
        self.humans = humans
        self.config = config or WalkConfig()
        self._clearance = clearance_fn
        self._bounds = bounds
        n = len(humans)
        self.positions = np.zeros((n, 2), dtype=np.float64)
        self.headings = np.zeros(n, dtype=np.float64)
        rows = []
        for h in humans:
            body, head = h.primitives_at(0.0, 0.0)
            rows.append(compile_primitives(cylinders=(body,), spheres=(head,)))
        self._template = np.concatenate(rows) if rows else compile_primitives()
        self._prims = self._template.copy()
        self.reset(np.random.default_rng(0))

    def __len__(self) -> int:
        return len(self.humans)

    def reset(self, rng: np.random.Generator) -> None:
        """Everyone back to their start, facing a random direction."""
        for i, h in enumerate(self.humans):
            self.positions[i] = h.start
            self.headings[i] = rng.uniform(-math.pi, math.pi)
        self._update_prims()

    def step(self, dt_s: float, rng: np.random.Generator) -> None:
        """Advance every person by ``dt_s`` seconds of walking."""
        cfg = self.config
        for i, h in enumerate(self.humans):
            heading = self.headings[i] + rng.normal(0.0, cfg.heading_noise_rad_per_sqrt_s * math.sqrt(dt_s))
            for _attempt in range(cfg.retries + 1):
                nx = self.positions[i, 0] + h.speed_m_s * dt_s * math.cos(heading)
                ny = self.positions[i, 1] + h.speed_m_s * dt_s * math.sin(heading)
                if self._walkable(nx, ny, h):
                    self.positions[i] = (nx, ny)
                    break
                heading = rng.uniform(-math.pi, math.pi)
            self.headings[i] = heading
        self._update_prims()

    def _walkable(self, x: float, y: float, h: Human) -> bool:
        x0, x1, y0, y1 = self._bounds
        r = h.body_radius_m
        if not (x0 + r <= x <= x1 - r and y0 + r <= y <= y1 - r):
            return False
        return self._clearance(x, y) > r + self.config.clearance_m

    def _update_prims(self) -> None:
        # rows were compiled at the origin; a person at (x, y) is the same rows shifted in x and y
        offset = np.repeat(self.positions, 2, axis=0)  # (2N, 2)
        for col in (C_CENTER, C_AABB_MIN, C_AABB_MAX):
            self._prims[:, col : col + 2] = self._template[:, col : col + 2] + offset

    @property
    def primitives(self) -> FloatArray:
        """(2N, N_COLS) compiled rows: body then head of each person (a view; do not modify)."""
        return self._prims
