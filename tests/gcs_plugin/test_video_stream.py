"""Camera streams end to end over real loopback UDP: RTP/H.264 through Debian's ffmpeg, MPEG-TS, JPEG/UDP, depth.

Frames are rendered by the simulated world; received frames are matched to the rendered ones by an index
drawn into the picture (``sim.stream.stamped.embed_timestamp``) and compared by PSNR.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "8")  # FFmpeg's join-time "non-existing PPS" chatter

import math
import shutil
import signal
import socket
import struct
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from processes import alive

from flight.camera import CameraModel
from gcs_plugin.capture import CAPTURE_OPTIONS_ENV, open_capture, source_kind
from gcs_plugin.errors import PluginError, VideoError
from gcs_plugin.frame_checks import psnr, to_camera_model
from gcs_plugin.jpeg_udp_receiver import JpegUdpReceiver
from gcs_plugin.video import Frame, FrameSource
from sim.stream.errors import StreamError
from sim.stream.jpeg_udp import (
    HEADER_FORMAT,
    HEADER_SIZE,
    KIND_DEPTH_PNG16,
    KIND_JPEG,
    MAGIC,
    DepthUdpSender,
    JpegUdpSender,
    depth_mm_to_m,
    encode_jpeg,
    pack_chunks,
    parse_frame_url,
)
from sim.stream.rtp import RtpH264Streamer
from sim.stream.stamped import embed_timestamp, read_timestamp

ROOT = Path(__file__).resolve().parents[2]


def require_ffmpeg() -> None:
    """The set-up command installs Debian's ffmpeg (with libx264), so a missing one fails the RTP/H.264 tests
    rather than skipping the camera stream a real SITL flight uses."""
    assert shutil.which("ffmpeg") is not None, "ffmpeg is not installed (the README's set-up installs it)"


W, H = 320, 240


# ---- helpers -------------------------------------------------------------------------------------
def free_udp_port(pair: bool = False) -> int:
    """A UDP port free on loopback now (and port + 1 too, for RTP's RTCP, with ``pair``)."""
    for _ in range(200):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        if port % 2 or port > 65000:
            continue
        if not pair:
            return port
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s2:
                s2.bind(("127.0.0.1", port + 1))
            return port
        except OSError:
            continue
    raise RuntimeError("no free UDP port")


class Pump:
    """Calls ``send(frame_index)`` at ``fps`` in a thread until stopped."""

    def __init__(self, send: Callable[[int], Any], fps: float = 30.0) -> None:
        self.send = send
        self.fps = fps
        self.count = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> Pump:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.send(self.count)
            self.count += 1
            next_t += 1.0 / self.fps
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)


@pytest.fixture(scope="module")
def rendered() -> list[tuple[np.ndarray, np.ndarray]]:
    """Six (rgb, depth) camera frames of Env-1 from the spawn area, turning on the spot."""
    from sim.simworld import SimulatedWorld
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    with SimulatedWorld(load_world(world_path("Env-1"))) as world:
        s = world.world.spawn
        out = []
        for k in range(6):
            world.place_drone(((s.x[0] + s.x[1]) / 2, (s.y[0] + s.y[1]) / 2, -math.pi + k * math.pi / 3), 1.2)
            rgb, depth = world.rgbd(W, H)
            out.append((np.array(rgb), np.array(depth)))
    return out


