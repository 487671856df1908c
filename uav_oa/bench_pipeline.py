"""``uav-oa bench pipeline``: frame -> command latency of the plugin's pipeline on this CPU, and over RTP.

Both parts run the plugin's own classes (:mod:`gcs_plugin.pipeline`) with the shipped networks: depth
``models/weights/depth_g.pt`` through :func:`gcs_plugin.fly.make_depth_fn`, control ``models/weights/darqn.pt``
through :func:`gcs_plugin.controllers.make_controller` (both ``.pt`` files traced into ONNX Runtime as they load);
while ``darqn.pt`` is not shipped, a freshly initialised DARQN of the shipped shape stands in (same compute;
``control_weights`` says which).

* In process (``latency_ms_*``, ``stages_ms``, ``perception_hz``): camera frames rendered from a world (Env-6, the
  random policy flying it) are handed one at a time to :meth:`Perception.process` (depth network + observation)
  and :meth:`DecisionLoop.step` (History, controller, action -> :class:`~flight.VelocityCommand` at the gate), with
  no transport and no waiting: the pure compute of frame -> command. ``perception_hz`` is the rate the perception
  stage alone keeps back to back (what its thread can sustain).
* Glass-to-command over RTP (``glass_to_command_ms_*``, ``rtp``): :mod:`sim.stream.stamped`'s sender process renders
  the SITL camera, draws the render time into the frame and streams RTP/H.264 through ffmpeg on loopback; the
  pipeline's real threads take it from :class:`~gcs_plugin.video.FrameSource` (Perception at frame rate,
  DecisionLoop at the trained 0.2 s period). Render -> command therefore includes the wait for the next decision
  tick (up to one period); ``glass_to_perceived_ms_*`` is render -> observation ready, for every frame.

With ``--models DIR`` the in-process part alternates rounds over the same frames between the exported networks in
``DIR`` (ONNX Runtime on the ``.onnx`` files, what ``uav-oa fly`` flies by default) and the in-memory path (the
``.pt`` files traced into ONNX Runtime when they load): the top-level figures and the RTP part are the exports',
``in_memory`` holds the other path's, ``rounds_p50_ms`` each round's median of both.

Baseline, same run and thread count (the machine is shared and noisy): the pix2pix reference generator
(``unet_256``, 64 filters, random weights, batch 1; :mod:`models.depth.bench`'s reference); ``ratios`` divide the
figures by it. Goal of issue 6: p99 <= 30 ms in process, perception >= 30 Hz on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import queue
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from flight.camera import CameraModel
from flight.commands import CommandConfig
from flight.safety import Decision as SafetyDecision
from gcs_plugin.controllers import Controller, Decision, make_controller, shipped_weights
from gcs_plugin.fly import FlyConfig, make_depth_fn
from gcs_plugin.pipeline import CommandGate, DecisionLoop, DecisionRecord, DepthFn, Perceived, Perception
from gcs_plugin.video import Frame, FrameSource
from models.control.checkpoints import export_policy
from models.control.networks import default_config, make_network
from models.depth.bench import measure_fps
from models.depth.networks import build_reference_generator
from models.shipped import DEPTH_NAME
from sim.stream.errors import StreamError
from sim.stream.rtp import find_ffmpeg
from sim.stream.stamped import read_timestamp, stamped_sender, stop_sender
from uav_oa.bench_frames import render_frames
from uav_oa.cli_options import add_bench_pipeline_arguments

UNTRAINED = "untrained (same shape)"


# ---- measuring wrappers ---------------------------------------------------------------------------
class _TimedController:
    """The controller, timing each decision (the control stage)."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.name = inner.name
        self.seconds: list[float] = []

    def reset(self) -> None:
        self.inner.reset()

    def decide(self, frames: npt.NDArray[np.float32], mask: npt.NDArray[np.bool_]) -> Decision:
        t0 = time.perf_counter()
        decision = self.inner.decide(frames, mask)
        self.seconds.append(time.perf_counter() - t0)
        return decision


def _timed_depth(fn: DepthFn, seconds: list[float]) -> DepthFn:
    """``fn``, appending each call's duration to ``seconds`` (the depth stage)."""

    def timed(rgb: npt.NDArray[np.uint8]) -> npt.NDArray[np.float32]:
        t0 = time.perf_counter()
        depth = fn(rgb)
        seconds.append(time.perf_counter() - t0)
        return depth

    return timed


def _summary(seconds: list[float]) -> dict[str, float | None]:
    """p50 / p99 / mean in milliseconds (None without samples)."""
    if not seconds:
        return {"p50": None, "p99": None, "mean": None}
    a = np.asarray(seconds) * 1000.0
    return {"p50": round(float(np.percentile(a, 50)), 3), "p99": round(float(np.percentile(a, 99)), 3),
            "mean": round(float(a.mean()), 3)}


