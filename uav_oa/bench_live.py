"""``uav-oa bench live``: what watching a flight in Foxglove costs its decisions.

The pipeline of ``uav-oa bench pipeline`` runs in process (the plugin's :class:`Perception` and
:class:`DecisionLoop` with the shipped depth network and DARQN, camera frames rendered from a world), paced
as a flight is: a frame every ``1/fps`` s through depth and observation, a decision every 0.2 s (the trained
period) on the newest one. Every value goes to a :class:`LivePublisher` exactly as ``uav-oa fly --live``
sends it (images capped at ``image_hz``, odometry per frame, battery once a second, the decisions' topics).

Rounds alternate in one run: **none** (the live server listens, nobody is connected) and **client** (a
Foxglove WebSocket client in another process, :mod:`gcs_plugin.live_probe`, subscribed to every topic and
reading at full rate), ``rounds`` of each after one warm-up round. Per round: decision latency (frame
received -> command at the gate, the figure ``uav-oa fly`` reports) p50/p99, decisions made against those
scheduled (``missed``: 0.2 s ticks without a decision, e.g. after a stall of the loop; frames the loop had no
time for are dropped and counted, as a camera's would be),
and what the live server published and dropped. The summary gives each kind's p99 across rounds (median,
spread = max - min), the rise of the median p99 with a client, and the paired rises round by round.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import queue
import statistics
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from flight.commands import CommandConfig
from flight.safety import Decision as SafetyDecision
from gcs_plugin.controllers import make_controller
from gcs_plugin.fly import FlyConfig, make_depth_fn
from gcs_plugin.link import TelemetrySnapshot
from gcs_plugin.live_address import LiveAddress
from gcs_plugin.live_probe import watch_in_process
from gcs_plugin.live_publisher import LivePublisher
from gcs_plugin.live_server import LiveConfig
from gcs_plugin.pipeline import CommandGate, DecisionLoop, Perception
from gcs_plugin.video import Frame, FrameSource
from uav_oa.bench_frames import render_frames

KINDS = ("none", "client")


@dataclass(frozen=True)
class BenchLiveConfig:
    """One ``uav-oa bench live`` run."""

    rounds: int = 5
    """Measured rounds of each kind (alternating)."""
    round_s: float = 10.0
    """Seconds per round."""
    fps: float = 30.0
    """Camera frames per second fed to perception."""
    image_hz: float = 10.0
    """The live image cap."""
    world: str = "Env-6"
    checkpoint: Path | None = None
    depth_checkpoint: Path | None = None
    seed: int = 0


def _ms(seconds: list[float]) -> dict[str, float | None]:
    if not seconds:
        return {"p50": None, "p99": None, "mean": None}
    a = np.asarray(seconds) * 1e3
    return {"p50": round(float(np.percentile(a, 50)), 3), "p99": round(float(np.percentile(a, 99)), 3),
            "mean": round(float(a.mean()), 3)}


class _PacedFlight:
    """The in-process pipeline fed at frame rate, deciding every decision period, publishing live."""

    def __init__(self, cfg: BenchLiveConfig, live: LivePublisher, frames: list[npt.NDArray[np.uint8]]) -> None:
        camera = CameraModel()
        self.commands = CommandConfig()
        depth_fn = make_depth_fn(FlyConfig(camera=camera, depth_checkpoint=cfg.depth_checkpoint))
        if depth_fn is None:
            raise ValueError("bench live needs the depth network")
        self.perception = Perception(FrameSource("jpeg+udp://127.0.0.1:0"), camera, depth_fn)  # fed, never started
        gate = CommandGate(lambda cmd: None)
        gate.set_decision(SafetyDecision.FLY)
        self.loop = DecisionLoop(self.perception, make_controller("darqn", cfg.checkpoint), gate,
                                 lambda: self.commands.altitude_m, self.commands)
        self.loop.controller.reset()
        self.live = live
        self.frames = frames
        self.fps = cfg.fps
        self._seq = 0

    def run(self, seconds: float) -> dict[str, Any]:
        """One round: frames on their schedule, decisions on theirs (checked between frames, as the decision
        thread of a flight runs beside perception); latencies, decisions made and scheduled, frames skipped."""
        frame_period, decision_period = 1.0 / self.fps, self.commands.decision_period_s
        latencies: list[float] = []
        skipped_frames = 0
        t0 = time.monotonic()
        t_end = t0 + seconds
        next_frame = next_decision = t0
        next_battery = t0
        while (now := time.monotonic()) < t_end:
            if now >= next_frame:
                behind = int((now - next_frame) / frame_period)  # frames the loop had no time for: dropped
                skipped_frames += behind
                next_frame += (behind + 1) * frame_period
                self._frame(now, with_battery=now >= next_battery)
                if now >= next_battery:
                    next_battery += 1.0
            now = time.monotonic()
            if now >= next_decision:
                record = self.loop.step()
                if record is not None:
                    latencies.append(record.latency_s)
                    self.live.decision(record)
                self.live.supervisor_state("fly", time.monotonic())
                next_decision += decision_period
                if now - next_decision > decision_period:  # a stall: restart the schedule (run_periodic's rule)
                    next_decision = now + decision_period
            wait = min(next_frame, next_decision) - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        scheduled = int(seconds / decision_period)
        return {"latency_ms": _ms(latencies), "decisions": len(latencies), "scheduled": scheduled,
                "missed": max(0, scheduled - len(latencies)), "skipped_frames": skipped_frames,
                "frames_hz": round((int(seconds * self.fps) - skipped_frames) / seconds, 2), "_latencies": latencies}

    def _frame(self, now: float, with_battery: bool) -> None:
        """A camera frame through perception, and a telemetry update, both published live."""
        self._seq += 1
        frame = Frame(self.frames[self._seq % len(self.frames)], self._seq, None, now, time.time())
        perceived = self.perception.feed(frame)
        self.live.perceived(perceived)
        t = time.monotonic()
        snap = TelemetrySnapshot(position_ned=(0.01 * self._seq, 0.0, -1.2), velocity_ned=(0.3, 0.0, 0.0),
                                 roll_deg=0.0, pitch_deg=0.0, yaw_deg=0.0, battery_remaining=0.8,
                                 battery_voltage_v=16.0, battery_current_a=10.0, position_time=t)
        self.live.telemetry(snap, t, with_battery=with_battery)


def _client(url: str) -> tuple[Any, Any, Any, Any]:
    """A probe in a child process, subscribed to everything: (process, stop event, result queue, ready event)."""
    ctx = mp.get_context("spawn")
    ready, stop, out = ctx.Event(), ctx.Event(), ctx.Queue()
    proc = ctx.Process(target=watch_in_process, args=(url, ready, stop, out), daemon=True)
    proc.start()
    if not ready.wait(60.0):
        proc.kill()
        raise RuntimeError(f"the Foxglove client did not subscribe to {url} within 60 s")
    return proc, stop, out, ready


def _delta(after: dict[str, int], before: dict[str, int]) -> dict[str, int]:
    return {k: v - before.get(k, 0) for k, v in after.items() if v - before.get(k, 0)}


def bench_live(cfg: BenchLiveConfig) -> dict[str, Any]:
    """Warm-up, then ``rounds`` x (none, client); the figures as a JSON-ready dict (module docstring)."""
    camera = CameraModel()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    frames = render_frames(cfg.world, 60, camera, cfg.seed)
    live = LivePublisher(LiveConfig(address=LiveAddress("127.0.0.1", 0), image_hz=cfg.image_hz)).start()
    rounds: list[dict[str, Any]] = []
    try:
        flight = _PacedFlight(cfg, live, frames)
        flight.run(min(cfg.round_s, 3.0))  # warm-up: first inferences, caches
        for i in range(2 * cfg.rounds):
            kind = KINDS[i % 2]
            client = _client(live.server.url) if kind == "client" else None
            time.sleep(0.3)  # the subscription reaches every channel
            before = live.stats
            result = flight.run(cfg.round_s)
            after = live.stats
            result.update(kind=kind, round=i // 2, published=_delta(after.published, before.published),
                          dropped=_delta(after.dropped, before.dropped))
            if client is not None:
                proc, stop, out, _ready = client
                stop.set()
                try:
                    got = out.get(timeout=30.0)
                except queue.Empty:
                    got = {"counts": {}, "bytes": 0, "error": "no report from the client"}
                proc.join(timeout=10.0)
                result["client"] = {"received": sum(got["counts"].values()), "bytes": got["bytes"],
                                    "error": got["error"],
                                    "per_topic_hz": {t: round(c / cfg.round_s, 2) for t, c in got["counts"].items()}}
            rounds.append(result)
    finally:
        live.close()
    return _summarise(cfg, rounds, load)


def _summarise(cfg: BenchLiveConfig, rounds: list[dict[str, Any]], load: float | None) -> dict[str, Any]:
    p99 = {kind: [r["latency_ms"]["p99"] for r in rounds if r["kind"] == kind] for kind in KINDS}
    pooled = {kind: _ms([x for r in rounds if r["kind"] == kind for x in r["_latencies"]]) for kind in KINDS}
    paired = [c - n for n, c in zip(p99["none"], p99["client"], strict=True)]
    for r in rounds:
        del r["_latencies"]

    def across(values: list[float]) -> dict[str, float]:
        return {"median": round(statistics.median(values), 3), "min": round(min(values), 3),
                "max": round(max(values), 3), "spread": round(max(values) - min(values), 3)}

    return {
        "p99_ms_rise": round(statistics.median(p99["client"]) - statistics.median(p99["none"]), 3),
        "p99_ms": {kind: across(p99[kind]) for kind in KINDS},
        "p99_ms_paired_rise": {"per_round": [round(d, 3) for d in paired], "mean": round(statistics.fmean(paired), 3),
                               "spread": round(max(paired) - min(paired), 3)},
        "latency_ms_pooled": pooled,
        "decisions": {kind: sum(r["decisions"] for r in rounds if r["kind"] == kind) for kind in KINDS},
        "missed": {kind: sum(r["missed"] for r in rounds if r["kind"] == kind) for kind in KINDS},
        "rounds": rounds,
        "config": {"rounds": cfg.rounds, "round_s": cfg.round_s, "fps": cfg.fps, "image_hz": cfg.image_hz,
                   "world": cfg.world, "decision_period_s": CommandConfig().decision_period_s},
        "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "load_average_1min": None if load is None else round(load, 2),
    }


def run(args: argparse.Namespace) -> int:
    """Entry point of ``uav-oa bench live``: print the figures as JSON."""
    if args.rounds < 5:
        raise ValueError(f"--rounds must be >= 5 (the spread across rounds is part of the figure), got {args.rounds}")
    for name in ("round_seconds", "fps", "image_hz"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {value}")
    cfg = BenchLiveConfig(rounds=args.rounds, round_s=args.round_seconds, fps=args.fps, image_hz=args.image_hz,
                          world=args.world, checkpoint=args.checkpoint, depth_checkpoint=args.depth_checkpoint,
                          seed=args.seed)
    result = bench_live(cfg)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0
