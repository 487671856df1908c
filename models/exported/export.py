"""``uav-oa export onnx DIR``: the ``.pt`` checkpoints traced into ``.onnx`` files and a ``manifest.json``.

* The depth network: the generator with its output scaling inside (:class:`DepthInMetres`): normalised RGB
  (1, 3, S, S) -> metres (1, 1, S, S); the input normalisation is the manifest's (``normalisation.depth_input``).
* A controller: :class:`ExportStep`, the incremental step of :mod:`models.control.incremental` with its state
  explicit: for DARQN the step count, the L = 10 window's features, attention keys and mask, and the LSTM bank
  (h, c); for DRQN the step count and the bank; DQN and D3QN have none. Each ``<name>_next`` output is the
  ``<name>`` input of the next step, so a runtime feeds them back without knowing the network.

Weights: the shipped checkpoints hold fp16 values, so every float32 weight that fp16 holds exactly is stored as
fp16 and cast back to float32 in the graph (ONNX Runtime folds the cast when it loads the file): half the bytes,
the same float32 arithmetic. The graph is exported without constant folding so that BatchNorm is not fused into
its convolution by the exporter (fused weights are no longer fp16 values); ONNX Runtime fuses it at load.

Before a file replaces anything its ONNX Runtime session is checked against the module it came from (depth to
1e-4 m, Q-values to 1e-5 over a few steps), so a file that does not fly as the checkpoint does is never shipped.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import shutil
import tempfile
import time
import warnings
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper
from torch import Tensor, nn

from flight.actions import Action
from flight.camera import CameraModel
from flight.commands import CommandConfig
from flight.observation import ObservationConfig
from models.control.checkpoints import load_policy
from models.control.errors import CheckpointError
from models.control.incremental import IncrementalPolicy
from models.control.networks import DARQN
from models.depth.checkpoint import generator_from_checkpoint, load_checkpoint
from models.depth.frames import RGB_OFFSET, RGB_SCALE
from models.depth.networks import UNetGenerator, denormalize_depth
from models.exported.errors import ExportError
from models.exported.manifest import (
    DEPTH,
    MANIFEST_NAME,
    Manifest,
    NetworkEntry,
    TensorSpec,
    read_manifest,
    sha256_bytes,
    sha256_file,
    write_manifest,
)
from models.exported.runtime import ExportedDepth, ExportedPolicy
from models.named_paths import parse_named_paths
from models.onnx_runtime import OPSET
from models.shipped import DEPTH_NAME, shipped_weights

NETWORK_POLICIES = ("darqn", "drqn", "d3qn", "dqn")
"""The controllers that are networks (``--policy``'s other two, straight and random, need no file)."""
DEPTH_TOLERANCE_M = 1e-4
Q_TOLERANCE = 1e-5
FP16_MIN_ELEMENTS = 16
"""Smaller weights stay float32 (a cast node would cost more than it saves)."""


class DepthInMetres(nn.Module):
    """The generator with its output scaling: normalised RGB (B, 3, S, S) -> depth in metres (B, 1, S, S)."""

    def __init__(self, generator: UNetGenerator) -> None:
        super().__init__()
        self.generator = generator

    def forward(self, rgb: Tensor) -> Tensor:
        return denormalize_depth(self.generator(rgb), self.generator.config)


class ExportStep(nn.Module):
    """:class:`~models.control.incremental.StepGraph` with its bank row picked inside from a step count, and only
    the state the network reads (see the module docstring) as inputs and outputs.

    ``forward(frame (1, 1, n, n), *state)`` returns ``(q (1, A)[, attention (1, L)][, hidden (1, r)], *state')``.
    """

    rows: Tensor
    features0: Tensor
    keys0: Tensor
    mask0: Tensor
    h0: Tensor
    c0: Tensor

    def __init__(self, policy: IncrementalPolicy) -> None:
        super().__init__()
        net = policy.network
        self.graph = policy.graph
        self.window = policy.L
        self.register_buffer("rows", torch.cat(policy.rows_by_step))  # (L + 1,) int64: the bank row at step t
        zero = policy.zero_state()  # features, keys, mask, h, c
        for name, t in zip(("features0", "keys0", "mask0", "h0", "c0"), zero, strict=True):
            self.register_buffer(name, t)
        self.darqn = isinstance(net, DARQN)
        self.recurrent = bool(net.recurrent)
        self.state_names: tuple[str, ...] = (
            ("step", "features", "keys", "mask", "h", "c") if self.darqn
            else ("step", "h", "c") if self.recurrent else ())
        self.output_names: tuple[str, ...] = (
            "q", *(("attention",) if self.darqn else ()), *(("hidden",) if self.recurrent else ()),
            *(f"{s}_next" for s in self.state_names))

    def example_state(self) -> list[Tensor]:
        """A new episode's state, in :attr:`state_names` order."""
        named = {"step": torch.zeros(1, dtype=torch.int64), "features": self.features0, "keys": self.keys0,
                 "mask": self.mask0, "h": self.h0, "c": self.c0}
        return [named[s].clone() for s in self.state_names]

    def forward(self, frame: Tensor, *state: Tensor) -> tuple[Tensor, ...]:
        given = dict(zip(self.state_names, state, strict=True))
        step = given.get("step", torch.zeros(1, dtype=torch.int64))
        row = self.rows.index_select(0, step.clamp(max=self.window))
        q, attention, hidden, features, keys, mask, h, c = self.graph(
            frame, given.get("features", self.features0), given.get("keys", self.keys0),
            given.get("mask", self.mask0), given.get("h", self.h0), given.get("c", self.c0), row)
        nxt = {"step": (step + 1).clamp(max=self.window), "features": features, "keys": keys, "mask": mask,
               "h": h, "c": c}
        return (q, *((attention,) if self.darqn else ()), *((hidden,) if self.recurrent else ()),
                *(nxt[s] for s in self.state_names))


def _dtype(t: Tensor) -> str:
    return str(t.numpy().dtype)


def store_exact_fp16(model: onnx.ModelProto) -> int:
    """Every float32 initializer that fp16 holds exactly becomes fp16 plus a Cast back to float32; the count."""
    graph = model.graph
    casts, kept = [], []
    for init in graph.initializer:
        w = numpy_helper.to_array(init) if init.data_type == TensorProto.FLOAT else None
        if w is None or w.size < FP16_MIN_ELEMENTS or not np.array_equal(w.astype(np.float16).astype(np.float32), w):
            kept.append(init)
            continue
        half = numpy_helper.from_array(w.astype(np.float16), f"{init.name}__fp16")
        kept.append(half)
        casts.append(helper.make_node("Cast", [half.name], [init.name], to=TensorProto.FLOAT,
                                      name=f"{init.name}__to_float"))
    del graph.initializer[:]
    graph.initializer.extend(kept)
    nodes = [*casts, *graph.node]
    del graph.node[:]
    graph.node.extend(nodes)
    return len(casts)


def to_onnx(module: nn.Module, example: list[Tensor], input_names: list[str], output_names: list[str]) -> bytes:
    """``module`` traced at the example's shapes into ONNX bytes (weights fp16 where exact, see the docstring)."""
    buf = io.BytesIO()
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # the legacy exporter's deprecation and fixed-shape warnings: both intended
        torch.onnx.export(module.eval(), tuple(example), buf,  # type: ignore[arg-type]  # file-like works
                          input_names=input_names, output_names=output_names, opset_version=OPSET, dynamo=False,
                          do_constant_folding=False)
    model = onnx.load_from_string(buf.getvalue())
    store_exact_fp16(model)
    onnx.checker.check_model(model)
    return model.SerializeToString()


def _spec(name: str, t: Tensor, role: str, feeds: str | None = None) -> TensorSpec:
    return TensorSpec(name, tuple(t.shape), _dtype(t), role, feeds)


def export_depth(checkpoint: Path) -> tuple[bytes, NetworkEntry, UNetGenerator]:
    """The depth network of ``checkpoint`` as ONNX bytes and its manifest entry (``sha256`` of those bytes)."""
    generator = generator_from_checkpoint(load_checkpoint(checkpoint), str(checkpoint)).eval()
    s = generator.config.input_size
    module = DepthInMetres(generator)
    example = torch.zeros(1, 3, s, s)
    with torch.no_grad():
        out = module(example)
    data = to_onnx(module, [example], ["rgb"], ["depth_m"])
    entry = NetworkEntry(DEPTH, f"{DEPTH_NAME}.onnx", sha256_bytes(data), sha256_file(checkpoint),
                         (_spec("rgb", example, "image"),), (_spec("depth_m", out, "depth"),))
    return data, entry, generator


def export_controller(name: str, checkpoint: Path) -> tuple[bytes, NetworkEntry, IncrementalPolicy]:
    """The controller step of ``checkpoint`` (a ``name`` network) as ONNX bytes and its manifest entry."""
    network = load_policy(checkpoint, algo=name)
    policy = IncrementalPolicy(network, backend="torch")
    module = ExportStep(policy)
    n = policy.obs_size
    frame = torch.zeros(1, 1, n, n)
    state = module.example_state()
    with torch.no_grad():
        outputs = module(frame, *state)
    names = list(module.output_names)
    data = to_onnx(module, [frame, *state], ["frame", *module.state_names], names)
    roles = {"q": "q_values", "attention": "attention", "hidden": "hidden"}
    inputs = (_spec("frame", frame, "observation"),
              *(_spec(s, t, "state") for s, t in zip(module.state_names, state, strict=True)))
    outs = tuple(_spec(o, t, "state", o.removesuffix("_next")) if o.endswith("_next") else _spec(o, t, roles[o])
                 for o, t in zip(names, outputs, strict=True))
    entry = NetworkEntry(name, f"{name}.onnx", sha256_bytes(data), sha256_file(checkpoint), inputs, outs)
    return data, entry, policy


def normalisation(generator: UNetGenerator | None, observation: ObservationConfig) -> dict[str, Any]:
    """The manifest's ``normalisation`` (see :mod:`models.exported.manifest`)."""
    norm: dict[str, Any] = {"observation": asdict(observation)}
    if generator is not None:
        cfg = generator.config
        norm["depth_input"] = {"size": cfg.input_size, "layout": "NCHW", "channels": "RGB", "resize": "area",
                               "scale": RGB_SCALE, "offset": RGB_OFFSET}
        norm["depth_output"] = {"unit": "m", "min_m": cfg.min_depth_m, "max_m": cfg.max_depth_m,
                                "resize": "bilinear"}
    return norm


def _check_depth(exported: ExportedDepth, generator: UNetGenerator, seed: int = 0) -> float:
    """Largest |exported - torch| (m) on random frames of the network's size; ExportError beyond the tolerance."""
    s = generator.config.input_size
    frames = np.random.default_rng(seed).integers(0, 256, (2, s, s, 3), dtype=np.uint8)
    worst = 0.0
    with torch.no_grad():
        for rgb in frames:
            x = torch.from_numpy(rgb).permute(2, 0, 1)[None].float() * RGB_SCALE + RGB_OFFSET
            want = denormalize_depth(generator(x), generator.config)[0, 0].numpy()
            worst = max(worst, float(np.abs(exported.predict_net(rgb) - want).max()))
    if worst > DEPTH_TOLERANCE_M:
        raise ExportError(f"the exported depth network differs from torch by {worst:.2e} m (> {DEPTH_TOLERANCE_M})")
    return worst


def q_tolerance(q: np.ndarray) -> float:
    """:data:`Q_TOLERANCE` on the Q-values' scale, ``max(1, |Q|)``: trained Q-values reach ~80, where one float32
    step is 7.6e-6, and PyTorch's and ONNX Runtime's matrix products sum in different orders (a few steps apart)."""
    return Q_TOLERANCE * max(1.0, float(np.abs(q).max()))


def _check_controller(exported: ExportedPolicy, policy: IncrementalPolicy, steps: int = 14, seed: int = 0) -> float:
    """Largest |exported - torch| of the Q-values over ``steps`` random observations (past the window), over
    :func:`q_tolerance`; ExportError above 1."""
    rng = np.random.default_rng(seed)
    policy.reset()
    exported.reset()
    worst = 0.0
    for _ in range(steps):
        obs = rng.uniform(0.03, 1.0, (policy.obs_size, policy.obs_size)).astype(np.float32)
        want = policy.step(obs).q[0].numpy()
        worst = max(worst, float(np.abs(exported.step(obs).q_values - want).max()) / q_tolerance(want))
    if worst > 1.0:
        raise ExportError(f"the exported {exported.name} step differs from torch by {worst:.2f} times the tolerance "
                          f"({Q_TOLERANCE:g} of max(1, |Q|))")
    return worst


def export_onnx(out: Path, policies: tuple[str, ...] = NETWORK_POLICIES, checkpoints: dict[str, Path] | None = None,
                depth_checkpoint: Path | None = None) -> Manifest:
    """Export the depth network and ``policies`` from their checkpoints (default: the shipped ``.pt`` files) into
    ``out``: one ``.onnx`` per network and ``manifest.json``. The files are written to a staging folder in ``out``
    first, read back as a flight reads them and checked against torch; only then do they replace what ``out``
    held under their names (the manifest last)."""
    paths = dict(checkpoints or {})
    unknown = sorted(set(paths) - set(policies))
    if unknown:
        raise ValueError(f"--checkpoint names {unknown}, which are not among the exported policies {list(policies)}")
    for name in policies:
        if name not in NETWORK_POLICIES:
            raise ValueError(f"policy {name!r} is not a network; choose among {', '.join(NETWORK_POLICIES)}")
        paths.setdefault(name, shipped_weights(name))
    depth_path = depth_checkpoint or shipped_weights(DEPTH_NAME)
    for name, path in [(DEPTH, depth_path), *paths.items()]:
        if not path.is_file():
            raise ValueError(f"{name}: no checkpoint at {path}")
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out} is not a folder")
    files: dict[str, bytes] = {}
    entries: dict[str, NetworkEntry] = {}
    files[DEPTH], entries[DEPTH], generator = export_depth(depth_path)
    policies_torch: dict[str, IncrementalPolicy] = {}
    for name, path in paths.items():
        try:
            files[name], entries[name], policies_torch[name] = export_controller(name, path)
        except CheckpointError as err:
            raise ValueError(f"policy {name!r}: {err}") from err
    observation = ObservationConfig()
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".export-", dir=out))
    try:
        staged = Manifest(staging, CameraModel(), normalisation(generator, observation),
                          CommandConfig().decision_period_s, tuple(a.name for a in Action), entries)
        for name, data in files.items():
            (staging / entries[name].file).write_bytes(data)
        write_manifest(staged)
        checked = read_manifest(staging)  # the files as a flight reads them: hashes, then sessions against torch
        _check_depth(ExportedDepth(checked, threads=1), generator)
        for name, policy in policies_torch.items():
            _check_controller(ExportedPolicy(checked, name, observation), policy)
        for entry in entries.values():
            os.replace(staging / entry.file, out / entry.file)
        os.replace(staged.path, out / MANIFEST_NAME)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return read_manifest(out)


def main(args: argparse.Namespace) -> int:
    """Entry point of ``uav-oa export onnx``."""
    checkpoints = parse_named_paths(args.checkpoint)
    t0 = time.perf_counter()
    manifest = export_onnx(args.out, tuple(args.policy), checkpoints, args.depth_checkpoint)
    result = {"out": str(args.out), "manifest": str(manifest.path), "elapsed_s": round(time.perf_counter() - t0, 1),
              "networks": {name: {"file": e.file, "bytes": (args.out / e.file).stat().st_size, "sha256": e.sha256,
                                  "source_sha256": e.source_sha256} for name, e in manifest.networks.items()}}
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0
