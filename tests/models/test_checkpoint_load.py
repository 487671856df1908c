"""A file that is not a uav-oa checkpoint (random bytes, a pickle that would run code, a torch file of
something else) is refused in one line naming it, runs no code, and keeps PyTorch's error for --verbose."""

from __future__ import annotations

import builtins
import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch

from models.control.errors import CheckpointError
from models.control.trainer import load_policy
from models.depth.errors import DepthCheckpointError
from models.depth.estimator import DepthEstimator

ROOT = Path(__file__).resolve().parents[2]
CLI = (sys.executable, "-m", "uav_oa.cli")
NOT_LOADED = "it was not loaded"
CODE = f"{builtins.open.__module__}.{builtins.open.__qualname__}"
"""How a pickle names the payload's callable (``io.open``)."""


class _Payload:
    """Pickles to ``open(marker, "w")``: loading it with plain pickle creates the marker file."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (builtins.open, (str(self.marker), "w"))


class Files:
    """The bad files of one test, and the marker their code would create."""

    def __init__(self, root: Path) -> None:
        self.marker = root / "code-ran"
        self.random = root / "random.pt"
        self.random.write_bytes(os.urandom(4096))
        self.pickle = root / "pickle.pt"  # a bare pickle, protocol 2: what torch's legacy format starts with
        self.pickle.write_bytes(pickle.dumps({"format": "uav-oa/policy", "x": _Payload(self.marker)}, protocol=2))
        self.torch_code = root / "torch-code.pt"  # torch's own zip format, the pickle inside runs code
        torch.save({"format": "uav-oa/policy", "x": _Payload(self.marker)}, self.torch_code)
        self.tensor = root / "tensor.pt"
        torch.save(torch.zeros(3), self.tensor)
        self.other = root / "other.pt"
        torch.save({"weights": torch.zeros(2)}, self.other)


@pytest.fixture()
def files(tmp_path: Path) -> Files:
    return Files(tmp_path)


def test_both_loaders_refuse_in_one_line_and_run_no_code(files: Files, tmp_path: Path) -> None:
    ran = tmp_path / "ran-here"  # the check means something: loaded by plain pickle, the payload runs
    pickle.loads(pickle.dumps(_Payload(ran), protocol=2)).close()
    assert ran.exists()
    for path in (files.random, files.pickle, files.torch_code, files.tensor, files.other):
        with pytest.raises(DepthCheckpointError) as depth:
            DepthEstimator.load(path)
        with pytest.raises(CheckpointError) as control:
            load_policy(path)
        for err, kind in ((depth, "depth"), (control, "control")):
            message = str(err.value)
            assert "\n" not in message and message.startswith(f"{path}: not a uav-oa {kind} checkpoint (")
            assert message.endswith(NOT_LOADED) and "weights_only" not in message
    assert not files.marker.exists()


def test_each_kind_of_bad_file_is_named_and_the_cause_kept(files: Files, tmp_path: Path) -> None:
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(files.other.read_bytes()[:200])
    reasons = {
        files.random: "not a PyTorch file",
        files.pickle: f"a pickle that would run code: {CODE}",
        files.torch_code: f"a PyTorch file that would run code: {CODE}",
        empty: "an empty file",
        truncated: "a damaged or truncated PyTorch file",
        files.tensor: "a Tensor",
        files.other: "a dict without a format tag, keys: weights",
    }
    for path, reason in reasons.items():
        with pytest.raises(CheckpointError) as err:
            load_policy(path)
        assert str(err.value) == f"{path}: not a uav-oa control checkpoint ({reason}); {NOT_LOADED}"
        if path not in (files.tensor, files.other):
            assert err.value.__cause__ is not None  # PyTorch's error, for --verbose
    assert not files.marker.exists()
    from models.checkpoint_io import load_file

    assert load_file(files.tensor, CheckpointError).shape == (3,)  # without formats any safe file loads


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONUNBUFFERED": "1"})


def assert_refused(proc: subprocess.CompletedProcess[str], path: Path, reason: str, verbose: bool = False) -> None:
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, proc.stderr
    assert lines and lines[0].startswith("uav-oa: error: ") and f"{path}: not a uav-oa " in lines[0], proc.stderr
    assert lines[0].endswith(f"({reason}); {NOT_LOADED}"), proc.stderr
    if verbose:  # the cause: PyTorch's refusal (or, for a file torch read, where it was refused)
        assert len(lines) > 5 and "Traceback" in proc.stderr, proc.stderr
    else:
        assert len(lines) == 1, proc.stderr


def test_depth_predict_refuses_a_bad_checkpoint(files: Files, tmp_path: Path) -> None:
    image = tmp_path / "image.png"
    import cv2
    import numpy as np

    cv2.imwrite(str(image), np.zeros((48, 64, 3), np.uint8))
    out = tmp_path / "out"
    predict = ("depth", "predict", str(image), "--out", str(out), "--checkpoint")
    assert_refused(run_cli(*predict, str(files.random)), files.random, "not a PyTorch file")
    proc = run_cli(*predict, str(files.torch_code), "--verbose")
    assert_refused(proc, files.torch_code, f"a PyTorch file that would run code: {CODE}", verbose=True)
    assert "Weights only load failed" in proc.stderr  # PyTorch's own message, only with --verbose
    assert_refused(run_cli(*predict, str(files.tensor)), files.tensor, "a Tensor")
    assert not files.marker.exists() and not out.exists()


def test_fly_and_eval_refuse_a_bad_controller_checkpoint(files: Files, tmp_path: Path) -> None:
    fly = ("fly", "--policy", "darqn", "--no-bag", "--quiet", "--duration", "1", "--checkpoint")
    proc = run_cli(*fly, str(files.pickle))
    assert_refused(proc, files.pickle, f"a pickle that would run code: {CODE}")
    assert proc.stderr.count(str(files.pickle)) == 1  # named once, not once per layer
    proc = run_cli("--verbose", *fly, str(files.other))
    assert_refused(proc, files.other, "a dict without a format tag, keys: weights", verbose=True)
    proc = run_cli("eval", "--policy", "darqn", "--checkpoint", f"darqn={files.random}", "--world", "Env-1",
                   "--episodes", "1", "--no-energy", "--no-progress", "--out", str(tmp_path / "eval"))
    assert_refused(proc, files.random, "not a PyTorch file")
    assert not files.marker.exists()
