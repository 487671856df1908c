"""``DepthEstimator``: camera RGB frame -> metric depth, with a trained generator.

The frame (``uint8 (H, W, 3)``, RGB order, the camera model's size) is area-resized to the
generator's square input -- the squash that keeps both fields of view, exactly how the training
pairs were made -- run through the generator in eval mode (BatchNorm running statistics, no
dropout: a deterministic estimate rather than pix2pix's sampled one), by ONNX Runtime by default
(2-3x PyTorch eager at batch 1 on 2 cores, the same float32 result: :mod:`models.onnx_runtime`)
or by torch under ``torch.inference_mode``, and the depth is resized back to the camera's size
(bilinear). Output: float32 metres, every pixel
in the valid range 0.3-10 m (far/unknown reads as 10 m, as in the controller's observation).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from flight.camera import CameraModel
from models.depth.checkpoint import generator_from_checkpoint, load_checkpoint
from models.depth.errors import DepthCheckpointError, DepthInputError
from models.depth.frames import RGB_OFFSET, RGB_SCALE, check_rgb, from_square, to_square
from models.depth.networks import UNetGenerator, denormalize_depth
from models.onnx_runtime import DEFAULT_BACKEND, OnnxModule, check_backend
from models.shipped import DEPTH_NAME, shipped_weights

F32 = npt.NDArray[np.float32]


def default_weights_path() -> Path:
    """The shipped generator, ``models/weights/depth_g.pt``."""
    return shipped_weights(DEPTH_NAME)


class DepthEstimator:
    """A loaded generator plus the camera whose frames it reads."""

    def __init__(
        self,
        generator: UNetGenerator,
        camera: CameraModel | None = None,
        threads: int | None = None,
        meta: dict[str, Any] | None = None,
        backend: str = DEFAULT_BACKEND,
    ) -> None:
        """``threads`` sets torch's (process-wide) intra-op threads and the ONNX Runtime session's;
        None leaves torch's as they are and gives the session as many. ``backend``: ``onnxruntime``
        (default) or ``torch``."""
        if threads is not None:
            if threads < 1:
                raise ValueError(f"threads must be >= 1, got {threads}")
            torch.set_num_threads(threads)
        self.backend = check_backend(backend)
        self.generator = generator.eval()
        for p in self.generator.parameters():
            p.requires_grad_(False)
        self.camera = camera or CameraModel()
        self.meta = dict(meta or {})
        s = generator.config.input_size
        self._x = torch.empty((1, 3, s, s), dtype=torch.float32)  # the batch-1 input, reused
        self._onnx: OnnxModule | None = None
        if backend == "onnxruntime":
            self._onnx = OnnxModule(self.generator, [self._x.uniform_(-1.0, 1.0)],
                                    threads or torch.get_num_threads(), what="depth generator")

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str] | None = None,
        camera: CameraModel | None = None,
        threads: int | None = None,
        backend: str = DEFAULT_BACKEND,
    ) -> DepthEstimator:
        """From a depth checkpoint (default: the shipped weights), loaded with ``weights_only=True``.

        Raises:
            DepthCheckpointError: missing file, not a depth checkpoint, or weights that do not fit.
        """
        p = Path(path) if path is not None else default_weights_path()
        if path is None and not p.is_file():
            raise DepthCheckpointError(f"no shipped depth weights at {p}; train with `uav-oa train depth` "
                                       "or pass a checkpoint")
        ckpt = load_checkpoint(p)
        return cls(generator_from_checkpoint(ckpt, str(p)), camera, threads, ckpt.get("meta", {}), backend)

    @property
    def input_size(self) -> int:
        """Side of the generator's square input (pixels)."""
        return self.generator.config.input_size

    def predict_net(self, rgb: np.ndarray) -> F32:
        """(S, S, 3) uint8 at the network's input size -> (S, S) metres (no resizing)."""
        s = self.input_size
        check_rgb(rgb, (s, s))
        with torch.inference_mode():
            x = self._x
            x[0].copy_(torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1))  # (3, S, S)
            x.mul_(RGB_SCALE).add_(RGB_OFFSET)
            y = torch.from_numpy(self._onnx(x.numpy())[0]) if self._onnx is not None else self.generator(x)
            depth = denormalize_depth(y[0, 0], self.generator.config)  # (S, S)
            return np.asarray(depth.numpy(), dtype=np.float32).copy()

    def _run(self, rgb: np.ndarray, out_wh: tuple[int, int]) -> F32:
        return from_square(self.predict_net(to_square(rgb, self.input_size)), out_wh)

    def predict(self, rgb: np.ndarray, size: tuple[int, int] | None = None) -> F32:
        """Camera frame ``uint8 (camera.height, camera.width, 3)`` -> float32 metres at the camera's
        size, or at ``size = (width, height)`` (e.g. ``(84, 84)`` for the controller).

        Raises:
            DepthInputError: not a uint8 RGB image of the camera model's size.
        """
        cam = self.camera
        check_rgb(rgb, (cam.height, cam.width))
        return self._run(rgb, size or (cam.width, cam.height))

    def predict_image(self, rgb: np.ndarray) -> F32:
        """Any ``uint8 (H, W, 3)`` RGB image -> float32 metres at (H, W).

        The image is squashed to the network's square input, so its metric scale is right only for
        a camera with about the training camera's fields of view (90 x 74 deg).
        """
        check_rgb(rgb, None)
        if min(rgb.shape[:2]) < 8:
            raise DepthInputError(f"image of {rgb.shape[1]}x{rgb.shape[0]} is too small (at least 8x8)")
        return self._run(rgb, (rgb.shape[1], rgb.shape[0]))
