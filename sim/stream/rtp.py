"""RTP/H.264 camera stream the way a PX4 camera sends it, through an ``ffmpeg`` child process.

:class:`RtpH264Streamer` feeds RGB frames to ``ffmpeg`` (Debian's package, with libx264) on its stdin
as ``rawvideo rgb24`` and ffmpeg sends RTP/H.264 to ``rtp://HOST:PORT`` (default ``127.0.0.1:5600``,
the PX4 / QGroundControl convention). The command line (an argument list, never a shell string)::

    ffmpeg -hide_banner -loglevel warning -f rawvideo -pix_fmt rgb24 -video_size WxH -framerate FPS
           -i pipe:0 -an -c:v libx264 -preset ultrafast -tune zerolatency -pix_fmt yuv420p
           -g GOP -keyint_min GOP -x264-params repeat-headers=1 -fps_mode passthrough
           -sdp_file PATH.part -f rtp rtp://HOST:PORT

* ``repeat-headers=1`` puts SPS/PPS in-band before every key frame, so a receiver can join at any
  time (it shows pictures from the next key frame on, at most one GOP, ~1 s by default, later).
* ``tune zerolatency``: no B-frames, no lookahead, sliced threads: one frame in, one frame out.
* The receiver's ``.sdp`` file is ffmpeg's own (``-sdp_file``). ffmpeg writes it once the first frame
  is encoded, so :meth:`RtpH264Streamer.start` sends one grey frame and waits for it; it is moved into
  place atomically (receivers never read half a file) and removed again by :meth:`close`.
  Receive it with ``gcs_plugin.capture.open_capture(sdp_path, ...)`` (which sets
  ``OPENCV_FFMPEG_CAPTURE_OPTIONS=protocol_whitelist;file,rtp,udp``), QGroundControl (UDP video on
  port 5600) or ``ffplay -protocol_whitelist file,rtp,udp PATH.sdp``.

:meth:`RtpH264Streamer.send` never waits for ffmpeg: a writer thread owns the pipe and a one-frame
slot holds the newest unsent frame; a frame still waiting when the next one arrives is dropped (and
counted in :attr:`RtpH264Streamer.dropped`) instead of stalling the caller or building latency.

The ffmpeg child ends with the streamer: :meth:`close` closes its stdin, waits, then terminates and
kills and reaps it. If the parent process dies without closing (SIGKILL, a crash), Linux kills the
child (``prctl(PR_SET_PDEATHSIG, SIGKILL)`` set between fork and exec, :mod:`sim.child_process`); it
would also see EOF on its stdin and exit by itself. Note: the death signal follows the *thread* that
started the child, so start the streamer from a thread that lives as long as the stream (the main
thread, typically). The child runs in its own session, so a terminal's Ctrl-C reaches only the
parent, which then closes cleanly.
"""

from __future__ import annotations

import collections
import contextlib
import os
import shutil
import subprocess
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

import numpy as np
import numpy.typing as npt

from sim.child_process import parent_death_preexec
from sim.stream.errors import StreamError

DEFAULT_RTP_HOST = "127.0.0.1"
DEFAULT_RTP_PORT = 5600
"""UDP port of PX4's camera stream (QGroundControl listens here)."""


def find_ffmpeg(executable: str = "ffmpeg") -> str:
    """Full path of the ffmpeg executable, or a :class:`StreamError` saying how to install it."""
    path = shutil.which(executable)
    if path is None:
        raise StreamError(
            f"ffmpeg not found ({executable!r} is not on PATH): the RTP/H.264 camera stream needs Debian's "
            "ffmpeg with libx264 (`sudo apt-get install ffmpeg`)"
        )
    return path


def ffmpeg_rtp_command(
    ffmpeg: str, width: int, height: int, fps: float, host: str, port: int, gop: int, sdp_file: str,
    extra_output_args: Sequence[str] = (),
) -> list[str]:
    """The ffmpeg argument list used by :class:`RtpH264Streamer` (see the module docstring)."""
    return [
        ffmpeg, "-hide_banner", "-loglevel", "warning",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-video_size", f"{width}x{height}", "-framerate", f"{fps:g}",
        "-i", "pipe:0",
        "-an", "-c:v", "libx264", "-preset", "ultrafast", "-tune", "zerolatency", "-pix_fmt", "yuv420p",
        "-g", str(gop), "-keyint_min", str(gop), "-x264-params", "repeat-headers=1",
        "-fps_mode", "passthrough",
        *extra_output_args,
        "-sdp_file", sdp_file,
        "-f", "rtp", f"rtp://{host}:{port}",
    ]


