"""Controllers the plugin can fly: the paper's baselines and the Q-networks, behind one interface.

A controller sees the History of the last L observations at each decision and returns the action,
with the Q-values and attention weights when it has them (for the recorder and the live view).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from flight.actions import Action
from flight.policy import make_baseline
from gcs_plugin.errors import PluginError
from gcs_plugin.network_files import check_options, controller_torch_option, open_exports, require_torch
from models.exported.errors import ExportError
from models.exported.manifest import Manifest
from models.exported.runtime import ExportedPolicy
from models.onnx_runtime import DEFAULT_BACKEND, OnnxRuntimeError
from models.shipped import shipped_weights

POLICIES = ("darqn", "drqn", "d3qn", "dqn", "straight", "random")
"""Values of ``--policy``."""
NETWORK_POLICIES = ("darqn", "drqn", "d3qn", "dqn")


class Decision(NamedTuple):
    """One decision."""

    action: Action
    q_values: npt.NDArray[np.float32] | None
    attention: npt.NDArray[np.float32] | None


class Controller(Protocol):
    """Chooses an action from the history (frames (L, 84, 84) oldest first, mask (L,))."""

    name: str

    def reset(self) -> None: ...

    def decide(self, frames: npt.NDArray[np.float32], mask: npt.NDArray[np.bool_]) -> Decision: ...


class BaselineController:
    """Straight or random (the paper's network-free baselines)."""

    def __init__(self, name: str, seed: int | None = None) -> None:
        self.name = name
        self._policy = make_baseline(name, seed)

    def reset(self) -> None:
        self._policy.reset()

    def decide(self, frames: npt.NDArray[np.float32], mask: npt.NDArray[np.bool_]) -> Decision:
        return Decision(self._policy.act(frames[-1]), None, None)


class NetworkController:
    """A Q-network flown incrementally: one encoder pass per decision (``models.control``)."""

    def __init__(self, name: str, checkpoint: Path | None = None, int8: bool = False,
                 backend: str = DEFAULT_BACKEND) -> None:
        """``backend``: ``onnxruntime`` (the whole step traced into one ONNX Runtime call) or ``torch``; with
        ``int8`` the network stays in torch (its quantised layer does not trace)."""
        # deferred: models.control loads torch, 1.3 s of `uav-oa fly` start-up that a baseline flight (straight,
        # random) never needs (measured 2026-12-20)
        from models.control.checkpoints import load_policy
        from models.control.errors import CheckpointError
        from models.control.incremental import IncrementalPolicy
        from models.control.quantize import quantize_for_inference

        path = checkpoint if checkpoint is not None else shipped_weights(name)
        if not path.exists():
            raise PluginError(f"policy {name!r}: no weights at {path} (train them with `uav-oa train control "
                              f"--algo {name}` or pass --checkpoint)")
        try:
            network = load_policy(path, algo=name)
        except CheckpointError as err:  # its message names the file
            raise PluginError(f"policy {name!r}: {err}") from err
        except Exception as err:  # torch's own: name the file
            raise PluginError(f"policy {name!r}: cannot load {path}: {err}") from err
        if int8:
            try:
                network = quantize_for_inference(network)
            except RuntimeError as err:
                raise PluginError(f"policy {name!r}: --int8: {err}") from err
        self.name = name
        self.path = path
        try:
            self._policy = IncrementalPolicy(network, backend="torch" if int8 else backend)
        except (OnnxRuntimeError, ValueError) as err:
            raise PluginError(f"policy {name!r}: {err}") from err

    def reset(self) -> None:
        self._policy.reset()

    def decide(self, frames: npt.NDArray[np.float32], mask: npt.NDArray[np.bool_]) -> Decision:
        out = self._policy.step(frames[-1])
        q = out.q[0].detach().cpu().numpy().astype(np.float32)
        att = None if out.attention is None else out.attention[0].detach().cpu().numpy().astype(np.float32)
        return Decision(Action(int(np.argmax(q))), q, att)


class ExportedController:
    """A Q-network flown from its exported step with ONNX Runtime alone (:mod:`models.exported.runtime`): no torch."""

    def __init__(self, name: str, manifest: Manifest) -> None:
        try:
            self._policy = ExportedPolicy(manifest, name)
        except ExportError as err:  # its message names the file
            raise PluginError(f"policy {name!r}: {err}") from err
        self.name = name
        self.path = manifest.folder / manifest.network(name).file

    def reset(self) -> None:
        self._policy.reset()

    def decide(self, frames: npt.NDArray[np.float32], mask: npt.NDArray[np.bool_]) -> Decision:
        out = self._policy.step(frames[-1])
        return Decision(Action(int(np.argmax(out.q_values))), out.q_values, out.attention)


def make_controller(
    name: str, checkpoint: Path | None = None, seed: int | None = None, int8: bool = False,
    backend: str = DEFAULT_BACKEND, models: Path | None = None,
) -> Controller:
    """A controller by ``--policy`` name. Networks fly from the exports in ``models`` (None: the shipped ones,
    :mod:`gcs_plugin.network_files`) unless ``checkpoint``, ``int8`` or ``backend = "torch"`` ask for a ``.pt``
    file in PyTorch (:class:`NetworkController`: ``checkpoint`` or the shipped weights).

    ``int8``: the encoder's big layer in int8 (:mod:`models.control.quantize`); ``backend``: the
    networks' runtime. The baselines ignore all three.
    """
    if name in ("straight", "random"):
        return BaselineController(name, seed)
    if name in NETWORK_POLICIES:
        check_options(models, backend, int8)
        option = controller_torch_option(checkpoint, int8, backend)
        if option is None:
            return ExportedController(name, open_exports(models))
        require_torch(option)
        return NetworkController(name, checkpoint, int8, backend)
    raise PluginError(f"unknown policy {name!r}; choose one of {', '.join(POLICIES)}")
