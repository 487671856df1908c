"""Video input of the ground-station plugin: any OpenCV/FFmpeg source and the SITL's JPEG-over-UDP.

Sources (``url``), as accepted by :class:`FrameSource` (and, all but the ``+udp`` ones, by
:func:`gcs_plugin.capture.open_capture`):

=================================  ===================================================================
``/path/to/stream.sdp``            RTP (PX4 camera convention: H.264 on UDP 5600) described by an SDP
                                   file; ``OPENCV_FFMPEG_CAPTURE_OPTIONS`` is set to
                                   ``protocol_whitelist;file,rtp,udp`` (+ ``LOW_LATENCY_OPTIONS``)
                                   for the open, unless the user has set that variable
``udp://127.0.0.1:5600``           MPEG-TS over UDP (``udp://0.0.0.0:PORT`` listens on every interface;
                                   opened with ``LOW_LATENCY_OPTIONS`` unless the variable is set)
``rtsp://host:8554/path``          RTSP (also ``rtsps``, ``rtmp``, ``srt``, ``http(s)``, ``tcp``, ``rtp``
                                   for MPEG-TS in RTP): whatever the FFmpeg backend opens
``video.mp4`` / ``Path``           a video file (ends at end of file)
``0`` / ``"0"`` / ``/dev/video0``  a V4L2 device (index or path)
``jpeg+udp://127.0.0.1:5601``      the SITL's JPEG-over-UDP colour stream
                                   (:class:`~gcs_plugin.jpeg_udp_receiver.JpegUdpReceiver`)
``depth+udp://127.0.0.1:5602``     the SITL's true-depth stream (16-bit PNG, mm; images are uint16 mm)
=================================  ===================================================================

:class:`FrameSource` runs a reader thread that keeps only the newest frame with its receive time; older
frames are dropped, never queued, so a slow consumer always gets the freshest picture. Images are RGB
uint8 (H, W, 3), except from ``depth+udp://`` ((H, W) uint16 millimetres, 0 = invalid).

The parts, one job each: :mod:`gcs_plugin.capture` (source kinds; OpenCV/FFmpeg captures with their
timeouts and options), :mod:`gcs_plugin.jpeg_udp_receiver` (the ``+udp`` streams),
:mod:`gcs_plugin.frame_checks` (a frame against the camera model: :func:`~gcs_plugin.frame_checks.check_frame`,
:func:`~gcs_plugin.frame_checks.to_camera_model`).
"""

from __future__ import annotations

import collections
import math
import threading
import time
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Protocol

import cv2
import numpy.typing as npt

from gcs_plugin.capture import Source, open_capture, source_kind
from gcs_plugin.errors import VideoError
from gcs_plugin.frame_clock import TransportDelay
from gcs_plugin.jpeg_udp_receiver import JpegUdpReceiver

__all__ = ["Frame", "FrameSource", "Source"]




@dataclass(frozen=True)
class Frame:
    """One received frame."""

    image: npt.NDArray[Any]
    """RGB uint8 (H, W, 3); for a ``depth+udp://`` source (H, W) uint16 millimetres (0 = invalid)."""
    seq: int
    """The transport's frame counter (JPEG/UDP header), else frames read since the source opened (1, 2, ...)."""
    capture_time: float | None
    """Sender's capture time, ``time.time()`` seconds, where the transport carries one (JPEG/UDP), else None."""
    receive_time: float
    """``time.monotonic()`` when the reader got the frame: use it for ages and deadlines."""
    receive_wall_time: float
    """``time.time()`` at the same moment: compare with :attr:`capture_time`."""
    delay_s: float = 0.0
    """How much later than the stream's fastest frame of the last 30 s this one arrived, by the sender's
    clock (:mod:`gcs_plugin.frame_clock`): the JPEG/UDP capture time, or the presentation time FFmpeg gives
    an RTP/network stream. 0 where the stream carries no sender time (a V4L2 device, MJPEG over HTTP)."""

    @property
    def taken_time(self) -> float:
        """``time.monotonic()`` when the frame was taken, as far as the stream tells: judge freshness by it."""
        return self.receive_time - self.delay_s

    def age(self, now: float | None = None) -> float:
        """Seconds since the frame was received (monotonic clock)."""
        return (time.monotonic() if now is None else now) - self.receive_time

    @property
    def latency_s(self) -> float | None:
        """Capture-to-receive latency (wall clocks of sender and receiver), where a capture time exists."""
        return None if self.capture_time is None else self.receive_wall_time - self.capture_time



