"""A frozen torch module run by ONNX Runtime: the inference backend of the shipped networks.

Why: at batch 1 on this project's 2-core CPU, ONNX Runtime runs our depth generator 1.5-2x faster
than PyTorch eager (3-5x when other processes load the cores) and the controller's incremental step
about 2x, with the same float32 arithmetic (outputs agree to ~1e-6; ``uav-oa bench depth`` /
``bench control`` measure both in one run). The
module is exported to ONNX in memory when it is loaded (``torch.onnx.export``, the TorchScript
tracer), so the checkpoint stays the only file and is still read with ``weights_only=True``; the
graph ONNX Runtime executes is the one we just traced from our own code, never a file's.

A traced graph is a snapshot: it does not follow later changes to the module's parameters, so it is
for frozen inference (the plugin, evaluation, benchmarks), never for a network that trains.
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:  # torch is imported where a module is traced, so reading BACKENDS stays cheap (the CLI)
    import torch
    from torch import nn

from models.backends import BACKENDS as BACKENDS  # re-exported: the one definition is models.backends
from models.backends import DEFAULT_BACKEND as DEFAULT_BACKEND

OPSET = 17


class OnnxRuntimeError(RuntimeError):
    """ONNX Runtime (or the ``onnx`` package the exporter needs) is missing, or the export failed."""


def check_backend(backend: str) -> str:
    """Return ``backend`` if it is one of :data:`BACKENDS`, else raise ``ValueError`` naming them."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown inference backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    return backend


class OnnxModule:
    """``module`` traced at the example inputs' shapes and run by an ONNX Runtime CPU session.

    Call it with numpy arrays of exactly those shapes and dtypes; it returns the outputs as numpy
    arrays. (Inputs the traced graph does not read are checked, then left out of the feed.)
    """

    def __init__(
        self,
        module: nn.Module,
        example_inputs: Sequence[torch.Tensor],
        threads: int = 1,
        spinning: bool = False,
        what: str = "network",
    ) -> None:
        # deferred: importers that read DEFAULT_BACKEND (gcs_plugin.fly) would pay 1.2 s for torch (measured 2026-12-20)
        import torch

        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        try:  # deferred: a missing onnxruntime becomes an OnnxRuntimeError that names the torch backend
            import onnxruntime as ort

            from models.ort_options import session_options
        except ImportError as err:  # pragma: no cover - a dependency of the package
            raise OnnxRuntimeError(f"{what}: the onnxruntime backend needs `pip install onnxruntime` ({err}); "
                                   "or choose the torch backend") from err
        self.what = what
        self.input_names = [f"input{i}" for i in range(len(example_inputs))]
        self.input_shapes = [tuple(x.shape) for x in example_inputs]
        self.input_dtypes = [torch.empty(0, dtype=x.dtype).numpy().dtype for x in example_inputs]
        was_training = module.training
        module.eval()
        buf = io.BytesIO()
        try:
            with warnings.catch_warnings(), torch.no_grad():
                # the legacy exporter warns that it is deprecated, and that its trace fixes the shapes
                # (our input shape checks become constants): both are what we want here
                warnings.simplefilter("ignore")
                torch.onnx.export(module, tuple(example_inputs), buf,  # type: ignore[arg-type]  # file-like works
                                  input_names=self.input_names,
                                  opset_version=OPSET, dynamo=False)
        except Exception as err:
            raise OnnxRuntimeError(f"{what}: exporting to ONNX failed ({type(err).__name__}: {err}); "
                                   "is the `onnx` package installed? or choose the torch backend") from err
        finally:
            module.train(was_training)
        self.session = ort.InferenceSession(buf.getvalue(), session_options(threads, spinning),
                                            providers=["CPUExecutionProvider"])
        self._read = {i.name for i in self.session.get_inputs()}
        self.threads = threads

    def __call__(self, *inputs: npt.NDArray[Any]) -> list[npt.NDArray[Any]]:
        if len(inputs) != len(self.input_names):
            raise ValueError(f"{self.what}: expected {len(self.input_names)} inputs, got {len(inputs)}")
        feed: dict[str, npt.NDArray[Any]] = {}
        for name, shape, dtype, x in zip(self.input_names, self.input_shapes, self.input_dtypes, inputs, strict=True):
            if x.shape != shape or x.dtype != dtype:
                raise ValueError(f"{self.what}: expected a {dtype} input of shape {shape}, got {x.dtype} {x.shape}")
            if name in self._read:
                feed[name] = x
        return [np.asarray(y) for y in self.session.run(None, feed)]
