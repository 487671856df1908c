"""``uav-oa export onnx`` on small networks, and the exports' check: a manifest of another version, a missing file,
a file whose hash or inputs are not the manifest's, each one clear error before anything runs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from flight.actions import Action
from flight.camera import CameraModel
from models.control.checkpoints import export_policy, load_policy
from models.control.incremental import IncrementalPolicy
from models.control.networks import DRQNConfig, default_config, make_network
from models.depth.checkpoint import generator_checkpoint, save_atomic
from models.depth.estimator import DepthEstimator
from models.depth.networks import GeneratorConfig, UNetGenerator
from models.exported.errors import ExportError
from models.exported.export import export_onnx
from models.exported.manifest import KEYS, MANIFEST_NAME, NETWORK_KEYS, read_manifest, sha256_file
from models.exported.runtime import ExportedDepth, ExportedPolicy

ROOT = Path(__file__).resolve().parents[2]
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A small depth generator and a small DARQN and DRQN, saved as the shipped ones are (fp16)."""
    root = tmp_path_factory.mktemp("ckpt")
    torch.manual_seed(0)
    depth = save_atomic(generator_checkpoint(UNetGenerator(GeneratorConfig(input_size=32, base_filters=4)), half=True),
                        root / "g.pt")
    darqn, drqn = root / "darqn.pt", root / "drqn.pt"
    export_policy(make_network("darqn", default_config("darqn")), darqn, half=True)
    export_policy(make_network("drqn", DRQNConfig(lstm_hidden=16)), drqn, half=True)
    return {"depth": depth, "darqn": darqn, "drqn": drqn}


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory, checkpoints: dict[str, Path]) -> Path:
    out = tmp_path_factory.mktemp("exported")
    export_onnx(out, ("darqn", "drqn"), {"darqn": checkpoints["darqn"], "drqn": checkpoints["drqn"]},
                checkpoints["depth"])
    return out


