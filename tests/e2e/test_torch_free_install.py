"""The companion-computer install: a fresh virtual environment, ``pip install <the project>`` without PyTorch, and
``uav-oa demo`` flies the SITL from the shipped exported networks with ONNX Runtime alone.

``import torch`` fails there (asserted), so no code path of the flight can have needed it; on top of that the demo
runs through a three-line ``python -c`` wrapper around the console script's own function (``uav_oa.cli:main``)
that writes ``sys.modules`` at exit, and torch is not among them. The console script itself refuses ``--int8``
in one line naming the ``torch`` extra.

Install time: the dependencies come from the package index (numba with llvmlite, OpenCV, SciPy under
scikit-image, ONNX Runtime, MAVSDK, ...: about 450 MB installed, no torch): 1-4 minutes on this project's machines
with pip's cache warm, up to ~10 minutes cold; the demo flight adds about a minute. The timeouts allow for that.
The venv's site-packages size and its import time are printed for the record, never asserted.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import free_udp_ports

ROOT = Path(__file__).resolve().parents[2]
INSTALL_TIMEOUT_S = 1500
"""A cold pip cache on a slow link; a warm one takes 1-4 minutes."""
DEMO_TIMEOUT_S = 420
pytestmark = pytest.mark.alone  # its demo lands and disarms within the plugin's deadlines (conftest.cpu_share)
SKIP_IN_COPY = ("*.egg-info", "build", "dist", "runs", "results", "__pycache__", ".mypy_cache", ".ruff_cache",
                ".pytest_cache", "uav-oa-*", ".git")
"""What a clone does not hold (build outputs, runs, caches): the install is made from the sources alone."""
MODULES_AT_EXIT = """
import atexit, json, os, sys
atexit.register(lambda: open(os.environ["UAV_OA_MODULES_OUT"], "w").write(json.dumps(sorted(sys.modules))))
from uav_oa.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _site_packages(venv: Path) -> Path:
    found = sorted(venv.glob("lib/python3*/site-packages"))
    assert found, f"no site-packages under {venv}"
    return found[0]


def _du_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


@pytest.fixture(scope="module")
def torch_free_venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the project installed from a copy of its sources, no torch."""
    root = tmp_path_factory.mktemp("torch-free")
    src, venv = root / "src", root / "venv"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*SKIP_IN_COPY))
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)
    t0 = time.monotonic()
    done = subprocess.run([str(venv / "bin" / "pip"), "install", "--quiet", str(src)], capture_output=True, text=True,
                          timeout=INSTALL_TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-4000:]
    print(f"\ntorch-free install: {time.monotonic() - t0:.0f} s, site-packages {_du_mb(_site_packages(venv)):.0f} MB")
    return venv


def test_the_install_has_no_torch_and_names_the_extra(torch_free_venv: Path, tmp_path: Path) -> None:
    python = torch_free_venv / "bin" / "python"
    probe = subprocess.run([str(python), "-c", "import torch"], capture_output=True, text=True, cwd=tmp_path)
    assert probe.returncode != 0 and "No module named 'torch'" in probe.stderr, probe
    cli = subprocess.run([str(torch_free_venv / "bin" / "uav-oa"), "fly", "--int8", "--no-bag",
                          "--url", "udpin://127.0.0.1:9"], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert cli.returncode == 2, cli.stderr
    assert cli.stderr.strip().splitlines()[-1] == (
        'uav-oa: error: --int8 needs PyTorch, which is not installed: pip install torch==2.13.0 "uav-oa[torch]"')
    where = subprocess.run([str(python), "-c", "import gcs_plugin; print(gcs_plugin.__file__)"], capture_output=True,
                           text=True, check=True, cwd=tmp_path).stdout.strip()
    assert Path(where).is_relative_to(_site_packages(torch_free_venv)), where  # the install, not this tree
    t0 = time.monotonic()
    subprocess.run([str(python), "-c", "import gcs_plugin.fly, uav_oa.demo"], check=True, cwd=tmp_path)
    print(f"\nimport gcs_plugin.fly, uav_oa.demo (torch-free venv): {time.monotonic() - t0:.2f} s with the "
          "interpreter")


def test_the_demo_flies_from_the_shipped_exports_without_torch(torch_free_venv: Path, tmp_path: Path) -> None:
    python = torch_free_venv / "bin" / "python"
    modules = tmp_path / "modules.json"
    api, video = free_udp_ports(2)
    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env |= {"PATH": f"{torch_free_venv / 'bin'}:{env.get('PATH', '/usr/bin:/bin')}",
            "VIRTUAL_ENV": str(torch_free_venv), "UAV_OA_MODULES_OUT": str(modules), "PYTHONUNBUFFERED": "1"}
    done = subprocess.run(
        [str(python), "-c", MODULES_AT_EXIT, "demo", "--json", "--duration", "8", "--out", str(out),
         "--api-port", str(api), "--video-port", str(video), "--quiet"],
        capture_output=True, text=True, cwd=tmp_path, env=env, timeout=DEMO_TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-4000:]
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["policy"] == "darqn" and summary["world"] == "Env-5" and summary["landed"] is True, summary
    assert summary["steps"] >= 10, summary
    loaded = json.loads(modules.read_text())
    assert not [m for m in loaded if m == "torch" or m.startswith("torch.")], "torch was imported"
    assert "onnxruntime" in loaded and "gcs_plugin.network_files" in loaded  # it flew the exports
    installed = _site_packages(torch_free_venv)
    assert "gcs_plugin" in {m.split(".")[0] for m in loaded}
    assert (installed / "models" / "weights" / "manifest.json").is_file(), "the exports are package data"
