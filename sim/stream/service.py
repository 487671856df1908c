"""The SITL's camera: render the drone's forward camera at a fixed rate and stream it.

A :data:`sim.sitl.runner.Service`: started with the vehicle, it renders
:meth:`sim.sitl.vehicle.SitlVehicle.render_camera` at ``fps`` wall frames per second from the
latest physics step (the shared :class:`flight.camera.CameraModel`, 320x240 by default) and sends
each frame to every transport that is enabled:

* RTP/H.264 on UDP 5600 through ffmpeg (the PX4 camera convention; an ``.sdp`` file for receivers),
* JPEG over UDP (``jpeg+udp://HOST:5601``, low latency, header with frame counter and capture time),
* true depth as 16-bit PNG in millimetres over UDP (``depth+udp://HOST:5602``), off by default.

Rendering runs on its own thread; a slow transport drops frames instead of stalling it.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt

from flight.periodic import run_periodic
from sim.stream.errors import StreamError
from sim.stream.jpeg_udp import DepthUdpSender, JpegUdpSender
from sim.stream.rtp import RtpH264Streamer

if TYPE_CHECKING:
    from sim.sitl.vehicle import SitlVehicle


class CameraRig(Protocol):
    """What the streamer renders from: the SITL vehicle, or the co-simulation following a real autopilot."""

    def render_camera(self, width: int, height: int) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32], float]:
        ...


@dataclass(frozen=True)
class CameraStreamConfig:
    """Which streams the SITL camera sends, at what size and rate."""

    width: int = 320
    """Frame width (px); the CameraModel's FOV is kept at any size."""
    height: int = 240
    """Frame height (px)."""
    fps: float = 30.0
    """Frames rendered and sent per wall second."""
    rtp_host: str = "127.0.0.1"
    """Where the RTP/H.264 stream goes."""
    rtp_port: int | None = 5600
    """RTP port (PX4 convention: 5600); None disables RTP."""
    sdp_path: Path | None = None
    """Where the SDP for RTP receivers is written (default: ``$TMPDIR/uav-oa-rtp-<port>.sdp``)."""
    jpeg_url: str | None = "jpeg+udp://127.0.0.1:5601"
    """JPEG-over-UDP destination; None disables it."""
    depth_url: str | None = None
    """True-depth (16-bit mm PNG over UDP) destination, e.g. ``depth+udp://127.0.0.1:5602``; None: off."""
    jpeg_quality: int = 80

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16 or self.width % 2 or self.height % 2:
            raise StreamError(f"camera stream size must be even and >= 16x16, got {self.width}x{self.height}")
        if not 0.5 <= self.fps <= 120.0:
            raise StreamError(f"camera stream fps must be in [0.5, 120], got {self.fps}")


class CameraStreamer:
    """Renders and sends frames until :meth:`stop`; ``frames`` and ``fps`` say how it went."""

    def __init__(self, vehicle: CameraRig, config: CameraStreamConfig) -> None:
        self.vehicle = vehicle
        self.config = config
        self.rtp: RtpH264Streamer | None = None
        self.jpeg: JpegUdpSender | None = None
        self.depth: DepthUdpSender | None = None
        self.frames = 0
        self.errors = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started_at = 0.0

    def start(self) -> CameraStreamer:
        """Open every transport (RTP first: ffmpeg is started from this thread) and the render thread."""
        cfg = self.config
        try:
            if cfg.rtp_port is not None:
                self.rtp = RtpH264Streamer(cfg.width, cfg.height, cfg.fps, cfg.rtp_host, cfg.rtp_port, cfg.sdp_path)
                self.rtp.start()
            if cfg.jpeg_url is not None:
                self.jpeg = JpegUdpSender(cfg.jpeg_url, quality=cfg.jpeg_quality)
            if cfg.depth_url is not None:
                self.depth = DepthUdpSender(cfg.depth_url)
        except Exception:
            self.stop()
            raise
        self._started_at = time.monotonic()
        self._thread = threading.Thread(target=self._loop, name="sitl-camera", daemon=True)
        self._thread.start()
        return self

    def describe(self) -> list[str]:
        """Where to receive each stream, one line each."""
        lines = []
        if self.rtp is not None:
            lines.append(f"  Video RTP/H.264: {self.rtp.url}  (SDP: {self.rtp.sdp_path})")
        if self.jpeg is not None:
            lines.append(f"  Video JPEG/UDP:  {self.config.jpeg_url}")
        if self.depth is not None:
            lines.append(f"  True depth (16-bit mm PNG/UDP): {self.config.depth_url}")
        return lines

    @property
    def fps(self) -> float:
        """Frames sent per wall second since start."""
        elapsed = time.monotonic() - self._started_at
        return self.frames / elapsed if elapsed > 0 else 0.0

    def _render_and_send(self) -> None:
        cfg = self.config
        rgb, depth, _sim_t = self.vehicle.render_camera(cfg.width, cfg.height)
        stamp = time.time()
        if self.rtp is not None:
            self.rtp.send(rgb)
        if self.jpeg is not None:
            self.jpeg.send(rgb, stamp)
        if self.depth is not None:
            self.depth.send(depth, stamp)
        self.frames += 1

    def _on_error(self, err: Exception) -> None:  # a stream failure must not kill the vehicle
        self.errors += 1
        if self.errors in (1, 10, 100):
            print(f"sitl camera: {err}", file=sys.stderr)

    def _loop(self) -> None:
        run_periodic(self._render_and_send, 1.0 / self.config.fps, self._stop, on_error=self._on_error)

    def stop(self) -> None:
        """Stop rendering and close every transport (the ffmpeg child is reaped)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self.rtp is not None:
            self.rtp.close()
        for sender in (self.jpeg, self.depth):
            if sender is not None:
                sender.close()


def camera_service(config: CameraStreamConfig, on_start: Callable[[CameraStreamer], None] | None = None) -> Callable[
    [SitlVehicle], Callable[[], None]
]:
    """A :func:`sim.sitl.runner.run_sitl` service that streams the vehicle's camera."""

    def start(vehicle: SitlVehicle) -> Callable[[], None]:
        streamer = CameraStreamer(vehicle, config).start()
        if on_start is not None:
            on_start(streamer)
        return streamer.stop

    return start
