"""The depth network: pix2pix (U-Net generator + 70x70 PatchGAN) from one RGB frame to metric depth.

Modules (one job each): :mod:`~models.depth.networks` (generator, discriminator, configs, output
scaling), :mod:`~models.depth.losses` (cGAN + lambda L1), :mod:`~models.depth.metrics` (L1, AbsRel,
RMSE, delta on valid pixels), :mod:`~models.depth.augment` (the paper's offline augmentation),
:mod:`~models.depth.dataset` (the RGB-D pairs' on-disk format), :mod:`~models.depth.views` (viewpoints
in the simulated worlds and their rendered views), :mod:`~models.depth.export` (``uav-oa dataset depth``),
:mod:`~models.depth.train` (training, fine-tuning, exact resume), :mod:`~models.depth.scoring` (a
generator's losses, metrics and sample grid on a split), :mod:`~models.depth.training_log` (the training
losses a run's log gives), :mod:`~models.depth.evaluate` (the paper's table),
:mod:`~models.depth.estimator` (:class:`DepthEstimator`), :mod:`~models.depth.predict` (image files ->
PNGs), :mod:`~models.depth.bench` (FPS vs the paper-size net), :mod:`~models.depth.control_eval` (the
controller on predicted depth), :mod:`~models.depth.cli` (the command-line parsers).

Importing this package does not import torch; the names below load their module on first use.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "DepthEstimator": "models.depth.estimator",
    "GeneratorConfig": "models.depth.networks",
    "DiscriminatorConfig": "models.depth.networks",
    "UNetGenerator": "models.depth.networks",
    "PatchDiscriminator": "models.depth.networks",
    "TrainConfig": "models.depth.train",
    "train": "models.depth.train",
    "predict_images": "models.depth.predict",
    "bench_depth": "models.depth.bench",
    "DepthError": "models.depth.errors",
    "DepthCheckpointError": "models.depth.errors",
    "DepthInputError": "models.depth.errors",
    "DepthDatasetError": "models.depth.errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'models.depth' has no attribute {name!r}")