# ---- the newest-frame reader ----------------------------------------------------------------------
class _Reader(Protocol):
    @property
    def lost(self) -> int: ...

    def read(self) -> tuple[npt.NDArray[Any], int | None, float | None] | None: ...

    def close(self) -> None: ...


class _CaptureReader:
    lost = 0

    def __init__(self, cap: cv2.VideoCapture, pace_fps: float | None = None) -> None:
        self.cap = cap
        self.period = 1.0 / pace_fps if pace_fps and 0.0 < pace_fps <= 1000.0 else 0.0
        self.opened_at = self._next = time.monotonic()
        self.got_first = False
        self.stream_time: float | None = None
        """The last frame's presentation time (s) on the stream's clock, where FFmpeg knows one."""

    def read(self) -> tuple[npt.NDArray[Any], int | None, float | None] | None:
        if self.period:  # a file plays at its own frame rate, as a camera would deliver it
            delay = self._next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self._next = max(self._next + self.period, time.monotonic() - self.period)
        try:
            ok, img = self.cap.read()
        except cv2.error:
            return None
        if not ok or img is None or img.size == 0:
            return None
        if img.ndim == 2:
            rgb = cv2.cvtColor(img, cv2.COLOR_GRAY2RGB)
        elif img.shape[2] == 4:
            rgb = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
        else:
            rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        self.got_first = True
        try:
            pos_ms = float(self.cap.get(cv2.CAP_PROP_POS_MSEC))
        except cv2.error:
            pos_ms = 0.0
        self.stream_time = pos_ms / 1000.0 if math.isfinite(pos_ms) and pos_ms > 0 else None
        return rgb, None, None

    def close(self) -> None:
        self.cap.release()


class _UdpReader:
    def __init__(self, receiver: JpegUdpReceiver, timeout_s: float) -> None:
        self.receiver = receiver
        self.timeout_s = timeout_s

    @property
    def lost(self) -> int:
        return self.receiver.lost

    def read(self) -> tuple[npt.NDArray[Any], int | None, float | None] | None:
        got = self.receiver.receive(self.timeout_s)
        return None if got is None else (got.image, got.seq, got.capture_time)

    def close(self) -> None:
        self.receiver.close()


