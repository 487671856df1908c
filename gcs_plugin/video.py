"""Video input of the ground-station plugin: any OpenCV/FFmpeg source and the SITL's JPEG-over-UDP.

Sources (``url``), as accepted by :func:`open_capture` and :class:`FrameSource`:

=================================  ===================================================================
``/path/to/stream.sdp``            RTP (PX4 camera convention: H.264 on UDP 5600) described by an SDP
                                   file; ``OPENCV_FFMPEG_CAPTURE_OPTIONS`` is set to
                                   ``protocol_whitelist;file,rtp,udp`` (+ :data:`LOW_LATENCY_OPTIONS`)
                                   for the open, unless the user has set that variable
``udp://127.0.0.1:5600``           MPEG-TS over UDP (``udp://0.0.0.0:PORT`` listens on every interface;
                                   opened with :data:`LOW_LATENCY_OPTIONS` unless the variable is set)
``rtsp://host:8554/path``          RTSP (also ``rtsps``, ``rtmp``, ``srt``, ``http(s)``, ``tcp``, ``rtp``
                                   for MPEG-TS in RTP): whatever the FFmpeg backend opens
``video.mp4`` / ``Path``           a video file (ends at end of file)
``0`` / ``"0"`` / ``/dev/video0``  a V4L2 device (index or path)
``jpeg+udp://127.0.0.1:5601``      the SITL's JPEG-over-UDP colour stream (:class:`JpegUdpReceiver`)
``depth+udp://127.0.0.1:5602``     the SITL's true-depth stream (16-bit PNG, mm; images are uint16 mm)
=================================  ===================================================================

OpenCV's FFmpeg backend blocks forever in ``open``/``read`` unless ``CAP_PROP_OPEN_TIMEOUT_MSEC`` and
``CAP_PROP_READ_TIMEOUT_MSEC`` are given, so :func:`open_capture` always sets both. (V4L2: the read timeout
is set where the backend supports it; OpenCV's V4L2 ``select()`` otherwise gives up after 10 s.)
FFmpeg's own log (e.g. ``non-existing PPS`` while joining an H.264 stream between key frames) goes to
stderr; ``OPENCV_FFMPEG_LOGLEVEL=8`` in the environment before the first open silences it.

:class:`FrameSource` runs a reader thread that keeps only the newest frame with its receive time; older
frames are dropped, never queued, so a slow consumer always gets the freshest picture. Images are RGB
uint8 (H, W, 3), except from ``depth+udp://`` ((H, W) uint16 millimetres, 0 = invalid).
:func:`to_camera_model` brings a frame of any size to the :class:`~flight.camera.CameraModel`'s size.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from gcs_plugin.errors import VideoError
from gcs_plugin.frame_clock import TransportDelay

if TYPE_CHECKING:
    from sim.stream.jpeg_udp import FrameUrl

Source = str | int | os.PathLike[str]
"""A video source: URL, file path, SDP path, or V4L2 device index."""

LOW_LATENCY_OPTIONS = "fflags;nobuffer|analyzeduration;200000"
"""Probe 0.2 s of stream instead of FFmpeg's 5 s: the open is faster and the ~1 s of frames FFmpeg would
otherwise buffer while probing (and then return, stale, as the first reads) is not there."""
SDP_CAPTURE_OPTIONS = "protocol_whitelist;file,rtp,udp|" + LOW_LATENCY_OPTIONS
CAPTURE_OPTIONS_ENV = "OPENCV_FFMPEG_CAPTURE_OPTIONS"
NETWORK_SCHEMES = frozenset({"udp", "rtp", "rtsp", "rtsps", "rtmp", "rtmps", "srt", "tcp", "http", "https"})
_ENV_LOCK = threading.Lock()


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


# ---- OpenCV / FFmpeg sources ----------------------------------------------------------------------
def source_kind(url: Source) -> str:
    """``"v4l2"``, ``"sdp"``, ``"frame-udp"`` (jpeg+udp / depth+udp), ``"network"`` or ``"file"``.

    Raises :class:`VideoError` for an empty URL or an unknown scheme.
    """
    if isinstance(url, bool):
        raise VideoError(url, "not a video source")
    if isinstance(url, int):
        return "v4l2"
    text = os.fspath(url)
    if not text.strip():
        raise VideoError(url, "empty video URL")
    if text.isdigit() or text.startswith("/dev/"):
        return "v4l2"
    if "://" in text:
        scheme = text.split("://", 1)[0].lower()
        if scheme in ("jpeg+udp", "depth+udp"):
            return "frame-udp"
        if scheme in NETWORK_SCHEMES:
            return "network"
        if scheme == "file":
            return "sdp" if text.lower().endswith(".sdp") else "file"
        raise VideoError(
            url, f"unsupported URL scheme {scheme!r} (use an .sdp file, udp://, rtsp://, a file, a V4L2 device, "
            "jpeg+udp:// or depth+udp://)"
        )
    return "sdp" if text.lower().endswith(".sdp") else "file"


def _local_path(text: str) -> str:
    return text[len("file://") :] if text.lower().startswith("file://") else text


@contextlib.contextmanager
def _capture_options(options: str | None) -> Iterator[bool]:
    """Set ``OPENCV_FFMPEG_CAPTURE_OPTIONS`` for one open unless the user set it; yields whether we did."""
    with _ENV_LOCK:
        if options is None or os.environ.get(CAPTURE_OPTIONS_ENV):
            yield False
            return
        os.environ[CAPTURE_OPTIONS_ENV] = options
        try:
            yield True
        finally:
            os.environ.pop(CAPTURE_OPTIONS_ENV, None)


def open_capture(
    url: Source, open_timeout_s: float = 10.0, read_timeout_s: float = 1.0, decoder_threads: int | None = 1
) -> cv2.VideoCapture:
    """An opened ``cv2.VideoCapture`` for ``url`` with open and read timeouts set; :class:`VideoError` if not.

    ``decoder_threads`` sets the FFmpeg decoder's thread count (``CAP_PROP_N_THREADS``); the default 1 avoids
    the frame delay of frame-threaded decoding at these small sizes (``None`` leaves OpenCV's default).
    The returned capture yields BGR frames, as OpenCV does; :class:`FrameSource` converts to RGB.
    """
    if not (open_timeout_s > 0 and read_timeout_s > 0):
        raise VideoError(url, f"timeouts must be positive, got open {open_timeout_s} s, read {read_timeout_s} s")
    kind = source_kind(url)
    if kind == "frame-udp":
        raise VideoError(url, "a jpeg+udp:// or depth+udp:// stream is not an OpenCV source: use FrameSource "
                         "or JpegUdpReceiver")
    params = [
        cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, max(1, round(open_timeout_s * 1000)),
        cv2.CAP_PROP_READ_TIMEOUT_MSEC, max(1, round(read_timeout_s * 1000)),
    ]
    if decoder_threads is not None and kind != "v4l2":
        params += [cv2.CAP_PROP_N_THREADS, int(decoder_threads)]
    if kind == "v4l2":
        return _open_v4l2(url, read_timeout_s)
    assert not isinstance(url, int)
    text = os.fspath(url)
    hint = ""
    if kind in ("sdp", "file"):
        path = Path(_local_path(text))
        if not path.is_file():
            what = "SDP file" if kind == "sdp" else "video file"
            raise VideoError(url, f"{what} not found (is the stream running? the SITL writes the SDP on start)")
        text = str(path)
    started = time.monotonic()
    if kind == "sdp":
        options: str | None = SDP_CAPTURE_OPTIONS
    elif text.lower().startswith("udp://"):
        options = LOW_LATENCY_OPTIONS
    else:
        options = None
    try:
        with _capture_options(options) as ours:
            cap = cv2.VideoCapture(text, cv2.CAP_FFMPEG, params)
        if kind == "sdp" and not ours:
            hint = (f"; note: {CAPTURE_OPTIONS_ENV} is set by the environment and must contain "
                    "protocol_whitelist;file,rtp,udp for RTP")
    except cv2.error as e:
        raise VideoError(url, f"OpenCV cannot open it: {e}") from None
    # FFmpeg "opens" an SDP whose sender is silent once the open timeout passes, without a picture size
    no_picture = cap.isOpened() and cap.get(cv2.CAP_PROP_FRAME_WIDTH) <= 0
    if not cap.isOpened() or no_picture:
        cap.release()
        waited = time.monotonic() - started
        if no_picture or waited >= 0.8 * open_timeout_s:
            problem = f"no video within the open timeout of {open_timeout_s:g} s (is the sender running?)"
        else:
            problem = "FFmpeg cannot open it (wrong URL, format or codec, or the port is in use)"
        raise VideoError(url, problem + hint)
    return cap


def _open_v4l2(url: Source, read_timeout_s: float) -> cv2.VideoCapture:
    device: int | str = url if isinstance(url, int) else os.fspath(url)
    if isinstance(device, str) and device.isdigit():
        device = int(device)
    try:
        cap = cv2.VideoCapture(device, cv2.CAP_V4L2)
    except cv2.error as e:
        raise VideoError(url, f"OpenCV cannot open the V4L2 device: {e}") from None
    if not cap.isOpened():
        cap.release()
        raise VideoError(url, "cannot open the V4L2 device (missing, busy, or no permission)")
    cap.set(cv2.CAP_PROP_READ_TIMEOUT_MSEC, max(1, round(read_timeout_s * 1000)))
    return cap


# ---- JPEG / depth over UDP ------------------------------------------------------------------------
class ReceivedFrame(NamedTuple):
    """One frame from :meth:`JpegUdpReceiver.receive`."""

    kind: int
    """1 = RGB JPEG, 2 = depth PNG16 (see :mod:`sim.stream.jpeg_udp`)."""
    image: npt.NDArray[Any]
    """(H, W, 3) uint8 RGB, or (H, W) uint16 millimetres for depth."""
    seq: int
    capture_time: float
    stream_id: int


class _Partial:
    __slots__ = ("capture_time", "chunks", "count", "frame_len", "have")

    def __init__(self, capture_time: float, count: int, frame_len: int) -> None:
        self.capture_time = capture_time
        self.count = count
        self.frame_len = frame_len
        self.chunks: list[bytes | None] = [None] * count
        self.have = 0


def _newer(a: int, b: int) -> bool:
    """Serial-number order of 32-bit frame counters: is ``a`` after ``b``?"""
    return 0 < ((a - b) & 0xFFFFFFFF) < 0x80000000


class JpegUdpReceiver:
    """Receiver of ``jpeg+udp://`` / ``depth+udp://`` (format: :mod:`sim.stream.jpeg_udp`). A context manager.

    Binds ``HOST:PORT`` of the URL. :meth:`receive` returns the newest complete, decodable frame: it
    reassembles chunks, drops frames with missing chunks (``incomplete``), frames older than the newest
    delivered (``stale``), undecodable ones (``corrupt``) and complete frames overtaken by a newer one
    already waiting in the socket (``superseded``); it never raises on a bad datagram, it counts it
    (``garbage``: not our format; ``wrong_kind``: the other stream's kind). ``lost`` counts frame
    numbers that never arrived complete and decodable (counter gaps and corrupt frames; superseded
    frames arrived and are not lost). A new ``stream_id`` (sender restarted) resets the counters' order.
    """

    MAX_PARTIALS = 4
    """Frames reassembled at once; an older incomplete frame is dropped when a fifth begins."""

    def __init__(self, url: str = "jpeg+udp://127.0.0.1:5601", rcvbuf_bytes: int = 4 << 20) -> None:
        from sim.stream.jpeg_udp import parse_frame_url  # the wire format lives with the sender

        try:
            self.url: FrameUrl = parse_frame_url(url)
        except ValueError as e:
            raise VideoError(url, str(e)) from None
        self.kind = self.url.kind
        try:
            infos = socket.getaddrinfo(self.url.host, self.url.port, type=socket.SOCK_DGRAM)
            family, _, _, _, addr = infos[0]
            sock = socket.socket(family, socket.SOCK_DGRAM)
        except OSError as e:
            raise VideoError(url, f"cannot resolve or create a UDP socket: {e}") from None
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf_bytes)
            sock.bind(addr)
        except OSError as e:
            sock.close()
            raise VideoError(url, f"cannot listen on {self.url.host}:{self.url.port}: {e}") from None
        self._sock: socket.socket | None = sock
        self._stream_id: int | None = None
        self._last_seq: int | None = None
        self._partials: dict[int, _Partial] = {}
        self.datagrams = 0
        self.frames = 0
        self.garbage = 0
        self.wrong_kind = 0
        self.stale = 0
        self.incomplete = 0
        self.corrupt = 0
        self.superseded = 0
        self.duplicates = 0
        self.lost = 0
        self.restarts = 0

    @property
    def port(self) -> int:
        """The bound UDP port."""
        assert self._sock is not None
        return int(self._sock.getsockname()[1])

    def stats(self) -> dict[str, int]:
        """The counters, by name."""
        names = ("datagrams", "frames", "garbage", "wrong_kind", "stale", "incomplete", "corrupt", "superseded",
                 "duplicates", "lost", "restarts")
        return {n: int(getattr(self, n)) for n in names}

    def __enter__(self) -> JpegUdpReceiver:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _feed(self, datagram: bytes) -> tuple[int, float, int, bytes] | None:
        """Take one datagram; returns (seq, capture_time, stream_id, data) when it completes a frame."""
        from sim.stream.jpeg_udp import parse_datagram

        parsed = parse_datagram(datagram)
        if parsed is None:
            self.garbage += 1
            return None
        h, payload = parsed
        if h.kind != self.kind:
            self.wrong_kind += 1
            return None
        if h.stream_id != self._stream_id:
            if self._stream_id is not None:
                self.restarts += 1
                self.incomplete += len(self._partials)
            self._stream_id, self._last_seq = h.stream_id, None
            self._partials.clear()
        if self._last_seq is not None and not _newer(h.seq, self._last_seq):
            self.stale += 1
            return None
        part = self._partials.get(h.seq)
        if part is None:
            if len(self._partials) >= self.MAX_PARTIALS:
                oldest = min(self._partials, key=lambda s: (s - h.seq) & 0xFFFFFFFF)
                del self._partials[oldest]
                self.incomplete += 1
            part = self._partials[h.seq] = _Partial(h.capture_time, h.chunk_count, h.frame_len)
        elif (part.count, part.frame_len, part.capture_time) != (h.chunk_count, h.frame_len, h.capture_time):
            self.garbage += 1  # a chunk that contradicts its frame's other chunks
            return None
        if part.chunks[h.chunk_index] is not None:
            self.duplicates += 1
            return None
        part.chunks[h.chunk_index] = bytes(payload)
        part.have += 1
        if part.have < part.count:
            return None
        del self._partials[h.seq]
        data = b"".join(c for c in part.chunks if c is not None)
        if len(data) != part.frame_len:
            self.corrupt += 1
            return None
        for s in [s for s in self._partials if _newer(h.seq, s)]:
            del self._partials[s]
            self.incomplete += 1
        if self._last_seq is not None:
            self.lost += ((h.seq - self._last_seq) & 0xFFFFFFFF) - 1
        self._last_seq = h.seq
        return h.seq, part.capture_time, h.stream_id, data

    def receive(self, timeout_s: float) -> ReceivedFrame | None:
        """The next complete frame (the newest one waiting), or ``None`` after ``timeout_s`` without one."""
        from sim.stream.jpeg_udp import decode_payload

        if self._sock is None:
            raise VideoError(self.url, "receiver is closed")
        sock = self._sock
        deadline = time.monotonic() + max(0.0, timeout_s)
        best: tuple[int, float, int, bytes] | None = None
        while True:
            if best is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                sock.settimeout(remaining)
            else:
                sock.settimeout(0.0)  # drain what is already waiting, keep the newest complete frame
            try:
                datagram = sock.recv(65536)
            except (BlockingIOError, TimeoutError):
                datagram = None
            except OSError:  # e.g. ECONNREFUSED from an ICMP error: not fatal for a UDP listener
                self.garbage += 1
                continue
            if datagram is not None:
                self.datagrams += 1
                done = self._feed(datagram)
                if done is not None:
                    if best is not None:
                        self.superseded += 1
                    best = done
                continue
            if best is None:
                return None
            seq, ctime, sid, data = best
            best = None
            image = decode_payload(self.kind, data)
            if image is None:
                self.corrupt += 1
                self.lost += 1
                continue
            self.frames += 1
            return ReceivedFrame(self.kind, image, seq, ctime, sid)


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


# ---- frames to the camera model -------------------------------------------------------------------
MIN_FRAME_SIDE = 84
"""Smallest usable frame side after the crop to the camera's aspect ratio: the observation's (84 px)."""


def check_frame(
    frame: Frame | npt.NDArray[Any], camera: CameraModel, url: Source, *, depth: bool,
    min_side: int = MIN_FRAME_SIDE,
) -> None:
    """:class:`VideoError` unless the frame can feed the pipeline; call it on the first frame, before take-off.

    ``depth`` False (predicted depth): an RGB ``uint8 (H, W, 3)`` image; True (the SITL's true depth): a
    ``uint16 (H, W)`` millimetre image. Either must be at least ``min_side`` pixels on both sides after
    :func:`to_camera_model`'s centre crop: a smaller frame would be upscaled into an observation that holds
    less than it pretends (a thumbnail stream, or a camera set to the wrong resolution).
    """
    image = frame.image if isinstance(frame, Frame) else np.asarray(frame)
    shape = f"shape {tuple(image.shape)}"
    if depth:
        if image.ndim != 2 or image.dtype != np.uint16:
            raise VideoError(url, f"true depth needs (H, W) uint16 millimetre frames (a depth+udp:// stream), got "
                             f"{shape} {image.dtype}; a colour camera needs --depth-source predicted")
    elif image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise VideoError(url, f"predicted depth needs (H, W, 3) uint8 colour frames, got {shape} {image.dtype}"
                         + ("; a true-depth stream needs --depth-source true" if image.ndim == 2 else ""))
    h, w = image.shape[:2]
    if w / max(h, 1) >= camera.aspect:  # the crop of to_camera_model: trim the wider dimension
        crop_w, crop_h = min(w, round(h * camera.aspect)), h
    else:
        crop_w, crop_h = w, min(h, round(w / camera.aspect))
    if min(crop_w, crop_h) < min_side:
        raise VideoError(url, f"frames of {w}x{h} are too small: the pipeline needs at least {min_side} px on each "
                         f"side once cropped to the camera model's aspect ratio ({camera.width}x{camera.height}), "
                         f"these give {crop_w}x{crop_h}; set the camera to a larger resolution")


def to_camera_model(frame: Frame | npt.NDArray[Any], camera: CameraModel) -> npt.NDArray[Any]:
    """The frame's image at ``camera.width x camera.height``.

    First a centre crop to the camera's aspect ratio (the wider dimension is trimmed equally on both sides;
    nothing is padded or stretched), then ``cv2.resize`` with ``INTER_AREA`` for colour images and
    ``INTER_NEAREST`` for single-channel depth (no averaging across depth edges or with invalid zeros).
    An image already at the camera's size is returned unchanged (no copy). The crop assumes the source
    camera has square pixels; its field of view after the crop should match the ``CameraModel``'s.
    """
    image = frame.image if isinstance(frame, Frame) else np.asarray(frame)
    if image.ndim not in (2, 3) or image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"expected an (H, W) or (H, W, C) image, got shape {image.shape}")
    h, w = image.shape[:2]
    if (w, h) == (camera.width, camera.height):
        return image
    target = camera.width / camera.height
    if w / h > target:  # too wide: trim the sides
        cw = max(1, min(w, round(h * target)))
        x0 = (w - cw) // 2
        image = image[:, x0 : x0 + cw]
    elif w / h < target:  # too tall: trim top and bottom
        ch = max(1, min(h, round(w / target)))
        y0 = (h - ch) // 2
        image = image[y0 : y0 + ch]
    interp = cv2.INTER_NEAREST if image.ndim == 2 else cv2.INTER_AREA
    return cv2.resize(np.ascontiguousarray(image), (camera.width, camera.height), interpolation=interp)


def psnr(a: npt.ArrayLike, b: npt.ArrayLike) -> float:
    """Peak signal-to-noise ratio (dB) of two uint8 images of the same shape (``inf`` if identical)."""
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError(f"shapes differ: {x.shape} vs {y.shape}")
    mse = float(np.mean((x - y) ** 2))
    return math.inf if mse == 0 else 10.0 * math.log10(255.0**2 / mse)
