"""``manifest.json``: what a folder of exported networks holds, and the check it passes before anything flies.

The manifest tells a runtime everything it needs besides the ``.onnx`` files themselves, so nothing of this
package's PyTorch code is needed to fly them:

* ``format``, ``version``: :data:`FORMAT`, :data:`VERSION`;
* ``camera``: the :class:`flight.camera.CameraModel` the depth network expects, as ``dataclasses.asdict`` (the
  form the depth datasets' manifests store their camera in; read back with ``CameraModel(**camera)``);
* ``normalisation``: the depth network's input (square size, resize, ``x * scale + offset`` on RGB 0..255, NCHW)
  and output (metres, its range), and the controllers' observation (:class:`flight.observation.ObservationConfig`);
* ``decision_period_s``: the period the controllers were trained with;
* ``actions``: the action names in Q-value order (:class:`flight.actions.Action`);
* ``networks``: per network (``depth`` and the controllers by policy name) its ``file`` (a name in the folder),
  ``sha256`` (of the file), ``source_sha256`` (of the ``.pt`` checkpoint it was exported from), ``inputs`` and
  ``outputs`` (name, shape, dtype, role; a ``state`` output names the input it ``feeds`` at the next step).

:func:`read_manifest` is all or nothing: another format or version, a missing key or file, a file whose sha256
differs, each is one :class:`~models.exported.errors.ExportError` line naming the file. Nothing here imports torch
or ONNX Runtime.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flight.camera import CameraModel
from models.exported.errors import ExportError

FORMAT = "uav-oa/onnx-export"
VERSION = 1
MANIFEST_NAME = "manifest.json"
KEYS = ("format", "version", "camera", "normalisation", "decision_period_s", "actions", "networks")
"""The manifest's keys, exactly."""
NETWORK_KEYS = ("file", "sha256", "source_sha256", "inputs", "outputs")
"""Each network's keys, exactly."""
DEPTH = "depth"
"""The depth network's name in ``networks``; the controllers go by their policy names."""
ROLES = ("image", "depth", "observation", "state", "q_values", "attention", "hidden")
"""What an input or output is: the depth network's ``image`` in and ``depth`` (metres) out; a controller step's
``observation`` in, its ``q_values``, ``attention`` (DARQN), ``hidden`` (recurrent) out, and its ``state``."""


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    """The file's sha256 (hex), read in 1 MiB blocks."""
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def camera_to_dict(camera: CameraModel) -> dict[str, Any]:
    """The camera as the depth datasets' manifests store it (``dataclasses.asdict``, JSON primitives)."""
    out: dict[str, Any] = json.loads(json.dumps(dataclasses.asdict(camera)))
    return out


@dataclass(frozen=True)
class TensorSpec:
    """One input or output of an exported network."""

    name: str
    shape: tuple[int, ...]
    dtype: str
    """A numpy dtype name: ``float32``, ``int64``, ``bool``."""
    role: str
    """One of :data:`ROLES`."""
    feeds: str | None = None
    """A ``state`` output: the input it becomes at the next step."""

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"name": self.name, "shape": list(self.shape), "dtype": self.dtype, "role": self.role}
        if self.feeds is not None:
            d["feeds"] = self.feeds
        return d

    @classmethod
    def from_dict(cls, data: Any, where: str) -> TensorSpec:
        if not isinstance(data, dict) or not {"name", "shape", "dtype", "role"} <= set(data):
            raise ExportError(f"{where}: expected an object with name, shape, dtype and role, got {data!r}")
        shape = data["shape"]
        if not (isinstance(shape, list) and all(isinstance(n, int) and n >= 0 for n in shape)):
            raise ExportError(f"{where}: shape {shape!r} is not a list of sizes")
        if data["role"] not in ROLES:
            raise ExportError(f"{where}: role {data['role']!r} is not one of {', '.join(ROLES)}")
        feeds = data.get("feeds")
        return cls(str(data["name"]), tuple(shape), str(data["dtype"]), str(data["role"]),
                   None if feeds is None else str(feeds))


@dataclass(frozen=True)
class NetworkEntry:
    """One network of the manifest."""

    name: str
    file: str
    sha256: str
    source_sha256: str
    inputs: tuple[TensorSpec, ...]
    outputs: tuple[TensorSpec, ...]

    def as_dict(self) -> dict[str, Any]:
        return {"file": self.file, "sha256": self.sha256, "source_sha256": self.source_sha256,
                "inputs": [t.as_dict() for t in self.inputs], "outputs": [t.as_dict() for t in self.outputs]}


@dataclass(frozen=True)
class Manifest:
    """A checked manifest and the folder it describes."""

    folder: Path
    camera: CameraModel
    normalisation: dict[str, Any]
    decision_period_s: float
    actions: tuple[str, ...]
    networks: dict[str, NetworkEntry]

    @property
    def path(self) -> Path:
        return self.folder / MANIFEST_NAME

    def network(self, name: str) -> NetworkEntry:
        """The entry of ``name``; ExportError naming what the folder has when it is not there."""
        if name not in self.networks:
            raise ExportError(f"{self.path}: no {name!r} network (it has {', '.join(self.networks) or 'none'}); "
                              f"export it with `uav-oa export onnx {self.folder}`")
        return self.networks[name]

    def read_network(self, name: str) -> bytes:
        """The bytes of ``name``'s file, checked against the manifest's sha256 again (what a session loads is what
        was checked, even if the file changed since :func:`read_manifest`)."""
        entry = self.network(name)
        data = _read(self.folder / entry.file, name)
        _check_hash(self.folder / entry.file, sha256_bytes(data), entry.sha256)
        return data

    def as_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": VERSION, "camera": camera_to_dict(self.camera),
                "normalisation": self.normalisation, "decision_period_s": self.decision_period_s,
                "actions": list(self.actions), "networks": {n: e.as_dict() for n, e in self.networks.items()}}


