"""``uav-oa fly`` and ``uav-oa demo`` fly the shipped exports with ONNX Runtime alone: the networks they build load
no torch, ``--models DIR`` takes another folder, and the options that need PyTorch say so in one line (naming the
``torch`` extra) before anything connects when it is not installed.

Each check runs in a fresh interpreter, so what ``sys.modules`` holds is what the code path imported. "Not
installed" is made by blocking the import (``sys.modules['torch'] = None``, what Python does for a package that
is absent); tests/e2e/test_torch_free_install.py flies a real install without it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs_plugin.controllers import ExportedController, make_controller
from gcs_plugin.errors import PluginError
from gcs_plugin.fly import FlyConfig, make_depth_fn
from models.shipped import EXPORTS_DIR

ROOT = Path(__file__).resolve().parents[2]

FLY_SETUP = """
import json, sys
import numpy as np
from uav_oa.cli_parser import build_parser
import uav_oa.demo  # the demo's whole import path too
from gcs_plugin.controllers import make_controller
from gcs_plugin.fly import FlyConfig, make_depth_fn
from flight.observation import History, depth_to_observation
depth = make_depth_fn(FlyConfig())
controller = make_controller("darqn")
history = History(10)
frame = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
history.push(depth_to_observation(depth(frame)))
decision = controller.decide(history.frames, history.mask)
print(json.dumps({"action": int(decision.action), "torch": sorted(m for m in sys.modules if m.split(".")[0] == "torch"),
                  "controller": type(controller).__name__}))
"""


def _run(code: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, capture_output=True, text=True, timeout=180)


def test_flying_from_the_shipped_exports_imports_no_torch() -> None:
    done = _run(FLY_SETUP)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["torch"] == [] and result["controller"] == "ExportedController", result
    assert result["action"] in (0, 1, 2)


def test_models_dir_flies_another_folder_and_a_spoiled_one_is_refused(tmp_path: Path) -> None:
    models = tmp_path / "models"
    shutil.copytree(EXPORTS_DIR, models, ignore=shutil.ignore_patterns("*.pt", "*.md"))
    controller = make_controller("drqn", models=models)
    assert isinstance(controller, ExportedController) and controller.path == models / "drqn.onnx"
    depth = make_depth_fn(FlyConfig(models=models))
    assert depth is not None
    assert depth(np.zeros((240, 320, 3), np.uint8)).shape == (240, 320)
    (models / "drqn.onnx").write_bytes(b"not a network")
    with pytest.raises(PluginError, match=r"--models .*drqn\.onnx: its sha256 .* is not the manifest's"):
        make_controller("darqn", models=models)  # any file that fails fails the folder, whichever policy flies
    with pytest.raises(ValueError, match=r"--backend torch flies \.pt checkpoints"):
        make_controller("darqn", models=models, backend="torch")


NEEDS_TORCH = {
    "--backend torch": (("fly", "--backend", "torch"), "--backend torch"),
    "--int8": (("fly", "--int8"), "--int8"),
    "--checkpoint": (("fly", "--checkpoint", "models/weights/darqn.pt"), "--checkpoint models/weights/darqn.pt"),
    "--depth-checkpoint": (("fly", "--depth-checkpoint", "models/weights/depth_g.pt"),
                           "--depth-checkpoint models/weights/depth_g.pt"),
    "demo --backend torch": (("demo", "--backend", "torch"), "--backend torch"),
}
BLOCKED = ("import sys; sys.modules['torch'] = None\nfrom uav_oa.cli import main\n"
           "sys.exit(main(sys.argv[1:]))")


@pytest.mark.parametrize("case", list(NEEDS_TORCH))
def test_options_that_need_pytorch_name_the_extra_when_it_is_missing(case: str, tmp_path: Path) -> None:
    args, option = NEEDS_TORCH[case]
    extra = ("--url", "udpin://127.0.0.1:9", "--no-bag") if args[0] == "fly" else ("--out", str(tmp_path / "o"))
    done = _run(BLOCKED, *args, *extra)
    assert done.returncode == 2, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("uav-oa: error:")]
    assert lines == [f'uav-oa: error: {option} needs PyTorch, which is not installed: '
                     'pip install torch==2.13.0 "uav-oa[torch]"'], done.stderr
    assert "Traceback" not in done.stderr and "connect" not in done.stderr and "video" not in done.stderr
    assert not (tmp_path / "o").exists()