class RtpH264Streamer:
    """RGB frames in, RTP/H.264 out (UDP ``host:port``), through an ffmpeg child. A context manager.

    ``with RtpH264Streamer(320, 240, 30, sdp_path="/tmp/uav-oa.sdp") as s: s.send(rgb)``.
    ``gop_s`` is the key-frame interval in seconds (the longest a late receiver waits for a picture).
    ``extra_output_args`` go before ``-f rtp`` (e.g. ``["-b:v", "1M"]``); by default x264's CRF 23.
    """

    def __init__(
        self,
        width: int = 320,
        height: int = 240,
        fps: float = 30.0,
        host: str = DEFAULT_RTP_HOST,
        port: int = DEFAULT_RTP_PORT,
        sdp_path: str | os.PathLike[str] | None = None,
        gop_s: float = 1.0,
        ffmpeg: str = "ffmpeg",
        start_timeout_s: float = 10.0,
        extra_output_args: Sequence[str] = (),
    ) -> None:
        if width < 16 or height < 16 or width % 2 or height % 2:
            raise StreamError(f"RTP stream size must be even and at least 16x16, got {width}x{height}")
        if not 0.0 < fps <= 240.0:
            raise StreamError(f"RTP stream fps must be in (0, 240], got {fps}")
        if not 0 < port < 65535:
            raise StreamError(f"RTP port must be in 1..65534 (RTCP uses port + 1), got {port}")
        self.width = width
        self.height = height
        self.fps = fps
        self.host = host
        self.port = port
        default_sdp = Path(os.environ.get("TMPDIR", "/tmp")) / f"uav-oa-rtp-{port}.sdp"
        self.sdp_path = Path(sdp_path) if sdp_path is not None else default_sdp
        self.gop = max(1, round(gop_s * fps))
        self.start_timeout_s = start_timeout_s
        self._ffmpeg_name = ffmpeg
        self._extra = tuple(extra_output_args)
        self._proc: subprocess.Popen[bytes] | None = None
        self._cond = threading.Condition()
        self._pending: bytes | None = None
        self._stopping = False
        self._writer: threading.Thread | None = None
        self._stderr_thread: threading.Thread | None = None
        self._stderr_tail: collections.deque[str] = collections.deque(maxlen=40)
        self._error: str | None = None
        self.sent = 0
        """Frames written to ffmpeg."""
        self.dropped = 0
        """Frames dropped because ffmpeg had not taken the previous one yet."""

    # ---- life cycle ------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """Where the RTP packets go."""
        return f"rtp://{self.host}:{self.port}"

    @property
    def pid(self) -> int | None:
        """The ffmpeg child's process id while it runs."""
        return self._proc.pid if self._proc is not None else None

    @property
    def running(self) -> bool:
        """True while ffmpeg runs and no write has failed."""
        return self._proc is not None and self._proc.poll() is None and self._error is None

    def __enter__(self) -> RtpH264Streamer:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def start(self) -> RtpH264Streamer:
        """Spawn ffmpeg, send one grey frame and wait until the ``.sdp`` file is written."""
        if self._proc is not None:
            raise StreamError("RtpH264Streamer already started")
        exe = find_ffmpeg(self._ffmpeg_name)
        self.sdp_path.parent.mkdir(parents=True, exist_ok=True)
        part = self.sdp_path.with_name(self.sdp_path.name + ".part")
        for p in (part, self.sdp_path):
            p.unlink(missing_ok=True)
        cmd = ffmpeg_rtp_command(
            exe, self.width, self.height, self.fps, self.host, self.port, self.gop, str(part), self._extra
        )
        try:
            self._proc = subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, bufsize=0,
                preexec_fn=parent_death_preexec(), start_new_session=True, close_fds=True,
            )
        except OSError as e:
            raise StreamError(f"cannot start ffmpeg ({exe}): {e}") from e
        self._stopping = False
        self._error = None
        self._stderr_tail.clear()
        self._stderr_thread = threading.Thread(
            target=self._drain_stderr, args=(self._proc.stderr,), name="rtp-ffmpeg-stderr", daemon=True
        )
        self._stderr_thread.start()
        self._writer = threading.Thread(target=self._write_loop, name="rtp-ffmpeg-writer", daemon=True)
        self._writer.start()
        try:
            self._put(np.full((self.height, self.width, 3), 128, np.uint8).tobytes())
            self._wait_sdp(part)
        except BaseException:
            self.close()
            raise
        return self

    def _wait_sdp(self, part: Path) -> None:
        deadline = time.monotonic() + self.start_timeout_s
        assert self._proc is not None
        while True:
            try:
                text = part.read_text()
            except OSError:
                text = ""
            if "m=video" in text and text.endswith("\n"):
                os.replace(part, self.sdp_path)
                return
            if self._proc.poll() is not None or self._error is not None:
                raise StreamError(f"ffmpeg exited before streaming to {self.url}: {self._failure()}")
            if time.monotonic() > deadline:
                raise StreamError(f"ffmpeg wrote no SDP file within {self.start_timeout_s:g} s: {self._failure()}")
            time.sleep(0.01)

    def close(self) -> None:
        """Stop the writer, end ffmpeg (EOF, then SIGTERM, then SIGKILL), reap it, remove the SDP file.

        Idempotent; never raises for a child that already died.
        """
        with self._cond:
            self._stopping = True
            self._pending = None
            self._cond.notify_all()
        proc, self._proc = self._proc, None
        if self._writer is not None:
            self._writer.join(timeout=1.0)
            if self._writer.is_alive() and proc is not None:  # blocked in a write: ffmpeg is stuck
                proc.terminate()
                self._writer.join(timeout=2.0)
            self._writer = None
        if proc is not None:
            if proc.stdin is not None:
                with contextlib.suppress(OSError):
                    proc.stdin.close()
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.terminate()
                try:
                    proc.wait(timeout=2.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        if self._stderr_thread is not None:
            self._stderr_thread.join(timeout=1.0)
            self._stderr_thread = None
        for p in (self.sdp_path, self.sdp_path.with_name(self.sdp_path.name + ".part")):
            with contextlib.suppress(OSError):
                p.unlink(missing_ok=True)

    # ---- frames ----------------------------------------------------------------------------------
    def send(self, rgb: npt.NDArray[np.uint8]) -> bool:
        """Queue one (H, W, 3) uint8 RGB frame of the configured size; never waits for ffmpeg.

        Returns False when a frame still waiting was dropped to make room (ffmpeg is behind).
        Raises :class:`StreamError` if the stream is not running (not started, closed, ffmpeg died).
        """
        proc = self._proc
        if proc is None:
            raise StreamError("RtpH264Streamer is not started")
        if self._error is not None or proc.poll() is not None:
            raise StreamError(f"the RTP stream to {self.url} has failed: {self._failure()}")
        arr = np.asarray(rgb)
        if arr.shape != (self.height, self.width, 3) or arr.dtype != np.uint8:
            raise StreamError(
                f"RTP stream expects ({self.height}, {self.width}, 3) uint8 RGB, got {arr.shape} {arr.dtype}"
            )
        return self._put(np.ascontiguousarray(arr).tobytes())

    def _put(self, data: bytes) -> bool:
        with self._cond:
            replaced = self._pending is not None
            if replaced:
                self.dropped += 1
            self._pending = data
            self._cond.notify()
        return not replaced

    def _write_loop(self) -> None:
        proc = self._proc
        assert proc is not None and proc.stdin is not None
        fd = proc.stdin.fileno()
        while True:
            with self._cond:
                while self._pending is None and not self._stopping:
                    self._cond.wait()
                data = self._pending
                if self._stopping or data is None:
                    return
                self._pending = None
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view):]
            except (OSError, ValueError) as e:  # BrokenPipe: ffmpeg died; ValueError: closed
                if not self._stopping:
                    self._error = f"writing to ffmpeg failed: {e}"
                return
            self.sent += 1

    def _drain_stderr(self, stream: IO[bytes] | None) -> None:
        if stream is None:
            return
        try:
            with contextlib.suppress(OSError, ValueError):  # the pipe closes with ffmpeg: nothing more to read
                for line in stream:
                    self._stderr_tail.append(line.decode("utf-8", "replace").rstrip())
        finally:
            with contextlib.suppress(OSError):
                stream.close()

    def _failure(self) -> str:
        parts = []
        proc = self._proc
        if proc is not None and proc.poll() is not None:
            parts.append(f"ffmpeg exit status {proc.returncode}")
        if self._error:
            parts.append(self._error)
        time.sleep(0.05)  # let the stderr thread catch the last lines
        if self._stderr_tail:
            parts.append("ffmpeg said: " + " | ".join(list(self._stderr_tail)[-6:]))
        return "; ".join(parts) or "no output from ffmpeg"
