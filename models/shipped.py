"""Where the shipped weights live (``models/weights/<name>.pt``): one place for flying, evaluation, benchmarks
and shipping, so a retrained network is found by every reader the same way."""

from __future__ import annotations

from pathlib import Path

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
"""The folder of the shipped checkpoints (package data, installed with ``models``)."""
DEPTH_NAME = "depth_g"
"""The depth generator's file stem."""
EXPORTS_DIR = WEIGHTS_DIR
"""The folder of the shipped exports (``manifest.json`` and the ``.onnx`` files ``uav-oa export onnx`` wrote from
the shipped checkpoints), beside them: what ``uav-oa fly`` and ``uav-oa demo`` fly by default."""


def shipped_weights(name: str) -> Path:
    """The shipped checkpoint of ``name`` (a control policy such as ``darqn``, or :data:`DEPTH_NAME`)."""
    return WEIGHTS_DIR / f"{name}.pt"


__all__ = ["DEPTH_NAME", "EXPORTS_DIR", "WEIGHTS_DIR", "shipped_weights"]
