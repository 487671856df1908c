"""Low-latency frames over UDP: JPEG colour images and an optional true-depth stream (16-bit PNG, mm).

URL forms (also accepted by ``gcs_plugin.video.FrameSource``)::

    jpeg+udp://HOST[:PORT]     RGB camera, one JPEG per frame          (default port 5601)
    depth+udp://HOST[:PORT]    true depth, one 16-bit PNG in mm/frame  (default port 5602)

The sender sends to ``HOST:PORT``; the receiver binds ``HOST:PORT`` (``0.0.0.0`` listens on every
interface, ``127.0.0.1`` on loopback only). Both streams use the same transport and header and differ
in the ``kind`` field; the scheme only sets the kind a receiver accepts and the default port.

Each frame is split into chunks of at most ``chunk_payload`` bytes (default 60000, so a datagram
stays under UDP's 65507-byte limit; use ~1400 to avoid IP fragmentation on a real network); every
datagram is one 32-byte header followed by the chunk. The header, network byte order, ``struct``
format ``HEADER_FORMAT = "!4sBBHIdHHII"``:

======  ================  ======  =================================================================
offset  field             type    meaning
======  ================  ======  =================================================================
0       magic             4s      ``b"UVOA"``
4       version           B       1
5       kind              B       1 = RGB JPEG (:data:`KIND_JPEG`), 2 = depth PNG16 mm (:data:`KIND_DEPTH_PNG16`)
6       stream_id         H       random per sender; a new id means the sender restarted (counters reset)
8       frame counter     I       frame sequence number, +1 per frame sent (wraps at 2**32)
12      capture time      d       float64 seconds, ``time.time()`` when the frame was captured/rendered
20      chunk index       H       0 .. chunk count - 1
22      chunk count       H       chunks in this frame (1 .. 1024)
24      frame length      I       bytes of the whole encoded frame (all chunks)
28      payload length    I       bytes of this chunk after the header (= datagram length - 32)
======  ================  ======  =================================================================

Chunk ``i`` holds bytes ``[i * chunk, (i + 1) * chunk)`` of the encoded frame; all but the last chunk of a
frame have the same length. Depth: millimetres as uint16, 0 = invalid (no return, beyond the sensor's
range, NaN); depths at or beyond 65.535 m saturate at 65535. :func:`depth_mm_to_m` converts back
(invalid -> ``inf``, as ``SimulatedWorld.rgbd`` reports beyond-range pixels).

The receiver (``gcs_plugin.jpeg_udp_receiver.JpegUdpReceiver``) reassembles the chunks and drops incomplete,
corrupt and stale (older than the newest delivered) frames; datagrams that are not ours are counted
and ignored.
"""

from __future__ import annotations

import math
import random
import socket
import struct
import time
from dataclasses import dataclass
from types import TracebackType
from typing import Any, NamedTuple
from urllib.parse import urlsplit

import cv2
import numpy as np
import numpy.typing as npt

from sim.stream.errors import StreamError

MAGIC = b"UVOA"
VERSION = 1
HEADER_FORMAT = "!4sBBHIdHHII"
HEADER = struct.Struct(HEADER_FORMAT)
HEADER_SIZE = HEADER.size  # 32
KIND_JPEG = 1
KIND_DEPTH_PNG16 = 2
KINDS = (KIND_JPEG, KIND_DEPTH_PNG16)
SCHEMES = {"jpeg+udp": KIND_JPEG, "depth+udp": KIND_DEPTH_PNG16}
"""URL scheme -> kind."""
DEFAULT_PORTS = {KIND_JPEG: 5601, KIND_DEPTH_PNG16: 5602}
MAX_DATAGRAM_PAYLOAD = 65507 - HEADER_SIZE
DEFAULT_CHUNK_PAYLOAD = 60000
MAX_CHUNKS = 1024
MAX_FRAME_BYTES = 32 * 1024 * 1024


class ChunkHeader(NamedTuple):
    """One datagram's header (see the module docstring)."""

    kind: int
    stream_id: int
    seq: int
    capture_time: float
    chunk_index: int
    chunk_count: int
    frame_len: int
    payload_len: int


@dataclass(frozen=True)
class FrameUrl:
    """A parsed ``jpeg+udp://`` / ``depth+udp://`` URL."""

    kind: int
    host: str
    port: int

    def __str__(self) -> str:
        scheme = next(s for s, k in SCHEMES.items() if k == self.kind)
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{scheme}://{host}:{self.port}"


def is_frame_url(url: object) -> bool:
    """True for a string with one of this transport's schemes."""
    return isinstance(url, str) and url.split("://", 1)[0].lower() in SCHEMES and "://" in url