# ---- inputs ---------------------------------------------------------------------------------------
def control_for_bench(checkpoint: Path | None, scratch: Path, seed: int = 0) -> tuple[Controller, str]:
    """The DARQN controller and what weights it has: ``checkpoint``, the shipped file, or an untrained stand-in."""
    path = checkpoint if checkpoint is not None else shipped_weights("darqn")
    if checkpoint is not None or path.exists():
        return make_controller("darqn", path), str(path)

    torch.manual_seed(seed)
    stand_in = scratch / "darqn-untrained.pt"
    export_policy(make_network("darqn", default_config("darqn")), stand_in)
    return make_controller("darqn", stand_in), UNTRAINED


# ---- the two measurements -------------------------------------------------------------------------
def _in_process_samples(
    frames: list[npt.NDArray[np.uint8]], depth_fn: DepthFn, controller: Controller, camera: CameraModel, warmup: int
) -> dict[str, list[float]]:
    """Each frame through Perception.process and DecisionLoop.step: seconds per stage and in all, after ``warmup``."""
    depth_s: list[float] = []
    timed = _TimedController(controller)
    unused = FrameSource("jpeg+udp://127.0.0.1:0")  # never started: frames are fed
    perception = Perception(unused, camera, _timed_depth(depth_fn, depth_s))
    gate = CommandGate(lambda cmd: None)
    gate.set_decision(SafetyDecision.FLY)
    commands = CommandConfig()
    loop = DecisionLoop(perception, timed, gate, lambda: commands.altitude_m, commands)
    loop.controller.reset()
    perception_s: list[float] = []
    step_s: list[float] = []
    total_s: list[float] = []
    for i, rgb in enumerate(frames):
        frame = Frame(rgb, i + 1, None, time.monotonic(), time.time())
        t0 = time.perf_counter()
        perception.feed(frame)
        t1 = time.perf_counter()
        record = loop.step()
        t2 = time.perf_counter()
        assert record is not None and record.sent
        if i >= warmup:
            perception_s.append(t1 - t0)
            step_s.append(t2 - t1)
            total_s.append(record.latency_s)
    n = len(total_s)
    depth, control = depth_s[-n:] if n else [], timed.seconds[-n:] if n else []
    return {"depth": depth, "observation": [p - d for p, d in zip(perception_s, depth, strict=True)],
            "control": control, "history_and_command": [s - c for s, c in zip(step_s, control, strict=True)],
            "total": total_s, "perception": perception_s}


def _in_process_figures(samples: dict[str, list[float]], warmup_frames: int) -> dict[str, Any]:
    """Per-stage and total latency of :func:`_in_process_samples` (merged over rounds)."""
    stages = ("depth", "observation", "control", "history_and_command", "total")
    return {
        "frames": len(samples["total"]),
        "warmup_frames": warmup_frames,
        "stages_ms": {stage: _summary(samples[stage]) for stage in stages},
        "perception_hz": round(len(samples["perception"]) / sum(samples["perception"]), 2),
    }


def measure_in_process(
    frames: list[npt.NDArray[np.uint8]], depth_fn: DepthFn, controller: Controller, camera: CameraModel, warmup: int
) -> dict[str, Any]:
    """Each frame through Perception.process and DecisionLoop.step; per-stage and total latency."""
    return _in_process_figures(_in_process_samples(frames, depth_fn, controller, camera, warmup),
                               min(warmup, len(frames)))


def measure_alternating(
    frames: list[npt.NDArray[np.uint8]], paths: dict[str, tuple[DepthFn, Controller]], camera: CameraModel,
    warmup: int, rounds: int,
) -> dict[str, dict[str, Any]]:
    """:func:`measure_in_process` for each of ``paths`` in ``rounds`` alternating rounds over the same frames (each
    round one slice of them, each path first in every other round), so a shared machine's load falls on both alike.
    Per path: the figures over all rounds, and each round's total p50 (``rounds_p50_ms``)."""
    merged: dict[str, dict[str, list[float]]] = {name: {} for name in paths}
    per_round: dict[str, list[float | None]] = {name: [] for name in paths}
    names = list(paths)
    for r, chunk in enumerate(np.array_split(np.arange(len(frames)), rounds)):
        for name in names if r % 2 == 0 else names[::-1]:
            depth_fn, controller = paths[name]
            got = _in_process_samples([frames[i] for i in chunk], depth_fn, controller, camera, warmup)
            for stage, values in got.items():
                merged[name].setdefault(stage, []).extend(values)
            per_round[name].append(_summary(got["total"])["p50"])
    return {name: {**_in_process_figures(merged[name], warmup * rounds), "rounds_p50_ms": per_round[name]}
            for name in names}


