"""``uav-oa bench depth``: generator speed on this CPU against the paper-size reference, same run.

Keys of :func:`bench_depth`: ``fps`` (our generator, batch 1, ``torch.inference_mode``, eval mode,
network only), ``reference_fps`` (pix2pix ``unet_256`` with 64 filters, random weights, the same
way), ``ratio`` (``fps / reference_fps``), ``input_hw``, ``threads``, ``end_to_end_fps`` (a 320x240
camera frame through :meth:`DepthEstimator.predict`: resize, network, resize back), ``params``,
``reference_params``, ``checkpoint`` (the weights measured, None for a random default generator),
and ``delta1`` (of that checkpoint on views of Env-1..6, the first ``views_per_world`` views of each
world of the exported ``test`` split, rendered on the fly; None without a checkpoint) with
``delta1_views``. Goal of the issue: >= 60 FPS on 2 cores, >= 10x the reference, delta1 >= 0.9.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.depth.networks import UNetGenerator, build_generator, build_reference_generator, parameter_count


def measure_fps(gen: UNetGenerator, seconds: float, min_iters: int = 10) -> float:
    gen.eval()
    s = gen.config.input_size
    x = torch.rand((1, 3, s, s)) * 2.0 - 1.0
    with torch.inference_mode():
        for _ in range(3):
            gen(x)
        n, t0 = 0, time.perf_counter()
        while n < min_iters or time.perf_counter() - t0 < seconds:
            gen(x)
            n += 1
        return n / (time.perf_counter() - t0)


def env_views_delta1(estimator: Any, views_per_world: int = 50, seed: int = 0) -> tuple[float, int]:
    """delta1 of an estimator on the first views of each test world (the ``test`` split's views)."""
    from models.depth.dataset import TEST_WORLDS, view_rng, world_views
    from models.depth.metrics import MetricAccumulator

    cfg = estimator.generator.config
    acc = MetricAccumulator(cfg.min_depth_m, cfg.max_depth_m)
    n = 0
    for wi, name in enumerate(TEST_WORLDS):
        rng = view_rng(seed, "test", wi)
        for view in world_views(name, views_per_world, rng, cfg.input_size):
            acc.add(estimator.predict_net(view.rgb), view.depth_m)
            n += 1
    return acc.result().delta1, n


def bench_depth(
    checkpoint: str | Path | None = None,
    threads: int = 2,
    seconds: float = 3.0,
    views_per_world: int = 50,
    seed: int = 0,
) -> dict[str, Any]:
    """Measure (see the module docstring). ``checkpoint=None`` uses the shipped weights if present."""
    from models.depth.estimator import DepthEstimator, default_weights_path

    old_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        path = Path(checkpoint) if checkpoint is not None else default_weights_path()
        est = DepthEstimator.load(path) if (checkpoint is not None or path.is_file()) else None
        gen = est.generator if est is not None else build_generator()
        fps = measure_fps(gen, seconds)
        ref = build_reference_generator()
        ref_fps = measure_fps(ref, seconds, min_iters=5)
        e2e = None
        if est is not None:
            frame = np.random.default_rng(0).integers(0, 256, (est.camera.height, est.camera.width, 3), dtype=np.uint8)
            for _ in range(3):
                est.predict(frame)
            n, t0 = 0, time.perf_counter()
            while n < 10 or time.perf_counter() - t0 < seconds:
                est.predict(frame)
                n += 1
            e2e = n / (time.perf_counter() - t0)
        delta1, n_views = (None, 0)
        if est is not None and views_per_world > 0:
            delta1, n_views = env_views_delta1(est, views_per_world, seed)
        s = gen.config.input_size
        return {
            "fps": fps,
            "reference_fps": ref_fps,
            "ratio": fps / ref_fps,
            "input_hw": [s, s],
            "threads": threads,
            "end_to_end_fps": e2e,
            "params": parameter_count(gen),
            "reference_params": parameter_count(ref),
            "reference": "pix2pix unet_256, 64 filters, random weights",
            "checkpoint": str(path) if est is not None else None,
            "delta1": delta1,
            "delta1_views": n_views,
        }
    finally:
        torch.set_num_threads(old_threads)


def main(checkpoint: str | None = None, threads: int = 2, seconds: float = 3.0, views_per_world: int = 50,
         as_json: bool = False) -> int:
    """Entry point of ``uav-oa bench depth``."""
    result = bench_depth(checkpoint, threads, seconds, views_per_world)
    if as_json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    if result["checkpoint"] is None:
        print("no depth checkpoint: random default generator timed, delta1 is null", file=sys.stderr)
    return 0