class FrameSource:
    """A reader thread over any source that keeps only the newest :class:`Frame`. A context manager.

    ``start()`` (or ``with``) opens the source at once, so a bad URL or a silent RTP/MPEG-TS sender raises
    :class:`VideoError` before anything else happens (a UDP frame source only binds its port: wait for the
    first frame with :meth:`wait_next`). Then:

    * :meth:`latest` returns the newest frame (never blocks; ``max_age_s`` turns a stale one into None);
    * :meth:`wait_next` blocks until a frame newer than the one given, raising :class:`VideoError` on timeout;
    * :attr:`error` says why frames stopped (``None`` while they flow); :meth:`age` and :meth:`is_stale` say
      how old the newest frame is; :attr:`fps` is the receive rate over the last ``fps_window_s``;
      :attr:`dropped` counts frames replaced by a newer one before anyone took them, :attr:`lost` those the
      transport never delivered (JPEG/UDP frame-counter gaps).

    Until the first frame after an open, reads may fail for up to ``open_timeout_s`` (a receiver that joins
    an H.264 stream waits for the next key frame, at most one GOP). After that, a read that gets nothing for
    ``read_timeout_s`` sets :attr:`error` ("stream ended or dropped"); with
    ``reconnect`` (default: on for network sources, SDP and devices, off for files) the reader then reopens an
    OpenCV source every ``reconnect_delay_s`` (each try bounded by ``open_timeout_s``; an OpenCV capture whose
    read timed out after it had delivered frames does not recover, measured with OpenCV 5.1), and keeps listening on
    a UDP socket, so frames resume when the sender does. Corrupt frames never stop the reader. A video
    file plays at its own frame rate (``pace_files``), not as fast as it decodes, and ends with
    :attr:`error` "stream ended or dropped".
    """

    def __init__(
        self,
        url: Source,
        open_timeout_s: float = 10.0,
        read_timeout_s: float = 1.0,
        reconnect: bool | None = None,
        reconnect_delay_s: float = 0.5,
        decoder_threads: int | None = 1,
        fps_window_s: float = 2.0,
        pace_files: bool = True,
    ) -> None:
        self.url = url
        self.pace_files = pace_files
        self.kind = source_kind(url)
        self.open_timeout_s = open_timeout_s
        self.read_timeout_s = read_timeout_s
        self.reconnect = (self.kind != "file") if reconnect is None else reconnect
        self.reconnect_delay_s = reconnect_delay_s
        self.decoder_threads = decoder_threads
        self.fps_window_s = fps_window_s
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._taken = True
        self._times: collections.deque[float] = collections.deque()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._reader: _Reader | None = None
        self._error: VideoError | None = None
        self._count = 0
        self._lost_before = 0
        self._delay = TransportDelay()
        self._started = time.monotonic()
        self.received = 0
        """Frames received."""
        self.dropped = 0
        """Frames replaced by a newer one before :meth:`latest` / :meth:`wait_next` took them."""
        self.reconnects = 0
        """Times the source was reopened after it stopped."""
        self.read_errors = 0
        """Reads that returned nothing (timeouts, ends, undecodable data)."""

    # ---- life cycle ------------------------------------------------------------------------------
    def __enter__(self) -> FrameSource:
        return self.start()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def _open(self) -> _Reader:
        if self.kind == "frame-udp":
            return _UdpReader(JpegUdpReceiver(str(self.url)), min(self.read_timeout_s, 0.25))
        cap = open_capture(self.url, self.open_timeout_s, self.read_timeout_s, self.decoder_threads)
        pace = cap.get(cv2.CAP_PROP_FPS) if self.kind == "file" and self.pace_files else None
        return _CaptureReader(cap, pace)

    def start(self) -> FrameSource:
        """Open the source (raises :class:`VideoError`) and start the reader thread."""
        if self._thread is not None:
            raise VideoError(self.url, "FrameSource already started")
        self._reader = self._open()
        self._started = time.monotonic()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"video-reader {self.url}", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop the reader and release the source (idempotent; waits at most about one read timeout)."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=self.read_timeout_s + 1.0)
            if not self._thread.is_alive():
                self._thread = None
        # a thread still blocked in an open releases its source itself when that returns

    @property
    def alive(self) -> bool:
        """True while the reader thread runs."""
        return self._thread is not None and self._thread.is_alive()

    # ---- reader thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        reader = self._reader
        last_frame = time.monotonic()
        try:
            while not self._stop.is_set():
                if reader is None:
                    if self._stop.wait(self.reconnect_delay_s):
                        break
                    try:
                        reader = self._open()
                    except VideoError as e:
                        self._set_error(e)
                        continue
                    self._reader = reader
                    self._delay.reset()
                    self.reconnects += 1
                    if self._stop.is_set():
                        break
                got = reader.read()
                now = time.monotonic()
                if got is not None:
                    last_frame = now
                    self._publish(got, now)
                    continue
                self.read_errors += 1
                if self._stop.is_set():
                    break
                if (isinstance(reader, _CaptureReader) and not reader.got_first and self.kind != "file"
                        and now - reader.opened_at < self.open_timeout_s):
                    continue  # joined mid-stream: FFmpeg waits for the next key frame (up to one GOP)
                if now - last_frame >= self.read_timeout_s * 0.95 or isinstance(reader, _CaptureReader):
                    silent = now - last_frame
                    if silent >= self.read_timeout_s * 0.95:
                        problem = f"no frame for {silent:.1f} s (read timeout {self.read_timeout_s:g} s)"
                    else:
                        problem = "the source returned no frame (end of file or read error)"
                    self._set_error(VideoError(self.url, problem + ": stream ended or dropped"))
                    if isinstance(reader, _CaptureReader):
                        self._lost_before += reader.lost
                        reader.close()
                        reader = self._reader = None
                        if not self.reconnect:
                            break
        except Exception as e:  # a bug, not a bad frame: say so instead of dying silently
            self._set_error(VideoError(self.url, f"reader failed: {e!r}"))
            raise
        finally:
            if reader is not None:
                reader.close()
            self._reader = None
            with self._cond:
                if self._error is None and not self._stop.is_set():
                    self._error = VideoError(self.url, "reader stopped")
                self._cond.notify_all()

    def _set_error(self, error: VideoError) -> None:
        with self._cond:
            self._error = error
            self._cond.notify_all()

    def _publish(self, got: tuple[npt.NDArray[Any], int | None, float | None], now: float) -> None:
        image, seq, capture_time = got
        wall = time.time()
        reader = self._reader
        if capture_time is not None:  # the sender's wall clock against ours
            delay = self._delay.update(capture_time, wall)
        elif isinstance(reader, _CaptureReader) and self.kind != "file":  # the stream clock against ours
            delay = self._delay.update(reader.stream_time, now)
        else:
            delay = 0.0
        with self._cond:
            self._count += 1
            frame = Frame(image, self._count if seq is None else seq, capture_time, now, wall, delay)
            if not self._taken:
                self.dropped += 1
            self._latest, self._taken = frame, False
            self.received += 1
            self._error = None
            self._times.append(now)
            while self._times and self._times[0] < now - self.fps_window_s:
                self._times.popleft()
            self._cond.notify_all()

    # ---- consumer side ---------------------------------------------------------------------------
    def latest(self, max_age_s: float | None = None) -> Frame | None:
        """The newest frame (None before the first, or if older than ``max_age_s``). Never blocks."""
        with self._cond:
            frame = self._latest
            if frame is None or (max_age_s is not None and frame.age() > max_age_s):
                return None
            self._taken = True
            return frame

    def wait_next(self, previous: Frame | None = None, timeout_s: float | None = None) -> Frame:
        """Block until a frame other than ``previous`` is the newest; :class:`VideoError` after ``timeout_s``.

        ``timeout_s`` defaults to the read timeout. Also raises when the reader has stopped for good.
        """
        timeout = self.read_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                frame = self._latest
                if frame is not None and frame is not previous:
                    self._taken = True
                    return frame
                if not self.alive:
                    raise self._error or VideoError(self.url, "FrameSource is not running")
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    why = f" ({self._error.problem})" if self._error is not None else ""
                    raise VideoError(self.url, f"no new frame within {timeout:g} s{why}")
                self._cond.wait(remaining)

    @property
    def error(self) -> VideoError | None:
        """Why frames stopped (None while they flow or before the first read fails)."""
        return self._error

    def age(self) -> float | None:
        """Seconds since the newest frame arrived, None before the first."""
        frame = self._latest
        return None if frame is None else frame.age()

    def is_stale(self, max_age_s: float) -> bool:
        """No frame yet, or the newest is older than ``max_age_s``."""
        age = self.age()
        return age is None or age > max_age_s

    @property
    def fps(self) -> float:
        """Frames per second received over the last ``fps_window_s`` (0 when none arrived in it)."""
        with self._cond:
            now = time.monotonic()
            n = sum(1 for t in self._times if t > now - self.fps_window_s)
            span = min(self.fps_window_s, now - self._started)
            return n / span if span > 0 else 0.0

    @property
    def lost(self) -> int:
        """Frames the transport reports as never delivered (JPEG/UDP counter gaps)."""
        reader = self._reader
        return self._lost_before + (reader.lost if reader is not None else 0)

    def stats(self) -> dict[str, Any]:
        """fps, counters, age of the newest frame (s) and the current error, for status lines and logs."""
        age = self.age()
        err = self._error
        return {
            "url": str(self.url), "fps": round(self.fps, 2), "received": self.received, "dropped": self.dropped,
            "lost": self.lost, "reconnects": self.reconnects, "read_errors": self.read_errors,
            "age_s": None if age is None else round(age, 3), "error": None if err is None else str(err),
        }
