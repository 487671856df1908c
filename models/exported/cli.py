"""The parser of ``uav-oa export onnx`` (argparse only, so ``uav-oa --help`` imports no torch or ONNX)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    _Sub = argparse._SubParsersAction[argparse.ArgumentParser]

POLICIES = ("darqn", "drqn", "d3qn", "dqn")
"""The network controllers (:data:`models.exported.export.NETWORK_POLICIES`)."""


def add_export_commands(sub: _Sub) -> None:
    """``export onnx DIR``: sets ``export_command`` to ``onnx``."""
    p = sub.add_parser("export", help="the networks as files for other runtimes (a companion computer)")
    export_sub = p.add_subparsers(dest="export_command", required=True)
    onnx = export_sub.add_parser(
        "onnx", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        help="the depth network and the controllers' step as .onnx files with a manifest.json",
        description="Traces the depth network and each controller's incremental step (its recurrent state and "
        "the L = 10 history as explicit inputs and outputs) from their .pt checkpoints into DIR/*.onnx, checks "
        "each against PyTorch, and writes DIR/manifest.json (camera, normalisation, decision period, actions, "
        "and per file its sha256 and its checkpoint's). `uav-oa fly --models DIR` and `uav-oa demo --models DIR` "
        "fly them with ONNX Runtime alone. Needs PyTorch (the torch extra).",
    )
    onnx.add_argument("out", type=Path, metavar="DIR", help="folder to write (files of the same names are replaced)")
    onnx.add_argument("--policy", nargs="+", choices=POLICIES, default=list(POLICIES),
                      help="the controllers to export")
    onnx.add_argument("--checkpoint", action="append", default=[], metavar="NAME=PATH",
                      help="weights of a controller (default: the shipped models/weights/NAME.pt)")
    onnx.add_argument("--depth-checkpoint", type=Path, default=None, metavar="PATH",
                      help="depth weights (default: the shipped models/weights/depth_g.pt)")
    onnx.add_argument("--json", action="store_true", help="print the summary as one JSON line")
