"""Control checkpoints and policy files: their formats, and loading a network to fly without the trainer.

A training checkpoint (``checkpoints/step_*/state.pt``, :data:`CHECKPOINT_FORMAT`) holds the online network
with the rest of the learner's state; a policy file (``policy.pt``, the shipped ``models/weights/<algo>.pt``,
:data:`POLICY_FORMAT`) holds the network alone. Both are read with ``weights_only=True``
(:func:`models.checkpoint_io.load_file`). Flying, evaluation and shipping import this module, never the
trainer with its replay, targets and curriculum.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from models.checkpoint_io import load_file
from models.control.errors import CheckpointError
from models.control.networks import QNetwork, make_network, network_config_from_dict, network_config_to_dict

CHECKPOINT_FORMAT = "uav-oa/control-checkpoint"
POLICY_FORMAT = "uav-oa/control-policy"
FORMAT_VERSION = 1


def atomic_torch_save(obj: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_tagged(path: Path) -> dict[str, Any]:
    try:
        data: dict[str, Any] = load_file(path, CheckpointError, formats=(CHECKPOINT_FORMAT, POLICY_FORMAT),
                                         what="control")
    except FileNotFoundError:
        raise CheckpointError(f"no checkpoint at {path}") from None
    if data.get("version") != FORMAT_VERSION:
        raise CheckpointError(f"{path} has format version {data.get('version')}, this code reads {FORMAT_VERSION}")
    return data


def load_replay_state(path: Path) -> dict[str, Any]:
    try:
        state: dict[str, Any] = load_file(path, CheckpointError)
    except FileNotFoundError:
        raise CheckpointError(f"no replay buffer at {path} (the checkpoint names it)") from None
    return state


def load_network_state(network: QNetwork, state: dict[str, Tensor], source: str, algo: str | None = None) -> None:
    """``network.load_state_dict(state)`` with a clear :class:`CheckpointError` on any mismatch."""
    if algo is not None and algo != network.name:
        raise CheckpointError(f"{source} holds a {algo!r} network, but a {network.name!r} network was asked for")
    own = network.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = [f"{k}: checkpoint {tuple(state[k].shape)} vs network {tuple(own[k].shape)}"
              for k in own if k in state and state[k].shape != own[k].shape]
    if missing or unexpected or shapes:
        parts = []
        if shapes:
            parts.append("shape mismatch " + "; ".join(shapes[:5]))
        if missing:
            parts.append(f"missing {missing[:5]}")
        if unexpected:
            parts.append(f"unexpected {unexpected[:5]}")
        raise CheckpointError(f"{source} does not fit this {network.name!r} network ({network.config}): "
                              + ", ".join(parts))
    network.load_state_dict(state)


def checkpoint_dirs(run_dir: Path) -> list[Path]:
    """Complete checkpoints of a run, oldest first."""
    root = run_dir / "checkpoints"
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and p.name.startswith("step_") and (p / "state.pt").exists())


def load_checkpoint(path: Path) -> dict[str, Any]:
    """The ``state.pt`` of a checkpoint folder (or the file itself), loaded with ``weights_only=True``."""
    file = path / "state.pt" if path.is_dir() else path
    data = load_tagged(file)
    if data["format"] != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{file} is a policy file, not a training checkpoint")
    return data


def export_policy(network: QNetwork, path: Path, *, half: bool = False, extra: dict[str, Any] | None = None) -> None:
    """Write the network alone (``policy.pt``); ``half`` stores fp16 weights (loaded back as fp32)."""
    sd = {
        k: (v.half() if half and v.is_floating_point() else v).detach().cpu() for k, v in network.state_dict().items()
    }
    atomic_torch_save({"format": POLICY_FORMAT, "version": FORMAT_VERSION, "algo": network.name,
                        "network_config": network_config_to_dict(network.config), "state_dict": sd,
                        **(extra or {})}, path)


def load_policy(path: Path | str, algo: str | None = None, device: str | torch.device = "cpu") -> QNetwork:
    """A network from ``policy.pt``, a checkpoint's ``state.pt`` or a checkpoint/run folder (newest checkpoint).

    Raises :class:`CheckpointError` when the file holds another network than ``algo`` (when given).
    """
    path = Path(path)
    if path.is_dir() and not (path / "state.pt").exists():
        found = checkpoint_dirs(path)
        if (path / "policy.pt").exists():
            path = path / "policy.pt"
        elif found:
            path = found[-1]
        else:
            raise CheckpointError(f"{path} holds no policy.pt and no checkpoint")
    file = path / "state.pt" if path.is_dir() else path
    data = load_tagged(file)
    name = str(data["algo"])
    if algo is not None and algo != name:
        raise CheckpointError(f"{file} holds a {name!r} network, but a {algo!r} network was asked for")
    try:
        cfg = network_config_from_dict(name, data["network_config"])
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"{file}: unreadable network config: {err}") from err
    net = make_network(name, cfg)
    state = data["state_dict"] if data["format"] == POLICY_FORMAT else data["online"]
    state = {k: v.float() if v.is_floating_point() else v for k, v in state.items()}
    load_network_state(net, state, str(file), name)
    return net.to(device).eval()


__all__ = [
    "CHECKPOINT_FORMAT", "FORMAT_VERSION", "POLICY_FORMAT", "atomic_torch_save", "checkpoint_dirs", "export_policy",
    "load_checkpoint", "load_network_state", "load_policy", "load_replay_state", "load_tagged",
]