def parse_frame_url(url: str) -> FrameUrl:
    """``jpeg+udp://HOST[:PORT]`` or ``depth+udp://HOST[:PORT]`` -> :class:`FrameUrl` (ValueError if not)."""
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as e:
        raise ValueError(f"bad frame URL {url!r}: {e}") from None
    kind = SCHEMES.get(parts.scheme.lower())
    if kind is None:
        raise ValueError(f"bad frame URL {url!r}: scheme must be one of {', '.join(s + '://' for s in SCHEMES)}")
    if not parts.hostname:
        raise ValueError(f"bad frame URL {url!r}: no host (e.g. {parts.scheme}://127.0.0.1:{DEFAULT_PORTS[kind]})")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise ValueError(f"bad frame URL {url!r}: only {parts.scheme}://HOST[:PORT] is accepted")
    if port == 0:
        raise ValueError(f"bad frame URL {url!r}: port 0")
    return FrameUrl(kind, parts.hostname, port if port is not None else DEFAULT_PORTS[kind])


def pack_chunks(
    kind: int, stream_id: int, seq: int, capture_time: float, data: bytes, chunk_payload: int = DEFAULT_CHUNK_PAYLOAD
) -> list[bytes]:
    """The datagrams of one encoded frame."""
    if not 1 <= chunk_payload <= MAX_DATAGRAM_PAYLOAD:
        raise ValueError(f"chunk_payload must be in 1..{MAX_DATAGRAM_PAYLOAD}, got {chunk_payload}")
    count = max(1, math.ceil(len(data) / chunk_payload))
    if count > MAX_CHUNKS or len(data) > MAX_FRAME_BYTES:
        raise ValueError(f"encoded frame of {len(data)} bytes needs {count} chunks (at most {MAX_CHUNKS})")
    out = []
    seq &= 0xFFFFFFFF
    for i in range(count):
        payload = data[i * chunk_payload : (i + 1) * chunk_payload]
        head = HEADER.pack(MAGIC, VERSION, kind, stream_id, seq, capture_time, i, count, len(data), len(payload))
        out.append(head + payload)
    return out


def parse_datagram(datagram: bytes) -> tuple[ChunkHeader, memoryview] | None:
    """Header and payload of one datagram, or ``None`` if it is not a valid datagram of ours."""
    if len(datagram) < HEADER_SIZE:
        return None
    magic, version, kind, stream_id, seq, ctime, index, count, frame_len, payload_len = HEADER.unpack_from(datagram)
    if magic != MAGIC or version != VERSION or kind not in KINDS:
        return None
    if not (1 <= count <= MAX_CHUNKS and index < count and 0 < frame_len <= MAX_FRAME_BYTES):
        return None
    if payload_len != len(datagram) - HEADER_SIZE or payload_len > frame_len or not math.isfinite(ctime):
        return None
    if count == 1 and payload_len != frame_len:
        return None
    return ChunkHeader(kind, stream_id, seq, ctime, index, count, frame_len, payload_len), memoryview(datagram)[
        HEADER_SIZE:
    ]


