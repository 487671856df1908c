"""Opening OpenCV/FFmpeg video sources: which transport a source URL names, and a capture with timeouts.

:func:`source_kind` sorts every URL :class:`gcs_plugin.video.FrameSource` accepts (the table is in
:mod:`gcs_plugin.video`); :func:`open_capture` opens the OpenCV ones (all but ``jpeg+udp://`` and
``depth+udp://``, which :mod:`gcs_plugin.jpeg_udp_receiver` receives).

OpenCV's FFmpeg backend blocks forever in ``open``/``read`` unless ``CAP_PROP_OPEN_TIMEOUT_MSEC`` and
``CAP_PROP_READ_TIMEOUT_MSEC`` are given, so :func:`open_capture` always sets both. (V4L2: the read timeout
is set where the backend supports it; OpenCV's V4L2 ``select()`` otherwise gives up after 10 s.)
An SDP file is opened with ``OPENCV_FFMPEG_CAPTURE_OPTIONS`` set to ``protocol_whitelist;file,rtp,udp``
(+ :data:`LOW_LATENCY_OPTIONS`), ``udp://`` with :data:`LOW_LATENCY_OPTIONS`, unless the user has set
that variable. FFmpeg's own log (e.g. ``non-existing PPS`` while joining an H.264 stream between key
frames) goes to stderr; ``OPENCV_FFMPEG_LOGLEVEL=8`` in the environment before the first open silences it.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import cv2

from gcs_plugin.errors import VideoError

Source = str | int | os.PathLike[str]
"""A video source: URL, file path, SDP path, or V4L2 device index."""

LOW_LATENCY_OPTIONS = "fflags;nobuffer|analyzeduration;200000"
"""Probe 0.2 s of stream instead of FFmpeg's 5 s: the open is faster and the ~1 s of frames FFmpeg would
otherwise buffer while probing (and then return, stale, as the first reads) is not there."""
SDP_CAPTURE_OPTIONS = "protocol_whitelist;file,rtp,udp|" + LOW_LATENCY_OPTIONS
CAPTURE_OPTIONS_ENV = "OPENCV_FFMPEG_CAPTURE_OPTIONS"
NETWORK_SCHEMES = frozenset({"udp", "rtp", "rtsp", "rtsps", "rtmp", "rtmps", "srt", "tcp", "http", "https"})
_ENV_LOCK = threading.Lock()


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

