"""Receiver of the SITL's JPEG-over-UDP colour and true-depth streams (``jpeg+udp://``, ``depth+udp://``).

The wire format and the URL forms live with the sender, :mod:`sim.stream.jpeg_udp`; this side
reassembles chunked frames, keeps only the newest complete one and counts what it dropped and why.
:class:`gcs_plugin.video.FrameSource` reads these URLs through :class:`JpegUdpReceiver`.
"""

from __future__ import annotations

import socket
import time
from types import TracebackType
from typing import Any, NamedTuple

import numpy.typing as npt

from gcs_plugin.errors import VideoError
from sim.stream.jpeg_udp import FrameUrl, decode_payload, parse_datagram, parse_frame_url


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

