"""The ray caster's speed: ms per frame of :mod:`sim.raycast` in a random room, grid against brute force
(``python -m sim.raycast_bench [primitives] [people]``)."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np

from flight.camera import CameraModel
from sim.raycast import build_grid, render_depth, render_depth_bruteforce, render_rgbd
from sim.raycast_kernel import FloatArray
from sim.scene import (
    N_COLS,
    Box,
    Cylinder,
    Human,
    Material,
    Sphere,
    Texture,
    World,
    compile_primitives,
    cylinder_row,
    light_array,
    planes_array,
    sphere_row,
)


def _benchmark_world(n_prims: int, seed: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A ~20 x 20 m room: four walls plus random boxes/cylinders/spheres (static, planes, light)."""
    rng = np.random.default_rng(seed)
    tex = [t for t in Texture]
    boxes = [
        Box((0.0, 10.0, 1.5), (20.4, 0.2, 3.0), 0.0, Material((0.7, 0.6, 0.5), Texture.BRICK, 0.6)),
        Box((0.0, -10.0, 1.5), (20.4, 0.2, 3.0), 0.0, Material((0.6, 0.7, 0.5), Texture.STRIPES, 0.5)),
        Box((10.0, 0.0, 1.5), (0.2, 20.4, 3.0), 0.0, Material((0.5, 0.6, 0.7), Texture.NOISE, 0.8)),
        Box((-10.0, 0.0, 1.5), (0.2, 20.4, 3.0), 0.0, Material((0.7, 0.7, 0.6), Texture.CHECKER, 0.5)),
    ]
    cyls: list[Cylinder] = []
    sphs: list[Sphere] = []
    for _ in range(n_prims - len(boxes)):
        x, y = rng.uniform(-9.0, 9.0, size=2)
        col = rng.uniform(0.2, 0.9, 3)
        m = Material(
            (float(col[0]), float(col[1]), float(col[2])),
            tex[int(rng.integers(len(tex)))],
            float(rng.uniform(0.2, 1.0)),
        )
        u = rng.uniform()
        if u < 0.6:
            size = (float(rng.uniform(0.3, 2.0)), float(rng.uniform(0.3, 2.0)), float(rng.uniform(0.3, 2.5)))
            boxes.append(Box((x, y, size[2] / 2), size, float(rng.uniform(0, 180)), m))
        elif u < 0.85:
            r = float(rng.uniform(0.05, 0.4))
            cyls.append(Cylinder((x, y), r, 0.0, float(rng.uniform(0.5, 3.0)), m))
        else:
            r = float(rng.uniform(0.1, 0.5))
            sphs.append(Sphere((x, y, float(rng.uniform(0.3, 2.5))), r, m))
    world = World("bench", tuple(boxes), tuple(cyls), tuple(sphs))
    return compile_primitives(world.boxes, world.cylinders, world.spheres), planes_array(world), light_array(world)


def benchmark(n_prims: int = 80, people: int = 0, frames: int = 200, seed: int = 0) -> dict[str, float]:
    """ms per frame after JIT: 84x84 depth (grid and brute force) and 320x240 RGB-D.

    Each figure is the best of five batches (the CPUs are shared), over 16 random level poses in
    the room of :func:`_benchmark_world`, with ``people`` walkers (two dynamic rows each).
    """
    static, planes, light = _benchmark_world(n_prims, seed)
    grid = build_grid(static)
    rng = np.random.default_rng(seed + 1)
    rows = [np.stack([cylinder_row(b), sphere_row(h)]) for b, h in
            (Human((0.0, 0.0)).primitives_at(*rng.uniform(-9.0, 9.0, 2)) for _ in range(people))]  # fmt: skip
    dyn = np.concatenate(rows) if rows else np.zeros((0, N_COLS))
    cam84 = CameraModel().resized(84, 84)
    rays84 = cam84.ray_directions()
    rays_full = CameraModel().ray_directions()
    poses = [
        cam84.pose_in_world(
            np.array([*rng.uniform(-8.0, 8.0, 2), rng.uniform(0.5, 2.5)]), 0.0, 0.0, rng.uniform(-math.pi, math.pi)
        )
        for _ in range(16)
    ]

    def timed(fn: Callable[[FloatArray, FloatArray], object], n: int) -> float:
        fn(*poses[0])
        per_batch = max(n // 5, 1)
        best = math.inf
        for _ in range(5):
            t0 = time.perf_counter()
            for i in range(per_batch):
                fn(*poses[i % len(poses)])
            best = min(best, (time.perf_counter() - t0) / per_batch * 1e3)
        return best

    out = {
        "depth84_grid_ms": timed(lambda o, r: render_depth(grid, dyn, planes, o, r, rays84, 10.0), frames),
        "depth84_brute_ms": timed(
            lambda o, r: render_depth_bruteforce(static, dyn, planes, o, r, rays84, 10.0), max(frames // 4, 5)
        ),
        "rgbd320x240_ms": timed(
            lambda o, r: render_rgbd(grid, dyn, planes, light, o, r, rays_full, 10.0), max(frames // 10, 5)
        ),
    }
    out["speedup"] = out["depth84_brute_ms"] / out["depth84_grid_ms"]
    return out


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 80
    walkers = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    for key, val in benchmark(n, walkers).items():
        print(f"{key}: {val:.3f}")
