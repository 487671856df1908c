"""PyTorch is an extra, ``uav-oa[torch]``: training, export, evaluation and the torch backend need it; flying the
exported networks (:mod:`models.exported`) does not, so a companion computer installs ONNX Runtime alone.

One message for every place that finds it missing, naming the extra and the pinned CPU build (an unpinned
``torch`` resolves to a multi-GB CUDA build).
"""

from __future__ import annotations

import importlib.util

TORCH_INSTALL = 'pip install torch==2.13.0 "uav-oa[torch]"'
"""How to add PyTorch to an install of this package (the extra, with the CPU build pinned)."""


def torch_missing(what: str) -> str:
    """The one-line error for ``what`` (an option or a command) when PyTorch is not installed."""
    return f"{what} needs PyTorch, which is not installed: {TORCH_INSTALL}"


def torch_installed() -> bool:
    """Whether ``import torch`` would find the package, without importing it (1.2 s on this project's CPU)."""
    try:
        return importlib.util.find_spec("torch") is not None
    except (ImportError, ValueError):  # a broken or half-removed install: as good as none
        return False


def is_missing_torch(err: BaseException) -> bool:
    """Whether ``err`` is Python failing to import PyTorch (or a part of it)."""
    name = getattr(err, "name", None) or ""
    return isinstance(err, ImportError) and (name == "torch" or name.startswith("torch."))


__all__ = ["TORCH_INSTALL", "is_missing_torch", "torch_installed", "torch_missing"]
