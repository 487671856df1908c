"""ONNX Runtime's session options for this project's networks, in a module that imports no torch: the traced
in-memory path (:mod:`models.onnx_runtime`) and the exported files (:mod:`models.exported.runtime`) run alike."""

from __future__ import annotations

from typing import Any

import onnxruntime as ort


def session_options(threads: int, spinning: bool = False) -> Any:
    """A batch-1 network sharing a small CPU: ``threads`` intra-op threads, sequential, every graph optimisation
    (which also folds the exported files' fp16 -> fp32 weight casts once, at load), errors-only logging."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # Busy-waiting worker threads shave a little latency in a tight loop but burn the cores the
    # SITL renderer, the video decoder and the plugin share; off by default.
    so.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    so.log_severity_level = 3  # errors only
    return so
