"""The exported networks run by ONNX Runtime alone: what flies on a companion computer without PyTorch.

:class:`ExportedDepth` is :class:`models.depth.estimator.DepthEstimator`'s ``predict`` from the exported
generator (the same frame checks, squash and resize back: :mod:`models.depth.frames`); :class:`ExportedPolicy` is
:class:`models.control.incremental.IncrementalPolicy`'s ``step`` from the exported controller step, whose
recurrent state (the window's features and attention keys, its mask, the LSTM bank, the step count) are explicit
inputs and outputs: each ``state`` output is fed back as the input it names, so this runtime needs nothing of
the network's kind. Every file is loaded from the bytes its sha256 was checked on
(:meth:`~models.exported.manifest.Manifest.read_network`), and a session whose inputs or outputs are not the
manifest's is refused.
"""

from __future__ import annotations

import os
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
import onnxruntime as ort

from flight.camera import CameraModel
from flight.observation import ObservationConfig
from models.depth.frames import check_rgb, from_square, to_square
from models.exported.errors import ExportError
from models.exported.manifest import DEPTH, Manifest, NetworkEntry, TensorSpec
from models.ort_options import session_options

F32 = npt.NDArray[np.float32]

_ORT_TYPES = {"tensor(float)": "float32", "tensor(int64)": "int64", "tensor(bool)": "bool"}


def _check_io(kind: str, specs: tuple[TensorSpec, ...], found: list[Any], where: str) -> None:
    """The session's inputs or outputs against the manifest's: same names, order, shapes and dtypes (a dimension
    the graph leaves symbolic matches any size)."""
    want = [(s.name, s.shape, s.dtype) for s in specs]
    got = [(a.name, tuple(a.shape), _ORT_TYPES.get(a.type, a.type)) for a in found]
    same = len(got) == len(want) and all(
        g[0] == w[0] and g[2] == w[2] and len(g[1]) == len(w[1])
        and all(not isinstance(d, int) or d == e for d, e in zip(g[1], w[1], strict=True))
        for g, w in zip(got, want, strict=False))
    if not same:
        raise ExportError(f"{where}: the file's {kind} {got} are not the manifest's {want}; it was not loaded")


def open_session(manifest: Manifest, name: str, threads: int) -> tuple[ort.InferenceSession, NetworkEntry]:
    """An ONNX Runtime CPU session on ``name``'s checked bytes, its inputs and outputs checked against the manifest."""
    entry = manifest.network(name)
    data = manifest.read_network(name)
    where = str(manifest.folder / entry.file)
    try:
        session = ort.InferenceSession(data, session_options(threads), providers=["CPUExecutionProvider"])
    except Exception as err:  # ONNX Runtime's own (protobuf, graph, op) errors: the file is not a network it runs
        raise ExportError(f"{where}: ONNX Runtime cannot load it ({type(err).__name__}: {err})") from err
    _check_io("inputs", entry.inputs, session.get_inputs(), where)
    _check_io("outputs", entry.outputs, session.get_outputs(), where)
    return session, entry


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


class ExportedDepth:
    """The exported depth generator: camera RGB frame -> metric depth, as ``DepthEstimator.predict``."""

    def __init__(self, manifest: Manifest, threads: int | None = None) -> None:
        """``threads``: the session's intra-op threads (default: the CPUs this process may use, as torch's)."""
        if threads is not None and threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.session, entry = open_session(manifest, DEPTH, threads or _cpus())
        self.camera: CameraModel = manifest.camera
        norm = manifest.normalisation.get("depth_input", {})
        try:
            self.input_size = int(norm["size"])
            self._scale, self._offset = np.float32(norm["scale"]), np.float32(norm["offset"])
        except (KeyError, TypeError, ValueError) as err:
            raise ExportError(f"{manifest.path}: normalisation.depth_input needs size, scale and offset "
                              f"({err})") from err
        (image,), (depth,) = entry.inputs, entry.outputs
        s = self.input_size
        if (image.role, depth.role) != ("image", "depth") or image.shape != (1, 3, s, s) or depth.shape != (1, 1, s, s):
            raise ExportError(f"{manifest.path}: the depth network must map an image (1, 3, {s}, {s}) to a depth "
                              f"(1, 1, {s}, {s}), the manifest says {image} -> {depth}")
        self._input, self._output = image.name, depth.name

    def predict_net(self, rgb: np.ndarray) -> F32:
        """(S, S, 3) uint8 at the network's input size -> (S, S) metres (no resizing)."""
        s = self.input_size
        check_rgb(rgb, (s, s))
        x = np.ascontiguousarray(rgb.transpose(2, 0, 1)[None], dtype=np.float32)  # (1, 3, S, S)
        x *= self._scale
        x += self._offset
        (y,) = self.session.run([self._output], {self._input: x})
        return np.asarray(y[0, 0], dtype=np.float32)

    def predict(self, rgb: np.ndarray, size: tuple[int, int] | None = None) -> F32:
        """Camera frame ``uint8 (camera.height, camera.width, 3)`` -> float32 metres at the camera's size, or at
        ``size = (width, height)``.

        Raises:
            DepthInputError: not a uint8 RGB image of the camera model's size.
        """
        cam = self.camera
        check_rgb(rgb, (cam.height, cam.width))
        return from_square(self.predict_net(to_square(rgb, self.input_size)), size or (cam.width, cam.height))