def write_manifest(manifest: Manifest) -> Path:
    """``manifest.json`` in the manifest's folder, written atomically (a temporary file, then a rename)."""
    path = manifest.path
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(manifest.as_dict(), indent=1) + "\n")
    os.replace(tmp, path)
    return path


def _read(path: Path, name: str) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise ExportError(f"{path}: missing (the manifest lists it as the {name!r} network)") from None
    except OSError as err:
        raise ExportError(f"{path}: cannot read the file ({err.strerror or err})") from err


def _check_hash(path: Path, got: str, want: str) -> None:
    if got != want:
        raise ExportError(f"{path}: its sha256 {got[:16]}... is not the manifest's {want[:16]}...: not the file that "
                          "was exported; it was not loaded")


def _network(name: str, data: Any, where: str, folder: Path) -> NetworkEntry:
    if not isinstance(data, dict) or set(data) != set(NETWORK_KEYS):
        keys = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise ExportError(f"{where}: expected exactly the keys {', '.join(NETWORK_KEYS)}, got {keys}")
    file = data["file"]
    if not isinstance(file, str) or not file or Path(file).name != file or file in (".", ".."):
        raise ExportError(f"{where}: file {file!r} is not a file name in {folder}")
    for key in ("sha256", "source_sha256"):
        if not (isinstance(data[key], str) and len(data[key]) == 64):
            raise ExportError(f"{where}: {key} {data[key]!r} is not a sha256 (64 hex digits)")
    specs = {}
    for key in ("inputs", "outputs"):
        if not isinstance(data[key], list) or not data[key]:
            raise ExportError(f"{where}: {key} must be a non-empty list")
        specs[key] = tuple(TensorSpec.from_dict(t, f"{where}.{key}[{i}]") for i, t in enumerate(data[key]))
    return NetworkEntry(name, file, data["sha256"], data["source_sha256"], specs["inputs"], specs["outputs"])


def read_manifest(folder: str | os.PathLike[str], check_files: bool = True) -> Manifest:
    """The manifest of ``folder``, checked: format, version, keys, and (``check_files``) every listed file there
    with the listed sha256.

    Raises:
        ExportError: one line naming the file and what is wrong with it.
    """
    root = Path(folder)
    path = root / MANIFEST_NAME
    if not path.is_file():
        raise ExportError(f"{root}: no {MANIFEST_NAME}, so not a folder of exported networks (write one with "
                          f"`uav-oa export onnx {root}`)")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ExportError(f"{path}: not a manifest of exported networks ({err})") from err
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise ExportError(f"{path}: format {found!r}, not {FORMAT!r}: not a manifest of uav-oa's exported networks")
    if data.get("version") != VERSION:
        raise ExportError(f"{path}: export format version {data.get('version')!r}, this uav-oa reads version "
                          f"{VERSION}; export the networks again with `uav-oa export onnx {root}`")
    if set(data) != set(KEYS):
        raise ExportError(f"{path}: expected exactly the keys {', '.join(KEYS)}, got {', '.join(sorted(data))}")
    try:
        camera = CameraModel(**data["camera"])
    except (TypeError, ValueError) as err:
        raise ExportError(f"{path}: camera {data['camera']!r} is not a camera model ({err})") from err
    networks = data["networks"]
    if not isinstance(networks, dict) or not networks:
        raise ExportError(f"{path}: networks must name at least one network")
    entries = {name: _network(name, net, f"{path}: networks.{name}", root) for name, net in networks.items()}
    actions, period, norm = data["actions"], data["decision_period_s"], data["normalisation"]
    if not (isinstance(actions, list) and actions and all(isinstance(a, str) for a in actions)):
        raise ExportError(f"{path}: actions must be a list of action names, got {actions!r}")
    if not (isinstance(period, (int, float)) and period > 0) or not isinstance(norm, dict):
        raise ExportError(f"{path}: decision_period_s must be > 0 and normalisation an object")
    if check_files:
        for entry in entries.values():
            file = root / entry.file
            if not file.is_file():
                raise ExportError(f"{file}: missing (the manifest lists it as the {entry.name!r} network)")
            _check_hash(file, sha256_file(file), entry.sha256)
    return Manifest(root, camera, norm, float(period), tuple(actions), entries)


__all__ = ["DEPTH", "FORMAT", "KEYS", "MANIFEST_NAME", "NETWORK_KEYS", "ROLES", "VERSION", "Manifest",
           "NetworkEntry", "TensorSpec", "camera_to_dict", "read_manifest", "sha256_bytes", "sha256_file",
           "write_manifest"]