def _copy(exported: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "models"
    shutil.copytree(exported, dest)
    return dest


def test_the_manifest_has_exactly_its_keys_and_the_files_their_hashes(exported: Path) -> None:
    raw = json.loads((exported / MANIFEST_NAME).read_text())
    assert sorted(raw) == sorted(KEYS)
    assert sorted(raw["networks"]) == ["darqn", "depth", "drqn"]
    assert all(sorted(net) == sorted(NETWORK_KEYS) for net in raw["networks"].values())
    assert CameraModel(**raw["camera"]) == CameraModel() and raw["actions"] == [a.name for a in Action]
    assert sorted(p.name for p in exported.iterdir()) == ["darqn.onnx", "depth_g.onnx", "drqn.onnx", MANIFEST_NAME]
    darqn = {s["name"]: s for s in raw["networks"]["darqn"]["inputs"]}
    assert list(darqn) == ["frame", "step", "features", "keys", "mask", "h", "c"]
    assert darqn["features"]["shape"] == [10, 512] and darqn["mask"]["dtype"] == "bool"
    assert [s["name"] for s in raw["networks"]["drqn"]["inputs"]] == ["frame", "step", "h", "c"]
    assert read_manifest(exported).network("depth").file == "depth_g.onnx"


def test_the_exports_run_as_the_checkpoints_do(exported: Path, checkpoints: dict[str, Path]) -> None:
    """What the export checked on its own (1e-4 m, 1e-5), on the frames of the in-memory ONNX tests."""
    manifest = read_manifest(exported)
    depth, want = ExportedDepth(manifest, threads=1), DepthEstimator.load(checkpoints["depth"], backend="torch")
    for frame in np.random.default_rng(1).integers(0, 256, (3, 240, 320, 3), dtype=np.uint8):
        np.testing.assert_allclose(depth.predict(frame), want.predict(frame), rtol=0, atol=1e-4)
    for name in ("darqn", "drqn"):
        policy, torch_policy = ExportedPolicy(manifest, name), IncrementalPolicy(load_policy(checkpoints[name]))
        rng = np.random.default_rng(0)
        for length in (23, 6):  # two episodes, the window sliding
            policy.reset()
            torch_policy.reset()
            for _ in range(length):
                obs = rng.uniform(0.03, 1.0, (84, 84)).astype(np.float32)
                got, ref = policy.step(obs), torch_policy.step(obs)
                np.testing.assert_allclose(got.q_values, ref.q[0].numpy(), rtol=0, atol=1e-5)
                assert (got.attention is None) == (name != "darqn")


def test_weights_are_stored_as_fp16_where_that_is_exact(exported: Path, checkpoints: dict[str, Path]) -> None:
    """The fp16 checkpoints' values fit fp16 exactly: the file is about the checkpoint's size, not twice it."""
    size, source = (exported / "darqn.onnx").stat().st_size, checkpoints["darqn"].stat().st_size
    assert size < 1.2 * source, (size, source)


BAD = {
    "a file that is not the exported one": (lambda d: _flip_byte(d / "darqn.onnx"),
                                           r"darqn\.onnx: its sha256 [0-9a-f]+\.\.\. is not the manifest's"),
    "another format version": (lambda d: _edit(d, version=2),
                               r"export format version 2, this uav-oa reads version 1; export the networks again"),
    "another format": (lambda d: _edit(d, format="something-else"), r"not a manifest of uav-oa's exported networks"),
    "a missing file": (lambda d: (d / "drqn.onnx").unlink(), r"drqn\.onnx: missing \(the manifest lists it"),
    "no manifest": (lambda d: (d / MANIFEST_NAME).unlink(), r"no manifest\.json, so not a folder of exported"),
    "a file outside the folder": (lambda d: _edit_network(d, "drqn", file="../drqn.onnx"),
                                  r"file '\.\./drqn\.onnx' is not a file name in"),
    "a key too many": (lambda d: _edit(d, created="today"), r"expected exactly the keys"),
}


def _flip_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _edit(folder: Path, **changes: object) -> None:
    path = folder / MANIFEST_NAME
    path.write_text(json.dumps(json.loads(path.read_text()) | changes))


def _edit_network(folder: Path, name: str, **changes: object) -> None:
    path = folder / MANIFEST_NAME
    raw = json.loads(path.read_text())
    raw["networks"][name].update(changes)
    path.write_text(json.dumps(raw))


@pytest.mark.parametrize("case", list(BAD))
def test_exports_that_fail_their_check_are_one_clear_error(case: str, exported: Path, tmp_path: Path) -> None:
    folder = _copy(exported, tmp_path)
    spoil, message = BAD[case]
    spoil(folder)
    with pytest.raises(ExportError, match=message) as info:
        read_manifest(folder)
    assert "\n" not in str(info.value)


def test_a_file_whose_inputs_are_not_the_manifests_is_refused(exported: Path, tmp_path: Path) -> None:
    """The controller's file under the depth network's name (its hash updated): the session says what differs."""
    folder = _copy(exported, tmp_path)
    shutil.copy(folder / "darqn.onnx", folder / "depth_g.onnx")
    _edit_network(folder, "depth", sha256=sha256_file(folder / "depth_g.onnx"))
    with pytest.raises(ExportError, match=r"depth_g\.onnx: the file's inputs .* are not the manifest's"):
        ExportedDepth(read_manifest(folder))


def test_a_changed_file_after_the_check_is_not_loaded(exported: Path, tmp_path: Path) -> None:
    """The session loads the bytes it hashed: a file swapped after :func:`read_manifest` is caught there too."""
    folder = _copy(exported, tmp_path)
    manifest = read_manifest(folder)
    _flip_byte(folder / "darqn.onnx")
    with pytest.raises(ExportError, match="is not the manifest's"):
        ExportedPolicy(manifest, "darqn")
    with pytest.raises(ExportError, match=r"no 'dqn' network \(it has depth, darqn, drqn\)"):
        manifest.network("dqn")


def test_the_export_command_prints_one_json_line(checkpoints: dict[str, Path], tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    from uav_oa.cli import main

    out = tmp_path / "out"
    rc = main(["export", "onnx", str(out), "--policy", "drqn", "--checkpoint", f"drqn={checkpoints['drqn']}",
               "--depth-checkpoint", str(checkpoints["depth"]), "--json"])
    assert rc == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert sorted(result["networks"]) == ["depth", "drqn"] and read_manifest(out).networks["drqn"].file == "drqn.onnx"
    assert not [p for p in out.iterdir() if p.name.startswith(".")], "the staging folder is gone"
    rc = main(["export", "onnx", str(tmp_path / "bad"), "--policy", "darqn", "--checkpoint",
               f"darqn={checkpoints['drqn']}", "--depth-checkpoint", str(checkpoints["depth"])])
    err = capsys.readouterr().err
    assert rc == 2 and "holds a 'drqn' network, but a 'darqn' network was asked for" in err
    assert not (tmp_path / "bad" / MANIFEST_NAME).exists()


def test_export_without_pytorch_names_the_extra(tmp_path: Path) -> None:
    """Where torch cannot be imported (blocked here as a torch-free install lacks it), one line naming the extra."""
    code = ("import sys; sys.modules['torch'] = None\nfrom uav_oa.cli import main\n"
            f"sys.exit(main(['export', 'onnx', {str(tmp_path / 'x')!r}]))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("uav-oa: error:")]
    assert lines == ['uav-oa: error: uav-oa export onnx needs PyTorch, which is not installed: '
                     'pip install torch==2.13.0 "uav-oa[torch]"'], done.stderr
    assert "Traceback" not in done.stderr
