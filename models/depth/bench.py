"""``uav-oa bench depth``: generator speed on this CPU against the paper-size reference, same run.

Keys of :func:`bench_depth`: ``fps`` (our generator, batch 1, eval mode, network only, run by
``backend``: ONNX Runtime, what the plugin runs), ``reference_fps`` (pix2pix ``unet_256`` with 64
filters, random weights, the same way), ``ratio`` (``fps / reference_fps``: the two architectures on
the same runtime), ``torch_fps`` / ``reference_torch_fps`` / ``torch_ratio`` (the same two networks
under ``torch.inference_mode``, eager), ``backend_speedup`` (``fps / torch_fps``), ``input_hw``,
``threads``, ``end_to_end_fps`` (a 320x240 camera frame through :meth:`DepthEstimator.predict`:
resize, network, resize back), ``params``, ``reference_params``, ``checkpoint`` (the weights
measured, None for a random default generator), and ``delta1`` (of that checkpoint on views of
Env-1..6, the first ``views_per_world`` views of each world of the exported ``test`` split, rendered
on the fly; None without a checkpoint) with ``delta1_views``. The four rates are measured in
alternating rounds (ours, reference, each backend), so a busy host slows them all alike. Goal of the
issue: >= 60 FPS on 2 cores, >= 10x the reference, delta1 >= 0.9.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from models.depth.dataset import TEST_WORLDS
from models.depth.estimator import DepthEstimator, default_weights_path
from models.depth.metrics import MetricAccumulator
from models.depth.networks import UNetGenerator, build_generator, build_reference_generator, parameter_count
from models.depth.views import view_rng, world_views
from models.onnx_runtime import OnnxModule

Runner = Callable[[], object]


def torch_runner(gen: UNetGenerator) -> Runner:
    """One batch-1 forward of ``gen`` under ``torch.inference_mode``."""
    gen.eval()
    s = gen.config.input_size
    x = torch.rand((1, 3, s, s)) * 2.0 - 1.0

    def run() -> object:
        with torch.inference_mode():
            return gen(x)

    return run


def onnx_runner(gen: UNetGenerator, threads: int) -> Runner:
    """One batch-1 forward of ``gen`` traced into an ONNX Runtime session."""
    s = gen.config.input_size
    x = torch.rand((1, 3, s, s)) * 2.0 - 1.0
    module = OnnxModule(gen.eval(), [x], threads, what="generator")
    xn = x.numpy()
    return lambda: module(xn)


def measure_fps(gen: UNetGenerator, seconds: float, min_iters: int = 10) -> float:
    """Batch-1 forwards per second of ``gen`` in torch (eager)."""
    return _rate(torch_runner(gen), seconds, min_iters)


def _rate(run: Runner, seconds: float, min_iters: int) -> float:
    for _ in range(3):
        run()
    n, t0 = 0, time.perf_counter()
    while n < min_iters or time.perf_counter() - t0 < seconds:
        run()
        n += 1
    return n / (time.perf_counter() - t0)


def alternating_rates(runners: dict[str, Runner], seconds: float, rounds: int = 3,
                      min_iters: int = 5) -> dict[str, float]:
    """Each runner's calls per second, timed in ``rounds`` alternating rounds of ``seconds / rounds``
    each; the median round per runner."""
    rates: dict[str, list[float]] = {k: [] for k in runners}
    for _ in range(rounds):
        for k, run in runners.items():
            rates[k].append(_rate(run, seconds / rounds, min_iters))
    return {k: float(np.median(v)) for k, v in rates.items()}


def env_views_delta1(estimator: Any, views_per_world: int = 50, seed: int = 0) -> tuple[float, int]:
    """delta1 of an estimator on the first views of each test world (the ``test`` split's views)."""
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
    old_threads = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        path = Path(checkpoint) if checkpoint is not None else default_weights_path()
        est = DepthEstimator.load(path) if (checkpoint is not None or path.is_file()) else None
        gen = est.generator if est is not None else build_generator()
        ref = build_reference_generator()
        rates = alternating_rates({
            "fps": onnx_runner(gen, threads),
            "reference_fps": onnx_runner(ref, threads),
            "torch_fps": torch_runner(gen),
            "reference_torch_fps": torch_runner(ref),
        }, seconds)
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
            **rates,
            "ratio": rates["fps"] / rates["reference_fps"],
            "torch_ratio": rates["torch_fps"] / rates["reference_torch_fps"],
            "backend_speedup": rates["fps"] / rates["torch_fps"],
            "backend": "onnxruntime",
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