@pytest.fixture(scope="module")
def indexed(rendered: list[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
    """The rendered frames with their index drawn in the top band (to match them after a lossy codec)."""
    return [embed_timestamp(rgb.copy(), i) for i, (rgb, _) in enumerate(rendered)]


def match_psnr(received: list[np.ndarray], reference: list[np.ndarray]) -> list[float]:
    scores = []
    for img in received:
        idx = read_timestamp(img)
        if idx is not None and idx < len(reference):
            scores.append(psnr(img, reference[idx]))
    return scores


@pytest.fixture()
def rtp(tmp_path: Path, indexed: list[np.ndarray]) -> Iterator[tuple[RtpH264Streamer, Pump]]:
    """A running RTP/H.264 streamer fed by a pump cycling through the indexed frames (each held 2 frames)."""
    require_ffmpeg()
    port = free_udp_port(pair=True)
    with RtpH264Streamer(W, H, 30, port=port, sdp_path=tmp_path / "cam.sdp") as streamer:
        pump = Pump(lambda i: streamer.send(indexed[(i // 2) % len(indexed)])).start()
        try:
            yield streamer, pump
        finally:
            pump.stop()


# ---- RTP / H.264 ---------------------------------------------------------------------------------
def test_rtp_h264_received_by_opencv_matches_rendered(rtp: tuple[RtpH264Streamer, Pump], indexed: list) -> None:
    streamer, _ = rtp
    sdp = streamer.sdp_path.read_text()
    assert "H264/90000" in sdp and f"m=video {streamer.port} RTP/AVP" in sdp
    before = os.environ.get(CAPTURE_OPTIONS_ENV)
    cap = open_capture(streamer.sdp_path, open_timeout_s=8.0, read_timeout_s=2.0)  # joins mid-stream
    assert os.environ.get(CAPTURE_OPTIONS_ENV) == before  # set for the open only
    try:
        received = []
        for _ in range(45):
            ok, bgr = cap.read()
            assert ok
            received.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    finally:
        cap.release()
    assert received[0].shape == (H, W, 3)
    scores = match_psnr(received, indexed)
    assert len(scores) >= 40, f"only {len(scores)} of 45 frames carried a readable index"
    assert min(scores) > 28.0 and float(np.median(scores)) > 30.0, scores
    assert len({read_timestamp(img) for img in received}) >= 5  # the content really changes
    assert streamer.sent > 45 and streamer.running


def test_rtp_frame_source_reports_a_stopped_stream_and_recovers(rtp: tuple[RtpH264Streamer, Pump]) -> None:
    streamer, pump = rtp
    src = FrameSource(streamer.sdp_path, open_timeout_s=8.0, read_timeout_s=0.5, reconnect_delay_s=0.2,
                      fps_window_s=1.0)
    with src:
        frame = src.wait_next(None, timeout_s=5.0)
        for _ in range(20):  # the first frames come in a burst: those FFmpeg buffered while it opened
            frame = src.wait_next(frame, timeout_s=2.0)
        assert frame.image.shape == (H, W, 3) and frame.capture_time is None
        assert 0.0 <= frame.age() < 0.5
        time.sleep(1.2)
        assert 20 <= src.fps <= 40, src.stats()
        pump.stop()  # the sender goes silent; ffmpeg keeps running
        t0 = time.monotonic()
        with pytest.raises(VideoError, match=r"no new frame within") as err:
            while True:  # frames already decoded may still come; then the wait must give up, not hang
                frame = src.wait_next(frame, timeout_s=1.0)
        assert time.monotonic() - t0 < 4.0
        assert str(streamer.sdp_path) in str(err.value) and isinstance(err.value, PluginError)
        assert src.is_stale(0.3) and src.latest(max_age_s=0.3) is None
        deadline = time.monotonic() + 3.0
        while src.error is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert src.error is not None and "stream ended or dropped" in str(src.error)
        pump.start()  # the sender comes back: the reader reopens the SDP and frames flow again
        frame = src.wait_next(frame, timeout_s=12.0)
        assert frame.age() < 1.0 and src.reconnects >= 1 and src.error is None


def test_rtp_send_never_blocks_and_close_reaps_ffmpeg(tmp_path: Path, indexed: list) -> None:
    require_ffmpeg()
    streamer = RtpH264Streamer(W, H, 30, port=free_udp_port(pair=True), sdp_path=tmp_path / "a.sdp").start()
    pid = streamer.pid
    assert pid is not None and alive(pid) and streamer.sdp_path.is_file()
    os.kill(pid, signal.SIGSTOP)  # ffmpeg stops reading its pipe
    try:
        t0 = time.monotonic()
        for i in range(60):
            streamer.send(indexed[i % len(indexed)])
        assert time.monotonic() - t0 < 0.5  # 60 frames: the caller never waited for ffmpeg
        assert streamer.dropped >= 50
    finally:
        os.kill(pid, signal.SIGCONT)
    streamer.close()
    assert not alive(pid)
    with pytest.raises(ChildProcessError):
        os.waitpid(pid, os.WNOHANG)  # already reaped: not our child any more
    assert not streamer.sdp_path.exists()
    with pytest.raises(StreamError, match="not started"):
        streamer.send(indexed[0])
    streamer.close()  # idempotent


def test_rtp_ffmpeg_ends_when_its_parent_is_killed(tmp_path: Path) -> None:
    require_ffmpeg()
    code = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from sim.stream.rtp import RtpH264Streamer
        s = RtpH264Streamer(64, 48, 10, port={free_udp_port(pair=True)}, sdp_path={str(tmp_path / "k.sdp")!r}).start()
        print(s.pid, flush=True)
        time.sleep(60)
    """)
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout is not None
        line = parent.stdout.readline()
        ffmpeg_pid = int(line)
        assert "ffmpeg" in Path(f"/proc/{ffmpeg_pid}/cmdline").read_bytes().decode(errors="replace")
        assert alive(ffmpeg_pid)
    finally:
        parent.kill()  # SIGKILL: no cleanup code runs in the parent
        parent.wait(timeout=10)
    deadline = time.monotonic() + 5.0
    while alive(ffmpeg_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(ffmpeg_pid), "an orphan ffmpeg survived its killed parent"


def test_rtp_streamer_errors(tmp_path: Path) -> None:
    with pytest.raises(StreamError, match="ffmpeg not found"):
        RtpH264Streamer(ffmpeg="ffmpeg-that-does-not-exist", sdp_path=tmp_path / "x.sdp").start()
    with pytest.raises(StreamError, match="even"):
        RtpH264Streamer(321, 240)
    if shutil.which("ffmpeg"):
        with RtpH264Streamer(64, 48, 10, port=free_udp_port(pair=True), sdp_path=tmp_path / "y.sdp") as s:
            with pytest.raises(StreamError, match=r"\(48, 64, 3\) uint8"):
                s.send(np.zeros((48, 64), np.uint8))
            with pytest.raises(StreamError, match=r"\(48, 64, 3\) uint8"):
                s.send(np.zeros((48, 64, 3), np.float32))
            assert s.pid is not None
            os.kill(s.pid, signal.SIGKILL)  # ffmpeg dies mid-stream: the next send says so
            time.sleep(0.2)
            with pytest.raises(StreamError, match="has failed: ffmpeg exit status -9"):
                s.send(np.zeros((48, 64, 3), np.uint8))


# ---- MPEG-TS over UDP ----------------------------------------------------------------------------
def test_mpegts_udp_received_by_open_capture(indexed: list) -> None:
    require_ffmpeg()
    port = free_udp_port()
    cmd = [
        "ffmpeg", "-hide_banner", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-video_size",
        f"{W}x{H}", "-framerate", "30", "-i", "pipe:0", "-c:v", "libx264", "-preset", "ultrafast", "-tune",
        "zerolatency", "-g", "15", "-pix_fmt", "yuv420p", "-f", "mpegts", f"udp://127.0.0.1:{port}?pkt_size=1316",
    ]
    ff = subprocess.Popen(cmd, stdin=subprocess.PIPE)
    assert ff.stdin is not None
    stdin = ff.stdin

    def send(i: int) -> None:
        try:
            stdin.write(indexed[(i // 2) % len(indexed)].tobytes())
            stdin.flush()
        except (BrokenPipeError, ValueError):
            pass

    pump = Pump(send).start()
    try:
        cap = open_capture(f"udp://127.0.0.1:{port}", open_timeout_s=8.0, read_timeout_s=2.0)
        try:
            received = []
            for _ in range(30):
                ok, bgr = cap.read()
                assert ok
                received.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        finally:
            cap.release()
    finally:
        pump.stop()
        stdin.close()
        ff.wait(timeout=10)
    scores = match_psnr(received, indexed)
    assert len(scores) >= 25 and min(scores) > 28.0, scores


def test_video_file_plays_at_its_rate_and_ends(tmp_path: Path, indexed: list) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (W, H))
    assert writer.isOpened()
    for i in range(12):
        writer.write(cv2.cvtColor(indexed[i % len(indexed)], cv2.COLOR_RGB2BGR))
    writer.release()
    with FrameSource(path, read_timeout_s=1.0) as src:
        t0 = time.monotonic()
        frame = src.wait_next(None, timeout_s=2.0)
        seen = [frame]
        with pytest.raises(VideoError, match="stream ended or dropped"):
            while True:
                frame = src.wait_next(frame, timeout_s=1.0)
                seen.append(frame)
        elapsed = time.monotonic() - t0
    assert [f.seq for f in seen] == list(range(1, 13))  # every frame: the consumer kept up with 20 fps
    assert 0.4 < elapsed < 3.0  # 12 frames at 20 fps take ~0.55 s, not the few ms decoding takes
    assert min(match_psnr([f.image for f in seen], indexed)) > 28.0
    assert not src.alive and src.reconnects == 0


# ---- open_capture errors -------------------------------------------------------------------------
def test_open_capture_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(VideoError, match=r"video .*missing\.sdp: SDP file not found"):
        open_capture(tmp_path / "missing.sdp", 1.0, 1.0)
    with pytest.raises(VideoError, match="unsupported URL scheme 'foo'"):
        open_capture("foo://bar", 1.0, 1.0)
    with pytest.raises(VideoError, match="video file not found"):
        open_capture(tmp_path / "nothing.mp4", 1.0, 1.0)
    with pytest.raises(VideoError, match="not an OpenCV source"):
        open_capture("jpeg+udp://127.0.0.1:5601", 1.0, 1.0)
    assert source_kind(0) == "v4l2" and source_kind("/dev/video0") == "v4l2" and source_kind("2") == "v4l2"
    assert source_kind("rtsp://cam/x") == "network" and source_kind("a/b.SDP") == "sdp"
    # an SDP whose sender is silent: FFmpeg would "open" it without a picture; we say so, in bounded time
    silent = tmp_path / "silent.sdp"
    silent.write_text(
        "v=0\no=- 0 0 IN IP4 127.0.0.1\ns=No Name\nc=IN IP4 127.0.0.1\nt=0 0\n"
        f"m=video {free_udp_port(pair=True)} RTP/AVP 96\na=rtpmap:96 H264/90000\na=fmtp:96 packetization-mode=1\n"
    )
    t0 = time.monotonic()
    with pytest.raises(VideoError, match="no video within the open timeout of 1 s"):
        open_capture(silent, open_timeout_s=1.0, read_timeout_s=1.0)
    assert time.monotonic() - t0 < 4.0
    with pytest.raises(VideoError, match="no video within"):
        FrameSource(silent, open_timeout_s=1.0).start()


# ---- JPEG / UDP ----------------------------------------------------------------------------------
def test_frame_url_forms() -> None:
    u = parse_frame_url("jpeg+udp://127.0.0.1")
    assert (u.kind, u.host, u.port) == (KIND_JPEG, "127.0.0.1", 5601) and str(u) == "jpeg+udp://127.0.0.1:5601"
    d = parse_frame_url("depth+udp://0.0.0.0:7000")
    assert (d.kind, d.host, d.port) == (KIND_DEPTH_PNG16, "0.0.0.0", 7000)
    for bad in ("udp://127.0.0.1:5601", "jpeg+udp://:5601", "jpeg+udp://h:99999", "jpeg+udp://h:1/path"):
        with pytest.raises(ValueError, match="bad frame URL"):
            parse_frame_url(bad)
    with pytest.raises(VideoError, match="video jpeg\\+udp://h:99999"):
        JpegUdpReceiver("jpeg+udp://h:99999")
    with pytest.raises(StreamError):
        JpegUdpSender("depth+udp://127.0.0.1:5602")
    assert struct.calcsize(HEADER_FORMAT) == HEADER_SIZE == 32


def test_jpeg_udp_header_and_psnr(rendered: list) -> None:
    port = free_udp_port()
    url = f"jpeg+udp://127.0.0.1:{port}"
    rgb = rendered[0][0]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:  # the documented header, read by hand
        raw.bind(("127.0.0.1", port))
        raw.settimeout(2.0)
        with JpegUdpSender(url) as sender:
            assert sender.send(rgb, 1234.5) == 0
            assert sender.send(rgb, 1234.6) == 1
            first, second = raw.recv(65536), raw.recv(65536)
    fields = struct.unpack(HEADER_FORMAT, first[:HEADER_SIZE])
    magic, version, kind, stream_id, seq, ctime, index, count, frame_len, payload_len = fields
    assert (magic, version, kind, seq, ctime, index, count) == (MAGIC, 1, KIND_JPEG, 0, 1234.5, 0, 1)
    assert payload_len == frame_len == len(first) - HEADER_SIZE and stream_id == sender.stream_id
    assert struct.unpack(HEADER_FORMAT, second[:HEADER_SIZE])[4] == 1
    jpeg = cv2.imdecode(np.frombuffer(first[HEADER_SIZE:], np.uint8), cv2.IMREAD_COLOR)
    assert jpeg.shape == (H, W, 3)

    with JpegUdpReceiver(url) as rx, JpegUdpSender(url, quality=90) as sender:
        for i, (img, _) in enumerate(rendered):
            sender.send(img, 1000.0 + i)
            got = rx.receive(2.0)
            assert got is not None
            assert (got.kind, got.seq, got.capture_time) == (KIND_JPEG, i, 1000.0 + i)
            assert got.image.shape == (H, W, 3) and got.image.dtype == np.uint8
            assert psnr(got.image, img) > 32.0
        assert rx.receive(0.1) is None  # nothing more: a timeout, no exception
        assert rx.stats()["frames"] == len(rendered) and rx.lost == 0


def test_jpeg_udp_chunks_a_big_frame() -> None:
    port = free_udp_port()
    url = f"jpeg+udp://127.0.0.1:{port}"
    rng = np.random.default_rng(0)
    big = rng.integers(0, 256, (960, 1280, 3), dtype=np.uint8)  # noise: ~1.5 MB of JPEG
    with JpegUdpReceiver(url) as rx, JpegUdpSender(url, quality=95) as sender:
        encoded = encode_jpeg(big, 95)
        size = len(encoded)
        assert size > 10 * 60000
        sender.send(big, 5.0)
        got = rx.receive(3.0)
        local = cv2.cvtColor(cv2.imdecode(np.frombuffer(encoded, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        assert got is not None and np.array_equal(got.image, local)  # reassembled bit-exactly
        assert rx.datagrams == math.ceil(size / 60000)
        small = JpegUdpSender(url, chunk_payload=1000)  # many small chunks, as on a real network's MTU
        small.send(big[:240, :320], 6.0)
        got = rx.receive(2.0)
        small.close()
        assert got is not None and got.image.shape == (240, 320, 3) and got.capture_time == 6.0


def test_jpeg_udp_receiver_survives_garbage_and_reordering(rendered: list) -> None:
    port = free_udp_port()
    url = f"jpeg+udp://127.0.0.1:{port}"
    data = encode_jpeg(rendered[1][0])
    with JpegUdpReceiver(url) as rx, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        dest = ("127.0.0.1", port)

        def frame(seq: int, payload: bytes = data, chunk: int = 60000, sid: int = 0x1234) -> list[bytes]:
            return pack_chunks(KIND_JPEG, sid, seq, 100.0 + seq, payload, chunk)

        def delta(before: dict[str, int]) -> dict[str, int]:
            return {k: v - before[k] for k, v in rx.stats().items() if v != before[k]}

        # 1. garbage: empty, short, truncated, too long, bad magic, bad version, random bytes; and valid
        #    datagrams with one header byte flipped at random (some still parse): nothing raises
        good = frame(5, sid=7)[0]
        rng = np.random.default_rng(1)
        garbage = [b"", b"x", b"UVOA", good[: HEADER_SIZE - 1], good[:-1], good + b"!", b"NOPE" + good[4:],
                   good[:4] + b"\x09" + good[5:]]
        garbage += [rng.integers(0, 256, int(n), dtype=np.uint8).tobytes() for n in rng.integers(1, 2000, 200)]
        for g in garbage:
            tx.sendto(g, dest)
        assert rx.receive(0.2) is None and rx.garbage == len(garbage)
        for _ in range(100):
            m = bytearray(good)
            m[int(rng.integers(0, HEADER_SIZE))] ^= int(rng.integers(1, 256))
            tx.sendto(bytes(m), dest)
        while rx.receive(0.2) is not None:
            pass
        # 2. a clean sender (a stream id no one-byte flip of 7 can give) is received
        tx.sendto(frame(5)[0], dest)
        got = rx.receive(2.0)
        assert got is not None and got.seq == 5 and got.image.shape == (H, W, 3) and got.capture_time == 105.0
        # 3. corrupt JPEG bytes in a valid header: counted, skipped, not returned
        before = rx.stats()
        for d in frame(6, payload=b"\xff\xd8 not a jpeg" * 50):
            tx.sendto(d, dest)
        assert rx.receive(0.3) is None
        assert delta(before) == {"datagrams": 1, "corrupt": 1, "lost": 1}
        # 4. stale (older than the newest delivered), incomplete (one of two chunks), then a good frame
        before = rx.stats()
        tx.sendto(frame(3)[0], dest)
        tx.sendto(frame(8, chunk=len(data) // 2 + 1)[0], dest)
        for d in frame(9):
            tx.sendto(d, dest)
        got = rx.receive(2.0)
        assert got is not None and got.seq == 9
        assert delta(before) == {"datagrams": 3, "frames": 1, "stale": 1, "incomplete": 1, "lost": 2}
        # 5. the other kind on this port is not ours; a restarted sender (new stream id) starts again at 0
        before = rx.stats()
        tx.sendto(pack_chunks(KIND_DEPTH_PNG16, 0x1234, 10, 110.0, data)[0], dest)
        tx.sendto(frame(0, sid=0x4321)[0], dest)
        got = rx.receive(2.0)
        assert got is not None and got.seq == 0
        assert delta(before) == {"datagrams": 2, "frames": 1, "wrong_kind": 1, "restarts": 1}
        # 6. several complete frames waiting: the newest is decoded, the others are superseded, not queued
        before = rx.stats()
        for s in (1, 2, 3):
            tx.sendto(frame(s, sid=0x4321)[0], dest)
        time.sleep(0.1)
        got = rx.receive(2.0)
        assert got is not None and got.seq == 3
        assert delta(before) == {"datagrams": 3, "frames": 1, "superseded": 2}


def test_jpeg_udp_frame_source_keeps_only_the_newest(rendered: list) -> None:
    url = f"jpeg+udp://127.0.0.1:{free_udp_port()}"
    images = [rgb for rgb, _ in rendered]
    with JpegUdpSender(url) as sender, FrameSource(url, read_timeout_s=0.4) as src:
        pump = Pump(lambda i: sender.send(images[i % len(images)]), fps=30.0).start()
        try:
            frame = src.wait_next(None, timeout_s=2.0)
            time.sleep(1.2)  # the consumer sleeps: frames are replaced, not queued
            newest = src.latest()
            assert newest is not None and newest.seq > frame.seq + 20 and newest.age() < 0.1
            assert newest.latency_s is not None and 0.0 <= newest.latency_s < 0.1
            assert src.dropped >= 20 and 20 <= src.fps <= 40, src.stats()
            assert psnr(newest.image, images[newest.seq % len(images)]) > 30.0
        finally:
            pump.stop()
        t0 = time.monotonic()
        with pytest.raises(VideoError, match="no new frame within"):
            while True:
                newest = src.wait_next(newest, timeout_s=0.8)
        assert time.monotonic() - t0 < 2.0 and src.is_stale(0.3)
        time.sleep(0.3)
        assert src.error is not None and "stream ended or dropped" in str(src.error)
        pump.start()  # UDP needs no reconnect: frames simply resume
        try:
            resumed = src.wait_next(newest, timeout_s=2.0)
            assert resumed.seq > newest.seq and src.error is None
        finally:
            pump.stop()
        assert src.lost == 0 and src.stats()["received"] == src.received


def test_true_depth_round_trip_mm(rendered: list) -> None:
    url = f"depth+udp://127.0.0.1:{free_udp_port()}"
    depth = rendered[2][1].copy()
    depth[0, 0] = np.nan  # invalid pixels: NaN, inf (beyond range), <= 0
    depth[0, 1] = -1.0
    assert np.isinf(depth).any() and np.isfinite(depth).any()
    with DepthUdpSender(url) as sender, FrameSource(url, read_timeout_s=1.0) as src:
        sender.send(depth, 42.0)
        frame = src.wait_next(None, timeout_s=2.0)
    mm = frame.image
    assert mm.dtype == np.uint16 and mm.shape == (H, W) and frame.capture_time == 42.0
    valid = np.isfinite(depth) & (depth > 0)
    assert np.all(mm[~valid] == 0) and np.all(mm[valid] > 0)
    assert np.max(np.abs(mm[valid] / 1000.0 - depth[valid])) <= 0.0005 + 1e-6  # millimetre precision
    back = depth_mm_to_m(mm)
    assert np.all(np.isinf(back[~valid])) and np.allclose(back[valid], depth[valid], atol=0.0005 + 1e-6)


# ---- frames to the camera model ------------------------------------------------------------------
def test_to_camera_model_crops_centre_then_resizes() -> None:
    cam = CameraModel()
    wide = np.zeros((360, 640, 3), np.uint8)  # 16:9 -> crop 80 px each side to 4:3, then 480x360 -> 320x240
    wide[:, 80:560] = 200
    out = to_camera_model(wide, cam)
    assert out.shape == (240, 320, 3) and np.all(out == 200)
    tall = np.zeros((480, 320, 3), np.uint8)  # 2:3 -> crop 120 rows top and bottom to 320x240
    tall[120:360] = 90
    assert np.all(to_camera_model(tall, cam) == 90)
    native = np.ones((240, 320, 3), np.uint8)
    assert to_camera_model(native, cam) is native
    depth = np.full((480, 640), 1500, np.uint16)
    depth[::2, ::2] = 0  # nearest neighbour: no averaging of invalid zeros into valid depth
    small = to_camera_model(Frame(depth, 1, None, 0.0, 0.0), cam)
    assert small.shape == (240, 320) and set(np.unique(small)) <= {0, 1500}
