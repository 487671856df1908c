"""``uav-oa bench sim``: environment speed on this machine, in one process pinned to one core.

Figures: ``steps_per_s`` (env steps with the 84x84 depth observation, random policy),
``real_time_factor`` (simulated seconds per wall second), ``render_ms`` and ``physics_ms`` per step
(``render_ms`` includes ``d``), ``primitives``; and, measured in the same run as baselines, the
brute-force ray caster (no grid) on the same frames (``render_bruteforce_ms`` and the grid's
``render_speedup``) and the cost of the paper's depth noise (``noise_ms``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.env import UavOAEnv
from sim.noise import degrade_depth
from sim.raycast import render_depth, render_depth_bruteforce
from sim.scene import compile_primitives


@dataclass(frozen=True)
class BenchSimConfig:
    """What ``bench sim`` runs."""

    worlds: tuple[str, ...] = ("Env-1", "Env-6")
    steps: int = 3000
    """Measured env steps per world (after a warm-up)."""
    warmup_steps: int = 50
    seed: int = 0
    pin_core: bool = True
    """Pin the process to one core so the figure is per-process."""


def _pin_one_core() -> int | None:
    if not hasattr(os, "sched_setaffinity"):
        return None
    cores = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cores[0]})
    return cores[0]


@dataclass(frozen=True)
class WorldBench:
    """One world's figures (per env step unless said; ``as_dict`` is its JSON, keys in this order)."""

    steps_per_s: float
    real_time_factor: float
    """Simulated seconds (decision periods) per wall second."""
    render_ms: float
    physics_ms: float
    primitives: int
    episodes: int
    render_grid_ms: float
    """One 84x84 depth frame through the grid, at the last pose."""
    render_bruteforce_ms: float
    """The same frame testing every primitive."""
    render_speedup: float
    noise_ms: float
    """The paper's depth noise on one observation."""

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SimBench:
    """``uav-oa bench sim``: the slowest world's figures at the top, then every world's."""

    steps_per_s: float
    real_time_factor: float
    render_ms: float
    physics_ms: float
    primitives: dict[str, int]
    worlds: dict[str, WorldBench]
    pinned_core: int | None
    decision_period_s: float

    def as_dict(self) -> dict[str, Any]:
        """The JSON object (``worlds`` as each :meth:`WorldBench.as_dict`)."""
        return {"steps_per_s": self.steps_per_s, "real_time_factor": self.real_time_factor,
                "render_ms": self.render_ms, "physics_ms": self.physics_ms, "primitives": self.primitives,
                "worlds": {k: v.as_dict() for k, v in self.worlds.items()}, "pinned_core": self.pinned_core,
                "decision_period_s": self.decision_period_s}


def bench_world(name: str, cfg: BenchSimConfig) -> WorldBench:
    """Measure one world."""
    env = UavOAEnv(name)
    rng = np.random.default_rng(cfg.seed)
    try:
        env.reset(seed=cfg.seed)
        for _ in range(cfg.warmup_steps):
            _o, _r, term, trunc, _i = env.step(int(rng.integers(3)))
            if term or trunc:
                env.reset()
        env.timing.update(physics_s=0.0, render_s=0.0, steps=0)
        episodes = 0
        obs_samples = []
        t0 = time.perf_counter()
        for i in range(cfg.steps):
            obs, _r, term, trunc, _i = env.step(int(rng.integers(3)))
            if i % 100 == 0:
                obs_samples.append(obs)
            if term or trunc:
                env.reset()
                episodes += 1
        wall = time.perf_counter() - t0
        steps = env.timing["steps"]
        dt = env.config.commands.decision_period_s
        # baseline: the same frames rendered without the grid
        static = compile_primitives(env.world.boxes, env.world.cylinders, env.world.spheres)
        cam = env.config.camera.resized(84, 84)
        rays = cam.ray_directions()
        origin, rot = env.camera_pose()
        planes = env.sim.planes
        dyn = env.crowd.primitives
        reps = 200
        t = time.perf_counter()
        for _ in range(reps):
            render_depth(env.grid, dyn, planes, origin, rot, rays, cam.max_depth_m)
        grid_ms = (time.perf_counter() - t) / reps * 1e3
        t = time.perf_counter()
        for _ in range(reps):
            render_depth_bruteforce(static, dyn, planes, origin, rot, rays, cam.max_depth_m)
        brute_ms = (time.perf_counter() - t) / reps * 1e3
        t = time.perf_counter()
        for o in obs_samples:
            degrade_depth(o, rng)
        noise_ms = (time.perf_counter() - t) / max(len(obs_samples), 1) * 1e3
        return WorldBench(
            steps_per_s=steps / wall,
            real_time_factor=steps * dt / wall,
            render_ms=env.timing["render_s"] / steps * 1e3,
            physics_ms=env.timing["physics_s"] / steps * 1e3,
            primitives=env.world.primitive_count,
            episodes=episodes,
            render_grid_ms=grid_ms,
            render_bruteforce_ms=brute_ms,
            render_speedup=brute_ms / grid_ms,
            noise_ms=noise_ms,
        )
    finally:
        env.close()


def run(cfg: BenchSimConfig) -> SimBench:
    """All worlds; a summary with the slowest world's figures at the top level."""
    core = _pin_one_core() if cfg.pin_core else None
    per_world = {}
    for name in cfg.worlds:
        print(f"bench sim: {name} ...", file=sys.stderr)
        per_world[name] = bench_world(name, cfg)
    slowest = min(per_world.values(), key=lambda r: r.steps_per_s)
    return SimBench(
        steps_per_s=slowest.steps_per_s,
        real_time_factor=slowest.real_time_factor,
        render_ms=slowest.render_ms,
        physics_ms=slowest.physics_ms,
        primitives={k: v.primitives for k, v in per_world.items()},
        worlds=per_world,
        pinned_core=core,
        decision_period_s=0.2,
    )


def main(cfg: BenchSimConfig, as_json: bool = False) -> int:
    """Entry point of ``uav-oa bench sim``."""
    result = run(cfg)
    if as_json:
        print(json.dumps(result.as_dict()))
    else:
        for name, r in result.worlds.items():
            print(f"{name}: {r.steps_per_s:.0f} steps/s (x{r.real_time_factor:.0f} real time), "
                  f"render {r.render_ms:.3f} ms, physics {r.physics_ms:.3f} ms, {r.primitives} primitives, "
                  f"grid x{r.render_speedup:.1f} vs brute force, noise {r.noise_ms:.2f} ms")
    return 0
