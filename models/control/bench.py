"""``uav-oa bench control``: inference rate (batch 1, incremental) and update rate of each network.

Measured in one run, with baselines from the same run so the speed-ups are ratios:

* ``inference_hz[name]``: :meth:`IncrementalPolicy.step` calls per second (one new 84x84 frame each,
  batch 1, float32) the way the plugin and ``uav-oa eval`` run it: on a CPU with the whole step as one ONNX
  Runtime call (``backend`` says which; torch on a GPU). ``inference_hz_torch[name]``: the same step all in
  PyTorch eager, as the trainer's rollouts run it; ``baseline.darqn_onnxruntime_speedup`` is the ratio.
  ``inference_hz_int8[name]``: torch with the encoder's big layer in int8 (:mod:`models.control.quantize`,
  CPU only); ``baseline.darqn_int8_speedup`` is its ratio to ``inference_hz_torch``. All three are timed
  in alternating rounds so they see the same machine. ``baseline.darqn_full_window_hz``: the naive
  alternative, DARQN's full forward over the L = 10 frame window at every step (10 encoder passes, torch);
  ``darqn_incremental_speedup`` is ``inference_hz_torch`` over it.
* ``updates_per_s[name]``: :meth:`Learner.update` calls per second with the default TrainConfig
  (32 TD targets; recurrent nets as 8 sequences of 4 targets, 14 frames each), replay sampling included;
  ``baseline.darqn_naive_updates_per_s``: 32 independent windows of L + 1 frames (352 frames) per update.

Each rate is the best of ``rounds`` timed rounds (the machine's cores are shared, so the best round is the
least disturbed one); the medians are reported beside them.

Threads: batch-1 inference runs with ``inference_threads`` (default 1) PyTorch threads. At batch 1 a second
thread buys ~10-15 % on an idle machine, but when another process competes for the 2 cores, OpenMP's
barriers make a 2-thread batch-1 step up to ~50x slower (seen here: DQN 1,400 Hz on 1 thread, 29 Hz median
on 2 threads), so the flying policy should use one thread. Updates run with ``update_threads`` (default:
PyTorch's default, the number of cores). The previous thread count is restored afterwards.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from models.control.incremental import IncrementalPolicy
from models.control.learner import Learner
from models.control.networks import NETWORKS, count_parameters, make_network
from models.control.quantize import int8_supported, quantize_for_inference
from models.control.replay import ReplayBuffer, ReplayConfig
from models.control.train_config import TrainConfig, resolve_device


def _rates(fn: Callable[[int], object], calls: int, rounds: int, sync: Callable[[], None]) -> tuple[float, float]:
    """(best, median) calls per second of ``fn(i)`` over ``rounds`` rounds of ``calls`` calls."""
    rates = []
    for _ in range(rounds):
        sync()
        t0 = time.perf_counter()
        for i in range(calls):
            fn(i)
        sync()
        rates.append(calls / (time.perf_counter() - t0))
    return max(rates), statistics.median(rates)


def _filled_replay(obs_size: int, frames: int, rng: np.random.Generator) -> ReplayBuffer:
    replay = ReplayBuffer(ReplayConfig(capacity=frames + 64, frame_shape=(obs_size, obs_size)))
    episode_len = 50
    while replay.written < frames:
        replay.start_episode(rng.random((obs_size, obs_size), dtype=np.float32))
        for t in range(episode_len):
            done = t == episode_len - 1
            replay.add(int(rng.integers(3)), float(rng.normal()), done, False,
                       rng.random((obs_size, obs_size), dtype=np.float32))
    return replay


def bench_control(
    *,
    steps: int = 300,
    rounds: int = 5,
    updates: int = 8,
    device: str = "cpu",
    seed: int = 0,
    inference_threads: int = 1,
    update_threads: int | None = None,
) -> dict[str, Any]:
    """Run the benchmark (see the module docstring); returns a JSON-ready dict."""
    previous = torch.get_num_threads()
    try:
        return _bench(steps, rounds, updates, device, seed, inference_threads, update_threads or previous)
    finally:
        torch.set_num_threads(previous)


def _bench(
    steps: int, rounds: int, updates: int, device: str, seed: int, inference_threads: int, update_threads: int
) -> dict[str, Any]:
    dev = resolve_device(device)
    torch.set_num_threads(inference_threads)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    frames = torch.rand(64, 84, 84, device=dev) * 0.97 + 0.03
    inference: dict[str, float] = {}
    inference_median: dict[str, float] = {}
    eager: dict[str, float] = {}
    eager_median: dict[str, float] = {}
    int8: dict[str, float] = {}
    int8_median: dict[str, float] = {}
    with_int8 = dev.type == "cpu" and int8_supported()
    backend = "onnxruntime" if dev.type == "cpu" else "torch"
    params: dict[str, int] = {}
    for name in NETWORKS:
        net = make_network(name).to(dev).eval()
        params[name] = count_parameters(net)
        policies = {"fp32": IncrementalPolicy(net)}
        if backend == "onnxruntime":
            policies["onnxruntime"] = IncrementalPolicy(net, backend="onnxruntime")
        if with_int8:
            policies["int8"] = IncrementalPolicy(quantize_for_inference(net))
        rates: dict[str, list[float]] = {k: [] for k in policies}
        for policy in policies.values():
            for i in range(30):
                policy.step(frames[i % 64])
        for _ in range(rounds):  # alternate, so a burst of load on the shared host hits both alike
            for kind, policy in policies.items():
                def step(i: int, p: IncrementalPolicy = policy) -> object:
                    return p.step(frames[i % 64])

                rates[kind].append(_rates(step, steps, 1, sync)[0])  # one round: its rate
        eager[name], eager_median[name] = max(rates["fp32"]), statistics.median(rates["fp32"])
        inference[name], inference_median[name] = max(rates[backend]), statistics.median(rates[backend])
        if with_int8:
            int8[name], int8_median[name] = max(rates["int8"]), statistics.median(rates["int8"])

    darqn = make_network("darqn").to(dev).eval()
    window = torch.rand(1, darqn.window, 84, 84, device=dev)
    mask = torch.ones(1, darqn.window, dtype=torch.bool, device=dev)

    def full(_: int) -> object:
        with torch.inference_mode():
            return darqn(window, mask)

    full(0)
    full_hz, full_median = _rates(full, max(steps // 3, 10), rounds, sync)

    torch.set_num_threads(update_threads)
    replay = _filled_replay(84, 3_000, rng)
    upd: dict[str, float] = {}
    upd_median: dict[str, float] = {}

    def update_rate(name: str, config: TrainConfig) -> tuple[float, float]:
        learner = Learner(make_network(name), config, dev)
        for _ in range(2):
            learner.update(learner.sample(replay, rng))
        return _rates(lambda _: learner.update(learner.sample(replay, rng)), updates, max(rounds // 2, 1), sync)

    base = TrainConfig(device=str(dev), progress=False)
    for name in NETWORKS:
        upd[name], upd_median[name] = update_rate(name, dataclasses.replace(base, algo=name))
    naive, naive_median = update_rate("darqn", dataclasses.replace(base, algo="darqn", seq_targets=1))
    return {
        "inference_hz": {k: round(v, 1) for k, v in inference.items()},
        "updates_per_s": {k: round(v, 2) for k, v in upd.items()},
        "inference_hz_median": {k: round(v, 1) for k, v in inference_median.items()},
        "backend": backend,
        "inference_hz_torch": {k: round(v, 1) for k, v in eager.items()},
        "inference_hz_torch_median": {k: round(v, 1) for k, v in eager_median.items()},
        "inference_hz_int8": {k: round(v, 1) for k, v in int8.items()},
        "inference_hz_int8_median": {k: round(v, 1) for k, v in int8_median.items()},
        "updates_per_s_median": {k: round(v, 2) for k, v in upd_median.items()},
        "baseline": {
            "darqn_full_window_hz": round(full_hz, 1),
            "darqn_full_window_hz_median": round(full_median, 1),
            "darqn_incremental_speedup": round(eager["darqn"] / full_hz, 2),
            "darqn_onnxruntime_speedup": round(inference["darqn"] / eager["darqn"], 2),
            "darqn_int8_speedup": round(int8["darqn"] / eager["darqn"], 2) if with_int8 else None,
            "darqn_naive_updates_per_s": round(naive, 2),
            "darqn_naive_updates_per_s_median": round(naive_median, 2),
            "darqn_amortised_update_speedup": round(upd["darqn"] / naive, 2),
        },
        "parameters": params,
        "batch_size": base.batch_size,
        "seq_targets": base.seq_targets,
        "device": str(dev),
        "inference_threads": inference_threads,
        "update_threads": update_threads,
        "rounds": rounds,
    }
