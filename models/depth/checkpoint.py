"""Depth checkpoints: plain dicts of state dicts, configs and primitives, safe to load with
``torch.load(..., weights_only=True)`` (:func:`models.checkpoint_io.load_file`).

Two kinds, both with ``format = "uav-oa-depth"`` and ``version = 1``:

* ``kind = "train"`` (``runs/depth/last.pt``, ``best.pt``): ``generator_config``,
  ``discriminator_config``, ``train_config`` (dicts), ``generator``, ``discriminator``,
  ``opt_g``, ``opt_d`` (state dicts), ``step``, ``elapsed_s``, ``torch_rng``, ``history`` (list of
  dicts of logged metrics), ``best`` (dict) -- everything an exact resume needs.
* ``kind = "generator"`` (``models/weights/depth_g.pt``): ``generator_config``, ``generator``
  (state dict, fp16 when shipped) and ``meta`` (command, seed, steps, time, data, metrics).

Writes are atomic (a temporary file in the same folder, then ``os.replace``).
"""

from __future__ import annotations

import dataclasses
import enum
import os
import tempfile
from pathlib import Path
from typing import Any, TypeVar

import torch

from models.checkpoint_io import load_file
from models.depth.errors import DepthCheckpointError
from models.depth.networks import GeneratorConfig, UNetGenerator

FORMAT = "uav-oa-depth"
VERSION = 1
T = TypeVar("T")


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """A flat config dataclass as a dict of primitives (enums as their values, tuples as lists)."""
    if not dataclasses.is_dataclass(cfg) or isinstance(cfg, type):
        raise TypeError(f"config_to_dict expects a dataclass instance, got {type(cfg).__name__}")
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cfg):
        v = getattr(cfg, f.name)
        if isinstance(v, enum.Enum):
            v = v.value
        elif isinstance(v, tuple):
            v = list(v)
        elif isinstance(v, Path):
            v = str(v)
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            v = config_to_dict(v)
        out[f.name] = v
    return out


def config_from_dict(cls: type[T], data: Any, what: str = "config") -> T:
    """Rebuild a config dataclass from :func:`config_to_dict`; unknown keys are an error."""
    if not isinstance(data, dict):
        raise DepthCheckpointError(f"{what}: expected a dict, got {type(data).__name__}")
    names = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = set(data) - set(names)
    if unknown:
        raise DepthCheckpointError(f"{what}: {cls.__name__} has no field(s) {sorted(unknown)}")
    kwargs = {}
    for k, v in data.items():
        kwargs[k] = tuple(v) if isinstance(v, list) else v
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise DepthCheckpointError(f"{what}: invalid {cls.__name__}: {err}") from err


def save_atomic(obj: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """``torch.save`` to a temporary file next to ``path``, then rename it over ``path``."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; a checkpoint is an ordinary file
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return dest


def load_checkpoint(path: str | os.PathLike[str], kinds: tuple[str, ...] = ("train", "generator")) -> dict[str, Any]:
    """Load a depth checkpoint with ``weights_only=True`` and check its format and kind.

    Raises:
        DepthCheckpointError: missing or unreadable file, not a depth checkpoint, or another kind.
    """
    p = Path(path)
    if not p.is_file():
        raise DepthCheckpointError(f"depth checkpoint {p} does not exist")
    ckpt: dict[str, Any] = load_file(p, DepthCheckpointError, formats=(FORMAT,), what="depth")
    if ckpt.get("version") != VERSION:
        raise DepthCheckpointError(f"{p}: depth checkpoint version {ckpt.get('version')!r}, this code reads {VERSION}")
    if ckpt.get("kind") not in kinds:
        raise DepthCheckpointError(f"{p}: checkpoint kind {ckpt.get('kind')!r}, expected one of {kinds}")
    return ckpt


def generator_from_checkpoint(ckpt: dict[str, Any], source: str = "checkpoint") -> UNetGenerator:
    """Build the generator a checkpoint describes and load its weights (fp16 weights become fp32)."""
    cfg = config_from_dict(GeneratorConfig, ckpt.get("generator_config"), f"{source}: generator_config")
    gen = UNetGenerator(cfg)
    state = ckpt.get("generator")
    if not isinstance(state, dict):
        raise DepthCheckpointError(f"{source}: no generator state dict")
    state = {k: (v.float() if torch.is_tensor(v) and v.is_floating_point() else v) for k, v in state.items()}
    try:
        gen.load_state_dict(state)
    except RuntimeError as err:
        raise DepthCheckpointError(f"{source}: generator weights do not match its config: {err}") from err
    return gen


def generator_checkpoint(
    gen: UNetGenerator, meta: dict[str, Any] | None = None, half: bool = False
) -> dict[str, Any]:
    """A ``kind = "generator"`` checkpoint dict (fp16 float tensors with ``half``; BN counters stay int)."""
    state = {}
    for k, v in gen.state_dict().items():
        t = v.detach().clone()
        state[k] = t.half() if half and t.is_floating_point() else t
    return {
        "format": FORMAT,
        "version": VERSION,
        "kind": "generator",
        "generator_config": config_to_dict(gen.config),
        "generator": state,
        "meta": dict(meta or {}),
    }
