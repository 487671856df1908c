"""H.264 artefacts on a batch of frames: an encode and a decode through ffmpeg (libx264).

Why through ffmpeg: a drone's camera often reaches the ground station as an H.264 stream, whose
blocking, ringing and chroma subsampling no image filter imitates well. Frames are coded as intra
frames (``-g 1``) at a constant QP with one thread, so each frame's result depends on that frame and
its QP only -- not on the other frames of the batch -- and a batch gives the same bytes every time
(the export stays deterministic and resumable). Frames of one QP go through ffmpeg together.
"""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from models.depth.errors import DepthDatasetError

U8 = npt.NDArray[np.uint8]


def _ffmpeg(ffmpeg: str) -> str:
    path = shutil.which(ffmpeg)
    if path is None:
        raise DepthDatasetError(f"H.264 artefacts need ffmpeg with libx264 on the PATH ({ffmpeg!r} not found); "
                                "install it or set the randomisation's h264_p to 0")
    return path


def _run(cmd: list[str], data: bytes, what: str) -> bytes:
    res = subprocess.run(cmd, input=data, capture_output=True, check=False)
    if res.returncode != 0:
        err = res.stderr.decode("utf-8", "replace").strip().splitlines()
        raise DepthDatasetError(f"ffmpeg {what} failed: {err[-1] if err else f'exit {res.returncode}'}")
    return res.stdout


def h264_roundtrip(frames: npt.ArrayLike, qp: int, ffmpeg: str = "ffmpeg") -> U8:
    """(N, H, W, 3) uint8 RGB frames (H, W even) -> the same frames after H.264 at constant ``qp`` (0-51)."""
    x = np.ascontiguousarray(frames, dtype=np.uint8)
    if x.ndim != 4 or x.shape[3] != 3 or x.shape[1] % 2 or x.shape[2] % 2:
        raise ValueError(f"frames must be (N, H, W, 3) with even H and W, got {x.shape}")
    if not 0 <= qp <= 51:
        raise ValueError(f"qp must be in 0..51, got {qp}")
    n, h, w = x.shape[:3]
    exe = _ffmpeg(ffmpeg)
    quiet = [exe, "-hide_banner", "-loglevel", "error", "-nostdin"]
    encode = [*quiet, "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}", "-r", "25", "-i", "pipe:0",
              "-c:v", "libx264", "-preset", "veryfast", "-qp", str(qp), "-g", "1", "-bf", "0", "-threads", "1",
              "-pix_fmt", "yuv420p", "-f", "h264", "pipe:1"]
    stream = _run(encode, x.tobytes(), "H.264 encoding")
    decode = [*quiet, "-threads", "1", "-f", "h264", "-i", "pipe:0", "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"]
    raw = _run(decode, stream, "H.264 decoding")
    if len(raw) != x.nbytes:
        raise DepthDatasetError(f"ffmpeg decoded {len(raw)} bytes for {n} frames of {w}x{h} ({x.nbytes} expected)")
    return np.frombuffer(raw, dtype=np.uint8).reshape(x.shape).copy()


def qp_groups(qps: Sequence[int]) -> dict[int, list[int]]:
    """Indices of the frames of each QP (0: not encoded, left out), in order."""
    groups: dict[int, list[int]] = {}
    for i, q in enumerate(qps):
        if q > 0:
            groups.setdefault(int(q), []).append(i)
    return groups


def h264_frames(frames: Sequence[U8], qps: Sequence[int], ffmpeg: str = "ffmpeg") -> list[U8]:
    """Each frame after H.264 at its own QP (0: unchanged), one ffmpeg encode and decode per QP."""
    if len(frames) != len(qps):
        raise ValueError(f"{len(frames)} frames and {len(qps)} QPs")
    out = list(frames)
    for qp, idx in qp_groups(qps).items():
        coded = h264_roundtrip(np.stack([frames[i] for i in idx]), qp, ffmpeg)
        for k, i in enumerate(idx):
            out[i] = coded[k]
    return out
