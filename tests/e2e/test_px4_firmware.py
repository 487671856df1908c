"""Against the stock PX4 v1.15.3 firmware (SIH physics, ``../shared/px4-sitl``) with its default parameters.

One PX4 for the module, booted in a private network namespace (``unshare -n``: PX4 must reach no other
host) together with everything that talks to it: the scenarios of :mod:`px4_scenarios` run there, each with
real MAVSDK and ``uav-oa cosim`` as the camera, and report here. Where the firmware or ``unshare`` is
missing the module is skipped with the reason; under ``CI=true`` that is a failure.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parents[1]  # the tests folder, with px4_scenarios.py
sys.path.insert(0, str(HERE))
from px4_scenarios import PX4_ENV, TEST_SCENARIOS, find_px4  # noqa: E402

PX4_DIR = find_px4()
pytestmark = pytest.mark.own_network  # beside the other flights; see tests/conftest.py


def _unavailable() -> str | None:
    if not (PX4_DIR / "bin" / "px4").is_file():
        return f"no PX4 SITL build at {PX4_DIR} (set {PX4_ENV} to its folder)"
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip is missing: PX4 must run in a private network namespace"
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"unshare -n is not permitted here ({probe.stderr.strip()}); as a user try unshare -rn"
    return None


@pytest.fixture(scope="module")
def px4_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    reason = _unavailable()
    if reason is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"the real-firmware tests must run in CI: {reason}")
        pytest.skip(reason)
    out = tmp_path_factory.mktemp("px4") / "runs.json"
    proc = subprocess.run(["unshare", "-n", sys.executable, str(HERE / "px4_scenarios.py"), str(out), *TEST_SCENARIOS],
                          capture_output=True, text=True, timeout=900)
    assert out.is_file(), f"the scenarios wrote nothing (exit {proc.returncode}): {proc.stderr[-3000:]}"
    results = json.loads(out.read_text())
    runs = {r["name"]: r for r in results["runs"]}
    walls = ", ".join(f"{k} {v.get('wall_s')} s" for k, v in runs.items())
    print(f"\nPX4 scenarios: {results.get('wall_s')} s ({walls}); reboots {results.get('px4_reboots', 0)}")
    for r in results.get("retried", []):
        print(f"PX4 rebooted before {r['name']} ran again: {r['why']} ({r['error']})")
    return runs


def _ok(run: dict[str, Any]) -> dict[str, Any]:
    assert "error" not in run, run.get("traceback") or run
    summary = run["summary"]
    assert isinstance(summary, dict)
    return summary


def test_straight_reaches_offboard_flies_then_the_pilot_wins(px4_runs: dict[str, dict[str, Any]]) -> None:
    """PX4's default parameters (the check warns: COM_RCL_EXCEPT, NAV_DLL_ACT ...): offboard is reached and
    flown; then a ground station switches to Position and Hold and lands it. From the first switch PX4 takes,
    the plugin sends nothing (checked on the wire), records until the disarm and ends "pilot took over"."""
    run = px4_runs["straight_then_pilot"]
    s = _ok(run)
    assert any("COM_RCL_EXCEPT" in w for w in s["warnings"])
    assert not any("left offboard" in t for t in s["transitions"]), s["transitions"]
    # SIH's estimated height drifts in flight (0.9 m in 5 s): the hold must follow its rangefinder (the truth)
    assert s["height_sources"].get("rangefinder", 0) >= 0.9 * s["steps"], s["height_sources"]
    low, median, high = run["leg_rangefinder_m"]  # the hold's target is 1.2 m; SIH's climb overshoots
    assert low >= 0.6 and 0.9 <= median <= 1.5 and high <= 1.9, run["leg_rangefinder_m"]
    leg = run["leg_px4_clock"]  # on PX4's own clock: a starved SIH simulates slower than real time
    assert leg["px4_s"] > 3.0 and leg["speed_px4_m_s"] >= 0.6, leg  # SIH's velocity loop is slow to reach speed
    assert s["end_reason"] == "pilot took over" and s["landed"], s
    assert run["taken_after_first_switch_s"] is not None, run["modes_at_switch"]
    assert run["n_after"] == 0, f"the plugin kept commanding: {run['commands_after_takeover']}"
    assert run["cosim"]["aligned"] and run["cosim"]["pose_rate_hz"] >= 30.0, run["cosim"]
    assert run["cosim"]["rangefinder_poses"] > 100, run["cosim"]  # the camera at SIH's true height


def test_the_darqn_flies_the_cosimulated_camera_then_video_loss_hovers_and_lands(
        px4_runs: dict[str, dict[str, Any]]) -> None:
    run = px4_runs["darqn_then_video_loss"]
    s = _ok(run)
    assert run["steps_at_cut"] is not None and run["steps_at_cut"] >= 25, run
    assert "hover lasted" in s["end_reason"] and s["landed"], s
    assert any("->hover: stale camera frame" in t for t in s["transitions"]), s["transitions"]


def test_sigint_lands_and_exits_0(px4_runs: dict[str, dict[str, Any]]) -> None:
    run = px4_runs["sigint"]
    assert "error" not in run, run
    assert run["sigint_sent"], run["stderr_tail"]
    assert run["returncode"] == 0, run["stderr_tail"]
    assert run["summary"]["end_reason"] == "operator stop" and run["summary"]["landed"], run["summary"]
