"""Glass-to-receive latency and delivered fps of the camera transports (RTP/H.264 and JPEG/UDP).

A sender process renders the drone's camera from :class:`~sim.simworld.SimulatedWorld` in real time (the
drone turning slowly on the spot in ``Env-1``), stamps each frame with ``time.time()`` right after the
render and streams it; the receiver (this process, :class:`gcs_plugin.video.FrameSource`, as the plugin
uses it) takes every newest frame and measures ``receive_wall_time - capture_time``. JPEG/UDP carries
the capture time in its header; for RTP/H.264 it is drawn into the frame as a barcode
(:mod:`sim.stream.stamped`).

With ``cpu_load`` (default 1) that many busy processes spin for the whole run, standing in for the
plugin's inference on a 2-core machine. Everything (render, encoder, decoder, load) shares the machine, so the
figures are the whole pipeline's on this CPU. ``uav-oa bench stream`` or
``python -m uav_oa.bench_stream [--duration S] [--load N | --no-load]`` prints them as JSON.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from gcs_plugin.video import FrameSource
from sim.stream.stamped import burn, read_timestamp, stamped_sender, stop_sender


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"latency_ms_p50": None, "latency_ms_p90": None, "latency_ms_p99": None, "latency_ms_mean": None}
    a = np.asarray(values) * 1000.0
    return {
        "latency_ms_p50": round(float(np.percentile(a, 50)), 1),
        "latency_ms_p90": round(float(np.percentile(a, 90)), 1),
        "latency_ms_p99": round(float(np.percentile(a, 99)), 1),
        "latency_ms_mean": round(float(a.mean()), 1),
    }

def _measure_one(
    ctx: Any, transport: str, duration_s: float, width: int, height: int, fps: float, port: int, tmp: Path
) -> dict[str, Any]:
    stop = ctx.Event()
    out = ctx.Queue()
    if transport == "rtp":
        sdp = tmp / f"bench-{port}.sdp"
        target = url = str(sdp)
    else:
        target = url = f"jpeg+udp://127.0.0.1:{port}"
    proc = ctx.Process(
        target=stamped_sender, args=(transport, target, port, width, height, fps, duration_s + 30.0, stop, out)
    )
    proc.start()
    result: dict[str, Any] = {}
    latencies: list[float] = []
    frames = 0
    undecoded = 0
    try:
        kind, _ = out.get(timeout=60.0)
        assert kind == "ready"
        t_open = time.monotonic()
        with FrameSource(url, open_timeout_s=10.0, read_timeout_s=2.0) as src:
            result["open_s"] = round(time.monotonic() - t_open, 2)
            frame = src.wait_next(None, timeout_s=5.0)
            warm_end = time.monotonic() + 0.5
            while time.monotonic() < warm_end:
                frame = src.wait_next(frame, timeout_s=2.0)
            dropped0 = src.dropped
            t0 = time.monotonic()
            while time.monotonic() - t0 < duration_s:
                frame = src.wait_next(frame, timeout_s=2.0)
                frames += 1
                if transport == "rtp":
                    stamp = read_timestamp(frame.image)
                    if stamp is None:
                        undecoded += 1
                        continue
                    recv_ms = int(frame.receive_wall_time * 1000.0) & 0xFFFFFFFF
                    latencies.append(((recv_ms - stamp) & 0xFFFFFFFF) / 1000.0)
                else:
                    assert frame.latency_s is not None
                    latencies.append(frame.latency_s)
            span = time.monotonic() - t0
            result["delivered_fps"] = round(frames / span, 2)
            result["frames_received"] = frames
            result["receiver_dropped"] = src.dropped - dropped0
            result["lost"] = src.lost
        if transport == "rtp":
            result["barcode_unreadable"] = undecoded
        result.update(_percentiles(latencies))
    finally:
        report = stop_sender(proc, out, stop)
        if isinstance(report, dict):
            result.update(report)
        else:
            result["sender"] = report
    return result

def measure_transports(
    duration_s: float = 5.0,
    width: int = 320,
    height: int = 240,
    fps: float = 30.0,
    cpu_load: int = 1,
    rtp_port: int = 5620,
    jpeg_port: int = 5621,
) -> dict[str, Any]:
    """Latency (ms, p50/p90/p99/mean) and delivered fps of RTP/H.264 and JPEG/UDP at ``width x height``.

    Each transport streams for about ``duration_s`` measured seconds after the receiver has opened (RTP
    opens in ~2 s). ``cpu_load`` busy processes run for the whole run (1: the plugin's share of 2 cores; 0: none).
    """
    ctx = mp.get_context("spawn")
    stop_load = ctx.Event()
    burners = [ctx.Process(target=burn, args=(stop_load,), daemon=True) for _ in range(int(cpu_load))]
    for b in burners:
        b.start()
    report: dict[str, Any] = {
        "width": width, "height": height, "fps_target": fps, "duration_s": duration_s, "cpu_load": int(cpu_load),
        "cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
    }
    try:
        with tempfile.TemporaryDirectory(prefix="uav-oa-bench-") as tmp:
            report["rtp_h264"] = _measure_one(ctx, "rtp", duration_s, width, height, fps, rtp_port, Path(tmp))
            report["jpeg_udp"] = _measure_one(ctx, "jpeg", duration_s, width, height, fps, jpeg_port, Path(tmp))
    finally:
        stop_load.set()
        for b in burners:
            b.join(timeout=5.0)
            if b.is_alive():
                b.kill()
    return report


def main(argv: list[str] | None = None) -> int:
    """``python -m uav_oa.bench_stream``: print :func:`measure_transports` as one JSON line."""
    p = argparse.ArgumentParser(prog="python -m uav_oa.bench_stream", description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=5.0, help="measured seconds per transport")
    p.add_argument("--load", type=int, default=1, help="busy processes running meanwhile (default 1)")
    p.add_argument("--no-load", action="store_true", help="same as --load 0")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--fps", type=float, default=30.0)
    a = p.parse_args(argv)
    print(json.dumps(measure_transports(a.duration, a.width, a.height, a.fps, cpu_load=0 if a.no_load else a.load)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