def _since_render(frame: Frame, wall: float) -> float | None:
    """``wall`` minus the render time drawn into the frame (s); None when the barcode did not survive."""
    stamp = read_timestamp(frame.image)
    return None if stamp is None else ((int(wall * 1000.0) - stamp) & 0xFFFFFFFF) / 1000.0


def measure_glass_to_command(
    depth_fn: DepthFn, controller: Controller, camera: CameraModel, duration_s: float, port: int, fps: float = 30.0
) -> dict[str, Any]:
    """The SITL camera over RTP/H.264 (loopback) into the pipeline's threads; render -> command latency."""
    find_ffmpeg()
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "8")  # joining mid-GOP: no "non-existing PPS" flood
    ctx = mp.get_context("spawn")
    stop, out = ctx.Event(), ctx.Queue()
    commands = CommandConfig()
    g2r: list[float] = []
    g2p: list[float] = []
    g2c: list[float] = []
    r2c: list[float] = []
    unreadable = [0]
    measuring = [False]

    def perceived(p: Perceived) -> None:  # on the perception thread, every frame
        if not measuring[0]:
            return
        receive = _since_render(p.frame, p.frame.receive_wall_time)
        if receive is None:
            unreadable[0] += 1
            return
        g2r.append(receive)
        g2p.append(receive + p.done_time - p.frame.receive_time)

    def decided(r: DecisionRecord) -> None:  # on the decision thread, every decision
        if not measuring[0]:
            return
        r2c.append(r.latency_s)
        receive = _since_render(r.frame, r.frame.receive_wall_time)
        if receive is not None:
            g2c.append(receive + r.latency_s)

    result: dict[str, Any] = {"world": "Env-1", "decision_period_s": commands.decision_period_s}
    with tempfile.TemporaryDirectory(prefix="uav-oa-bench-pipeline-") as tmp:
        sdp = str(Path(tmp) / f"bench-{port}.sdp")
        proc = ctx.Process(target=stamped_sender, args=("rtp", sdp, port, camera.width, camera.height, fps,
                                                 duration_s + 30.0, stop, out))
        proc.start()
        try:
            try:
                out.get(timeout=60.0)
            except queue.Empty:
                raise StreamError("the RTP camera sender process did not start within 60 s") from None
            with FrameSource(sdp, open_timeout_s=10.0, read_timeout_s=2.0) as src:
                src.wait_next(None, timeout_s=5.0)
                perception = Perception(src, camera, depth_fn, on_result=perceived).start()
                gate = CommandGate(lambda cmd: None)
                gate.set_decision(SafetyDecision.FLY)
                loop = DecisionLoop(perception, controller, gate, lambda: commands.altitude_m, commands,
                                    on_decision=decided).start()
                time.sleep(0.5)  # warm-up: the first decode and inferences
                received0, dropped0, perceived0 = src.received, src.dropped, perception.frames
                measuring[0] = True
                t0 = time.monotonic()
                time.sleep(duration_s)
                measuring[0] = False
                span = time.monotonic() - t0
                loop.stop()
                perception.stop()
                result.update({
                    "delivered_fps": round((src.received - received0) / span, 2),
                    "perception_hz": round((perception.frames - perceived0) / span, 2),
                    "receiver_dropped": src.dropped - dropped0,
                    "decisions": len(r2c),
                    "barcode_unreadable": unreadable[0],
                    "perception_errors": perception.errors,
                })
        finally:
            result["sender"] = stop_sender(proc, out, stop)
    result.update({"glass_to_receive_ms": _summary(g2r), "glass_to_perceived_ms": _summary(g2p),
                   "receive_to_command_ms": _summary(r2c), "glass_to_command_ms": _summary(g2c)})
    return result


def reference_ms(seconds: float) -> float:
    """Milliseconds per batch-1 forward of the depth bench's paper-size reference generator (the baseline)."""
    torch.manual_seed(0)
    return 1000.0 / measure_fps(build_reference_generator(), seconds, min_iters=5)