# ---- encodings -----------------------------------------------------------------------------------
def encode_jpeg(rgb: npt.NDArray[np.uint8], quality: int = 80) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes."""
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise StreamError(f"JPEG stream expects (H, W, 3) uint8 RGB, got {arr.shape} {arr.dtype}")
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(arr, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise StreamError("JPEG encoding failed")
    return bytes(buf)


def depth_m_to_mm(depth_m: npt.ArrayLike) -> npt.NDArray[np.uint16]:
    """Depth in metres -> uint16 millimetres (rounded); non-finite or <= 0 -> 0 (invalid); saturates at 65535."""
    d = np.asarray(depth_m, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0.0)
    mm = np.rint(np.where(valid, d, 0.0) * 1000.0)
    mm = np.where(valid, np.clip(mm, 1.0, 65535.0), 0.0)
    return mm.astype(np.uint16)


def depth_mm_to_m(depth_mm: npt.ArrayLike, invalid: float = math.inf) -> npt.NDArray[np.float32]:
    """uint16 millimetres -> float32 metres; 0 (invalid) -> ``invalid`` (default ``inf``)."""
    mm = np.asarray(depth_mm)
    return np.where(mm == 0, np.float32(invalid), mm.astype(np.float32) / np.float32(1000.0)).astype(np.float32)


def encode_depth_png16(depth: npt.ArrayLike) -> bytes:
    """(H, W) depth -> 16-bit PNG of millimetres. uint16 input is taken as mm already, floats as metres."""
    arr = np.asarray(depth)
    if arr.ndim != 2:
        raise StreamError(f"depth stream expects an (H, W) array, got shape {arr.shape}")
    mm = arr if arr.dtype == np.uint16 else depth_m_to_mm(arr)
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(mm), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise StreamError("PNG encoding failed")
    return bytes(buf)


def decode_payload(kind: int, data: bytes) -> npt.NDArray[np.generic] | None:
    """Encoded frame -> (H, W, 3) uint8 RGB (JPEG) or (H, W) uint16 mm (depth); ``None`` if corrupt."""
    buf = np.frombuffer(data, np.uint8)
    try:
        if kind == KIND_JPEG:
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
            if img is None or img.ndim != 3 or img.shape[2] != 3:
                return None
            return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        if kind == KIND_DEPTH_PNG16:
            img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
            if img is None or img.ndim != 2 or img.dtype != np.uint16:
                return None
            return img
    except cv2.error:
        return None
    return None


# ---- sender --------------------------------------------------------------------------------------
class _UdpFrameSender:
    kind: int = KIND_JPEG

    def __init__(self, url: str, chunk_payload: int = DEFAULT_CHUNK_PAYLOAD) -> None:
        try:
            parsed = parse_frame_url(url)
        except ValueError as e:
            raise StreamError(str(e)) from None
        if parsed.kind != self.kind:
            raise StreamError(f"{type(self).__name__} needs a {FrameUrl(self.kind, 'HOST', 1)} URL, got {url!r}")
        if not 1 <= chunk_payload <= MAX_DATAGRAM_PAYLOAD:
            raise StreamError(f"chunk_payload must be in 1..{MAX_DATAGRAM_PAYLOAD}, got {chunk_payload}")
        self.url = parsed
        self.chunk_payload = chunk_payload
        self.stream_id = random.getrandbits(16)
        self.seq = 0
        """Frame counter of the next frame."""
        self.frames_sent = 0
        self.send_errors = 0
        """Datagrams the OS refused (buffer full, no route): those frames are lost, the caller never waits."""
        try:
            infos = socket.getaddrinfo(parsed.host, parsed.port, type=socket.SOCK_DGRAM)
        except OSError as e:
            raise StreamError(f"cannot resolve {parsed}: {e}") from e
        family, _, _, _, addr = infos[0]
        self._addr: tuple[Any, ...] = tuple(addr)
        self._sock: socket.socket | None = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        self._sock.setblocking(False)

    def __enter__(self) -> _UdpFrameSender:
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

    def send_encoded(self, data: bytes, capture_time: float | None = None) -> int:
        """Send one already-encoded frame; returns its frame counter."""
        if self._sock is None:
            raise StreamError(f"sender for {self.url} is closed")
        ctime = time.time() if capture_time is None else float(capture_time)
        seq = self.seq
        self.seq = (self.seq + 1) & 0xFFFFFFFF
        for datagram in pack_chunks(self.kind, self.stream_id, seq, ctime, data, self.chunk_payload):
            try:
                self._sock.sendto(datagram, self._addr)
            except OSError:  # BlockingIOError (buffer full), ECONNREFUSED, ENETUNREACH: drop, never stall
                self.send_errors += 1
                break
        self.frames_sent += 1
        return seq


class JpegUdpSender(_UdpFrameSender):
    """RGB frames as JPEG over UDP to ``jpeg+udp://HOST:PORT``. A context manager.

    ``send(rgb, capture_time)`` encodes (~1-2 ms at 320x240) and sends at once; it never blocks on the
    network (a datagram the OS cannot take is dropped and counted in :attr:`send_errors`).
    """

    kind = KIND_JPEG

    def __init__(
        self, url: str = "jpeg+udp://127.0.0.1:5601", quality: int = 80, chunk_payload: int = DEFAULT_CHUNK_PAYLOAD
    ) -> None:
        if not 1 <= quality <= 100:
            raise StreamError(f"JPEG quality must be in 1..100, got {quality}")
        super().__init__(url, chunk_payload)
        self.quality = quality

    def send(self, rgb: npt.NDArray[np.uint8], capture_time: float | None = None) -> int:
        """Send one (H, W, 3) uint8 RGB frame stamped ``capture_time`` (``time.time()`` s; default now)."""
        return self.send_encoded(encode_jpeg(rgb, self.quality), capture_time)


class DepthUdpSender(_UdpFrameSender):
    """True depth as 16-bit PNG (mm, 0 = invalid) over UDP to ``depth+udp://HOST:PORT``."""

    kind = KIND_DEPTH_PNG16

    def __init__(self, url: str = "depth+udp://127.0.0.1:5602", chunk_payload: int = DEFAULT_CHUNK_PAYLOAD) -> None:
        super().__init__(url, chunk_payload)

    def send(self, depth: npt.ArrayLike, capture_time: float | None = None) -> int:
        """Send one (H, W) depth frame: float metres (``inf``/NaN = invalid) or uint16 mm."""
        return self.send_encoded(encode_depth_png16(depth), capture_time)
