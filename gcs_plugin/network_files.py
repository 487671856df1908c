"""Which files the two networks fly from, decided in one place and checked before anything connects.

By default both fly from exported networks (``manifest.json`` and ``.onnx`` files: the shipped ones in
``models/weights/``, or ``--models DIR`` from ``uav-oa export onnx``) with ONNX Runtime alone, so a companion
computer needs no PyTorch. A network given as a ``.pt`` checkpoint (``--checkpoint``, ``--depth-checkpoint``),
``--int8`` and ``--backend torch`` load the checkpoints with PyTorch instead (the ``torch`` extra); without it
installed that is one error naming the option and the extra. Exports that fail their check (no manifest, another
format version, a missing file, a hash that differs) are one error here, before the video opens or the vehicle is
connected, so a vehicle is never armed on them.
"""

from __future__ import annotations

from pathlib import Path

from flight.camera import CameraModel
from flight.commands import CommandConfig
from gcs_plugin.errors import PluginError
from models.exported.errors import ExportError
from models.exported.manifest import Manifest, read_manifest
from models.exported.runtime import ExportedDepth
from models.shipped import EXPORTS_DIR
from models.torch_extra import torch_installed, torch_missing


def exports_folder(models: Path | None) -> Path:
    """``--models DIR``, else the shipped exports (:data:`models.shipped.EXPORTS_DIR`)."""
    return models if models is not None else EXPORTS_DIR


def open_exports(models: Path | None, require: tuple[str, ...] = ()) -> Manifest:
    """The checked manifest of ``models`` (None: the shipped exports), holding the networks named in ``require``;
    PluginError naming what failed."""
    folder = exports_folder(models)
    what = f"--models {folder}" if models is not None else "the shipped exported networks"
    try:
        manifest = read_manifest(folder)
        for name in require:
            manifest.network(name)
    except ExportError as err:
        hint = "" if models is not None else "; reinstall the package, or fly .pt checkpoints with PyTorch"
        raise PluginError(f"{what}: {err}{hint}") from err
    period = CommandConfig().decision_period_s
    if abs(manifest.decision_period_s - period) > 1e-9:
        raise PluginError(f"{what}: the controllers were exported for decisions every {manifest.decision_period_s:g} s,"
                          f" this plugin decides every {period:g} s")
    return manifest


def check_options(models: Path | None, backend: str, int8: bool = False) -> None:
    """ValueError for options that contradict ``--models`` (which flies exports with ONNX Runtime)."""
    if models is None:
        return
    if backend == "torch":
        raise ValueError("--models flies the exported networks with ONNX Runtime, --backend torch flies .pt "
                         "checkpoints with PyTorch: choose one")
    if int8:
        raise ValueError("--int8 quantises a .pt checkpoint in PyTorch, --models flies the exported controller: "
                         "choose one")


def controller_torch_option(checkpoint: Path | None, int8: bool, backend: str) -> str | None:
    """The option that makes the controller load a ``.pt`` with PyTorch, or None: it flies from the exports."""
    if backend == "torch":
        return "--backend torch"
    if int8:
        return "--int8"
    return None if checkpoint is None else f"--checkpoint {checkpoint}"


def depth_torch_option(depth_checkpoint: Path | None, backend: str) -> str | None:
    """The option that makes the depth network load a ``.pt`` with PyTorch, or None: it flies from the exports."""
    if backend == "torch":
        return "--backend torch"
    return None if depth_checkpoint is None else f"--depth-checkpoint {depth_checkpoint}"


def require_torch(option: str) -> None:
    """PluginError naming ``option`` and the ``torch`` extra when PyTorch is not installed."""
    if not torch_installed():
        raise PluginError(torch_missing(option))


def exported_depth(models: Path | None, camera: CameraModel, threads: int | None = None) -> ExportedDepth:
    """The exported depth network of ``models``, for frames of ``camera`` (the one it was exported for)."""
    manifest = open_exports(models)
    if manifest.camera != camera:
        raise PluginError(f"{manifest.path}: the depth network was exported for the camera {manifest.camera}, the "
                          f"flight's is {camera}")
    try:
        return ExportedDepth(manifest, threads)
    except ExportError as err:
        raise PluginError(f"depth network: {err}") from err