# ---- the command ----------------------------------------------------------------------------------
def bench_pipeline(args: argparse.Namespace) -> dict[str, Any]:
    """Both measurements and the baseline (see the module docstring), as a JSON-ready dict. With ``args.models``
    the exported networks fly the measurements and today's in-memory path (the ``.pt`` files traced into ONNX
    Runtime when they load) is measured beside them in alternating rounds (``in_memory``)."""
    camera = CameraModel()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None  # how shared the machine was
    previous = torch.get_num_threads()
    torch.set_num_threads(args.threads)
    in_memory: dict[str, Any] | None = None
    try:
        with tempfile.TemporaryDirectory(prefix="uav-oa-bench-pipeline-") as scratch:
            controller, control_weights = control_for_bench(args.checkpoint, Path(scratch), args.seed)
            depth_path = args.depth_checkpoint or shipped_weights(DEPTH_NAME)
            depth_fn = make_depth_fn(FlyConfig(camera=camera, depth_checkpoint=depth_path), threads=args.threads)
            assert depth_fn is not None
            if args.models is None:
                frames = render_frames(args.world, args.frames + args.warmup, camera, args.seed)
                inproc = measure_in_process(frames, depth_fn, controller, camera, args.warmup)
            else:
                exported_depth = make_depth_fn(FlyConfig(camera=camera, models=args.models), threads=args.threads)
                assert exported_depth is not None
                paths = {"exports": (exported_depth, make_controller("darqn", models=args.models)),
                         "in_memory": (depth_fn, controller)}
                frames = render_frames(args.world, args.frames + args.warmup * args.rounds, camera, args.seed)
                both = measure_alternating(frames, paths, camera, args.warmup, args.rounds)
                inproc, in_memory = both["exports"], both["in_memory"]
                depth_fn, controller = paths["exports"]
                in_memory["weights"] = [control_weights, str(depth_path)]
                control_weights = str(args.models)
            ref = reference_ms(args.reference_seconds)
            rtp = None if args.no_rtp else measure_glass_to_command(depth_fn, controller, camera, args.duration,
                                                                   args.rtp_port)
    finally:
        torch.set_num_threads(previous)
    stages = inproc["stages_ms"]
    total = stages["total"]
    g2c = rtp["glass_to_command_ms"] if rtp is not None else {"p50": None, "p99": None}
    result = {
        "latency_ms_p50": total["p50"],
        "latency_ms_p99": total["p99"],
        "perception_hz": inproc["perception_hz"],
        "glass_to_command_ms_p50": g2c["p50"],
        "glass_to_command_ms_p99": g2c["p99"],
        "stages_ms": stages,
        "frames": inproc["frames"],
        "warmup_frames": inproc["warmup_frames"],
        "world": args.world,
        "frame_wh": [camera.width, camera.height],
        "rtp": rtp,
        "baseline": {"workload": "pix2pix unet_256, 64 filters, random weights, batch 1 (bench depth's reference)",
                     "ms": round(ref, 3), "hz": round(1000.0 / ref, 3)},
        "ratios": {
            "latency_p50_over_reference": round(total["p50"] / ref, 4),
            "latency_p99_over_reference": round(total["p99"] / ref, 4),
            "depth_p50_over_reference": round(stages["depth"]["p50"] / ref, 4),
            "control_p50_over_reference": round(stages["control"]["p50"] / ref, 4),
            "perception_hz_over_reference_hz": round(inproc["perception_hz"] * ref / 1000.0, 3),
        },
        "goals": {"p99_le_30ms": total["p99"] <= 30.0, "perception_ge_30hz": inproc["perception_hz"] >= 30.0},
        "threads": args.threads,
        "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "load_average_1min": None if load is None else round(load, 2),
        "control_weights": control_weights,
        "depth_weights": str(args.models or depth_path),
        "models_dir": None if args.models is None else str(args.models),
    }
    if in_memory is not None:
        result["rounds"] = args.rounds
        result["rounds_p50_ms"] = inproc["rounds_p50_ms"]
        result["in_memory"] = {"weights": in_memory["weights"],
                               "latency_ms_p50": in_memory["stages_ms"]["total"]["p50"],
                               "latency_ms_p99": in_memory["stages_ms"]["total"]["p99"],
                               "perception_hz": in_memory["perception_hz"], "stages_ms": in_memory["stages_ms"],
                               "rounds_p50_ms": in_memory["rounds_p50_ms"]}
    return result


add_arguments = add_bench_pipeline_arguments
"""The options of ``uav-oa bench pipeline`` (defined where ``--help`` can read them cheaply)."""


def run(args: argparse.Namespace) -> int:
    """Entry point of ``uav-oa bench pipeline``: print the figures as JSON."""
    for name in ("frames", "threads"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name} must be >= 1, got {getattr(args, name)}")
    if args.rounds < 2:
        raise ValueError(f"--rounds must be >= 2 (the paths alternate), got {args.rounds}")
    if args.warmup < 0 or args.duration <= 0:
        raise ValueError(f"--warmup must be >= 0 and --duration > 0, got {args.warmup} and {args.duration}")
    result = bench_pipeline(args)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0
