"""The inference runtimes the networks can fly on: names only, so a command line can list them without
importing either runtime."""

from __future__ import annotations

BACKENDS = ("onnxruntime", "torch")
"""``onnxruntime`` (the networks traced into an ONNX Runtime session) or ``torch`` (PyTorch eager)."""
DEFAULT_BACKEND = "onnxruntime"
