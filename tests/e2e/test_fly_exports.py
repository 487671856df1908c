"""``uav-oa fly --models DIR`` against ``uav-oa sitl``: a flight from a folder of exports, and exports that fail their
check (a file that is not the exported one, a manifest of another version, a missing file) stop the plugin with one
error line before take-off; the vehicle, asked from the outside (its echoed events), was never armed.

Real processes over loopback on free ports, as tests/e2e/test_fly_cli.py runs them.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from cli_harness import FLY_UP_S, Cli, fly, index_of, refused_with_one_error, sitl, sitl_events, summary_of
from conftest import free_udp_ports

from models.exported.manifest import MANIFEST_NAME
from models.shipped import EXPORTS_DIR


@pytest.fixture(scope="module")
def camera_sitl() -> Iterator[tuple[Cli, int, int]]:
    """One SITL with the plugin's 320x240 JPEG/UDP camera at 15 fps; (it, API port, JPEG port)."""
    api, jpeg = free_udp_ports(2)
    with sitl(api, "--rtp-port", "0", "--jpeg-url", f"jpeg+udp://127.0.0.1:{jpeg}", "--fps", "15",
              first_frame=f"jpeg+udp://127.0.0.1:{jpeg}", world="Env-5") as vehicle:
        yield vehicle, api, jpeg


def _exports(tmp_path: Path) -> Path:
    folder = tmp_path / "models"
    shutil.copytree(EXPORTS_DIR, folder, ignore=shutil.ignore_patterns("*.pt", "*.md"))
    return folder


def _flip_byte(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0x01
    path.write_bytes(bytes(data))


def _version(folder: Path, version: int) -> None:
    path = folder / MANIFEST_NAME
    path.write_text(json.dumps(json.loads(path.read_text()) | {"version": version}))


SPOILED: dict[str, tuple[Callable[[Path], None], str]] = {
    "a depth file that is not the exported one": (lambda d: _flip_byte(d / "depth_g.onnx"),
                                                  r"depth_g\.onnx: its sha256 [0-9a-f]+\.\.\. is not the manifest's"),
    "a manifest of another version": (lambda d: _version(d, 2),
                                      r"export format version 2, this uav-oa reads version 1"),
    "a missing controller file": (lambda d: (d / "darqn.onnx").unlink(), r"darqn\.onnx: missing"),
}


@pytest.mark.parametrize("case", list(SPOILED))
def test_spoiled_exports_stop_the_plugin_before_take_off(case: str, camera_sitl: tuple[Cli, int, int],
                                                         tmp_path: Path) -> None:
    vehicle, api, jpeg = camera_sitl
    folder = _exports(tmp_path)
    spoil, message = SPOILED[case]
    spoil(folder)
    events_before = len(sitl_events(vehicle))
    line, err = refused_with_one_error(("fly", "--url", f"udpin://0.0.0.0:{api}", "--video",
                                        f"jpeg+udp://127.0.0.1:{jpeg}", "--models", str(folder), "--duration", "5",
                                        "--no-bag"), message)
    assert f"--models {folder}" in line
    assert "armed; taking off" not in err and "arming" not in err
    assert "video: waiting" not in err and "connecting" not in err.lower(), "the check runs before the video and link"
    time.sleep(1.0)  # anything the plugin had sent would be echoed by now
    assert index_of(sitl_events(vehicle)[events_before:], "Armed") == -1, sitl_events(vehicle)
    assert vehicle.proc.poll() is None


def test_a_flight_from_a_models_folder(camera_sitl: tuple[Cli, int, int], tmp_path: Path) -> None:
    """A good copy of the exports flies: predicted depth and the DARQN from ``--models``, then lands."""
    vehicle, api, jpeg = camera_sitl
    folder = _exports(tmp_path)
    pilot = fly(api, "--video", f"jpeg+udp://127.0.0.1:{jpeg}", "--models", str(folder), "--policy", "drqn",
                "--duration", "4")
    try:
        pilot.wait_for(r"fly: offboard; avoiding with drqn", FLY_UP_S, stream="err")
        rc = pilot.finish(timeout_s=90.0)
    finally:
        pilot.kill()
    assert rc == 0, pilot.describe()
    summary = summary_of(pilot)
    assert summary["landed"] is True and summary["steps"] >= 5, summary
    assert index_of(sitl_events(vehicle), "Armed by external command") >= 0
