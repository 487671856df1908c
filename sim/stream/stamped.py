"""The stamped camera sender that the transport benchmarks receive from (the sending half, in ``sim``).

A sender process renders the drone's camera from :class:`~sim.simworld.SimulatedWorld` in real time (the
drone turning slowly on the spot in ``Env-1``), stamps each frame with ``time.time()`` right after the
render and streams it. JPEG/UDP carries the capture time in its header; for RTP/H.264 the capture time (ms,
32 bits) is drawn into the frame as a barcode in the top 16 rows (:func:`embed_timestamp` /
:func:`read_timestamp`: one row of 32 black/white blocks and its inverse below, so a block the codec blurred
is detected and the frame skipped). The receiving half, which needs the plugin's receiver, is
:mod:`uav_oa.bench_stream`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import queue
import time
from typing import Any

import numpy as np
import numpy.typing as npt

from sim.simworld import SimulatedWorld
from sim.stream.jpeg_udp import JpegUdpSender
from sim.stream.rtp import RtpH264Streamer
from sim.world_io import load_world
from sim.worlds.catalog import world_path

BITS = 32
BAND_ROWS = 16


def embed_timestamp(rgb: npt.NDArray[np.uint8], value_ms: int) -> npt.NDArray[np.uint8]:
    """Draw ``value_ms mod 2**32`` into the top 16 rows of ``rgb`` (in place; returned for chaining)."""
    h, w = rgb.shape[:2]
    bw = w // BITS
    if bw < 4 or h < 2 * BAND_ROWS:
        raise ValueError(f"image {w}x{h} too small for a {BITS}-bit barcode")
    v = int(value_ms) & 0xFFFFFFFF
    half = BAND_ROWS // 2
    for i in range(BITS):
        bit = (v >> (BITS - 1 - i)) & 1
        rgb[:half, i * bw : (i + 1) * bw] = 255 if bit else 0
        rgb[half:BAND_ROWS, i * bw : (i + 1) * bw] = 0 if bit else 255
    return rgb


def read_timestamp(rgb: npt.NDArray[np.uint8]) -> int | None:
    """The value drawn by :func:`embed_timestamp`, or ``None`` when a block is ambiguous."""
    bw = rgb.shape[1] // BITS
    half = BAND_ROWS // 2
    gray = rgb[:BAND_ROWS].astype(np.float32).mean(axis=2) if rgb.ndim == 3 else rgb[:BAND_ROWS].astype(np.float32)
    v = 0
    for i in range(BITS):
        x0, x1 = i * bw + 2, (i + 1) * bw - 2
        top = float(gray[2 : half - 2, x0:x1].mean())
        bottom = float(gray[half + 2 : BAND_ROWS - 2, x0:x1].mean())
        if abs(top - bottom) < 64:
            return None
        v = (v << 1) | (1 if top > bottom else 0)
    return v



# ---- processes -----------------------------------------------------------------------------------
def burn(stop: Any) -> None:  # pragma: no cover - runs in a child process
    """Spin until ``stop`` is set: a stand-in for the plugin's inference on the same cores."""
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x += 1

def stamped_sender(
    transport: str, target: str, port: int, width: int, height: int, fps: float, max_s: float, stop: Any, out: Any
) -> None:  # pragma: no cover - runs in a child process
    world = SimulatedWorld(load_world(world_path("Env-1")))
    spawn = world.world.spawn
    base = world.place_drone(((spawn.x[0] + spawn.x[1]) / 2, (spawn.y[0] + spawn.y[1]) / 2, 0.0), 1.2)
    world.rgbd(width, height, base)  # warm the renderer
    render_s: list[float] = []
    sent = 0
    dropped = 0
    try:
        if transport == "rtp":
            sender: Any = RtpH264Streamer(width, height, fps, port=port, sdp_path=target).start()
        else:
            sender = JpegUdpSender(target)
        out.put(("ready", None))
        t0 = time.monotonic()
        next_t = t0
        k = 0
        while not stop.is_set() and time.monotonic() - t0 < max_s:
            now = time.monotonic()
            if now < next_t:
                time.sleep(next_t - now)
            next_t += 1.0 / fps
            if time.monotonic() > next_t:  # behind: skip ticks, never burst
                next_t = time.monotonic() + 1.0 / fps
            r0 = time.perf_counter()
            state = dataclasses.replace(base, yaw=math.remainder(0.5 * k / fps, 2 * math.pi))
            rgb, _ = world.rgbd(width, height, state)
            capture = time.time()
            render_s.append(time.perf_counter() - r0)
            k += 1
            if transport == "rtp":
                frame = embed_timestamp(np.array(rgb), int(capture * 1000.0))
                if not sender.send(frame):
                    dropped += 1
            else:
                sender.send(rgb, capture)
            sent += 1
        elapsed = time.monotonic() - t0
        if transport == "rtp":
            dropped = sender.dropped
        sender.close()
    finally:
        world.close()
    out.put(("done", {"frames_sent": sent, "sender_fps": round(sent / max(elapsed, 1e-9), 2),
                      "sender_dropped": dropped, "render_ms_p50": round(1000 * float(np.median(render_s)), 2)}))

def stop_sender(proc: Any, out: Any, stop: Any) -> dict[str, Any] | str:
    """Stop a :func:`stamped_sender` process; its final report, or ``"no report"`` if it sent none in 15 s."""
    stop.set()
    report: dict[str, Any] | str = "no report"
    with contextlib.suppress(queue.Empty):  # no report within 15 s: say so, and stop the process anyway
        while True:
            kind, payload = out.get(timeout=15.0)
            if kind == "done":
                report = payload
                break
    proc.join(timeout=10.0)
    if proc.is_alive():
        proc.kill()
        proc.join()
    return report