class PolicyStep(NamedTuple):
    """One step's outputs, batch dimension dropped."""

    q_values: F32
    """(A,) in the manifest's action order."""
    attention: F32 | None
    """(L,) over the window, oldest first (DARQN), else None."""
    hidden: F32 | None
    """The LSTM state the Q-values came from (recurrent networks), else None."""


class ExportedPolicy:
    """An exported controller step flying one episode: one new observation per :meth:`step`, the state kept here."""

    def __init__(self, manifest: Manifest, name: str, observation: ObservationConfig | None = None) -> None:
        """``observation``: what the flight's observations are; refused when the network was trained on other ones.
        The session runs on one thread (a batch-1 step gains little from a second one and loses much when the
        cores are busy, as the in-memory path)."""
        self.name = name
        self.session, entry = open_session(manifest, name, 1)
        where = f"{manifest.path}: networks.{name}"
        obs = observation or ObservationConfig()
        trained = manifest.normalisation.get("observation")
        if trained != {"size": obs.size, "min_depth_m": obs.min_depth_m, "max_depth_m": obs.max_depth_m}:
            raise ExportError(f"{where}: trained on observations {trained}, this flight makes {obs}")
        frames = [s for s in entry.inputs if s.role == "observation"]
        if len(frames) != 1 or frames[0].shape[-2:] != (obs.size, obs.size) or frames[0].dtype != "float32":
            raise ExportError(f"{where}: expected one float32 observation input of {obs.size}x{obs.size}")
        self._frame = frames[0]
        self._state_specs = [s for s in entry.inputs if s.role == "state"]
        self._outputs = [s.name for s in entry.outputs]
        self._feeds = {s.name: s.feeds for s in entry.outputs if s.role == "state"}
        if sorted(str(f) for f in self._feeds.values()) != sorted(s.name for s in self._state_specs):
            raise ExportError(f"{where}: each state input needs exactly one state output that feeds it")
        roles = {s.role: s.name for s in entry.outputs}
        if "q_values" not in roles:
            raise ExportError(f"{where}: no q_values output")
        self._q, self._attention, self._hidden = roles["q_values"], roles.get("attention"), roles.get("hidden")
        self.actions = manifest.actions
        self._state: dict[str, np.ndarray] = {}
        self.reset()

    def reset(self) -> None:
        """Start an episode: every state input at zero (an empty window, zero LSTM states, step 0)."""
        self._state = {s.name: np.zeros(s.shape, dtype=np.dtype(s.dtype)) for s in self._state_specs}

    def step(self, observation: npt.ArrayLike) -> PolicyStep:
        """Push the newest (H, W) observation; the Q-values (and attention, hidden) for the window."""
        x = np.asarray(observation, dtype=np.float32)
        n = self._frame.shape[-1]
        if x.shape != (n, n):
            raise ValueError(f"{self.name}: expects one ({n}, {n}) observation, got {x.shape}")
        feed = {self._frame.name: np.ascontiguousarray(x.reshape(self._frame.shape)), **self._state}
        out = dict(zip(self._outputs, self.session.run(self._outputs, feed), strict=True))
        self._state = {str(self._feeds[name]): out[name] for name in self._feeds}

        def row(name: str | None) -> F32 | None:
            return None if name is None else np.asarray(out[name][0], dtype=np.float32)

        return PolicyStep(np.asarray(out[self._q][0], dtype=np.float32), row(self._attention), row(self._hidden))

    def act(self, observation: npt.ArrayLike) -> int:
        """The greedy action index for the newest observation (advances the state like :meth:`step`)."""
        return int(np.argmax(self.step(observation).q_values))


__all__ = ["ExportedDepth", "ExportedPolicy", "PolicyStep", "open_session"]
