"""``uav-oa sitl`` as a user runs it: a real process, real MAVSDK, real video, clean exits."""

from __future__ import annotations

import asyncio
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import free_udp_port, free_udp_ports
from processes import alive

from gcs_plugin.video import FrameSource


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def _start(tmp_path: Path, api_port: int, rtp_port: int, jpeg_port: int,
           *extra: str) -> tuple[subprocess.Popen[str], list[str]]:
    """``uav-oa sitl`` sending to these ports (its own local port: any free one), up and announced."""
    sdp = tmp_path / "cam.sdp"
    cmd = [sys.executable, "-m", "uav_oa.cli", "sitl", "--world", "Env-1", "--api-port", str(api_port),
           "--api-local-port", "0", "--gcs-port", "0", "--rtp-port", str(rtp_port), "--sdp", str(sdp),
           "--jpeg-url", f"jpeg+udp://127.0.0.1:{jpeg_port}", *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    assert proc.stdout is not None
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.rstrip())
        if "Running for" in line or "Ctrl-C stops it" in line:
            return proc, lines
    proc.kill()
    raise AssertionError(f"sitl did not come up: {lines} {proc.stderr.read() if proc.stderr else ''}")


async def _mavsdk_sees_autopilot(api_port: int) -> tuple[bool, float]:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        await sdk.add_any_connection(f"udpin://0.0.0.0:{api_port}")
        system = await sdk.first_autopilot(timeout_s=10)
        telemetry = TelemetryAsync(system)
        async for battery in telemetry.subscribe_battery():
            return True, float(battery.voltage_v)
    return False, 0.0


def test_sitl_command_streams_video_flies_mavsdk_and_exits_cleanly(tmp_path: Path) -> None:
    api, rtp_port, jpeg_port = free_udp_ports(3, pair=True)  # RTP sends RTCP on rtp_port + 1
    proc, lines = _start(tmp_path, api, rtp_port, jpeg_port, "--duration", "60")
    try:
        text = "\n".join(lines)
        assert f"udpin://0.0.0.0:{api}" in text
        assert "cam.sdp" in text and f"jpeg+udp://127.0.0.1:{jpeg_port}" in text
        ffmpegs = _children(proc.pid)
        assert ffmpegs, "the RTP stream runs an ffmpeg child"
        seen, voltage = asyncio.run(_mavsdk_sees_autopilot(api))
        assert seen and 14.0 < voltage < 17.0
        with FrameSource(f"jpeg+udp://127.0.0.1:{jpeg_port}") as jpeg:
            frame = jpeg.wait_next(None, timeout_s=5.0)
            assert frame.image.shape == (240, 320, 3)
        with FrameSource(str(tmp_path / "cam.sdp"), open_timeout_s=10) as rtp:
            frame = rtp.wait_next(None, timeout_s=10.0)
            assert frame.image.shape == (240, 320, 3)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0
        time.sleep(0.5)
        assert not any(alive(p) for p in ffmpegs), "ffmpeg reaped on SIGTERM"
    finally:
        if proc.poll() is None:
            proc.kill()


def test_killed_sitl_leaves_no_ffmpeg(tmp_path: Path) -> None:
    proc, _lines = _start(tmp_path, *free_udp_ports(3, pair=True), "--duration", "60")
    try:
        ffmpegs = _children(proc.pid)
        assert ffmpegs
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(alive(p) for p in ffmpegs):
            time.sleep(0.1)
        assert not any(alive(p) for p in ffmpegs), "ffmpeg must die with its parent"
    finally:
        if proc.poll() is None:
            proc.kill()


def test_sitl_duration_and_bad_world(tmp_path: Path) -> None:
    api = free_udp_port()
    done = subprocess.run([sys.executable, "-m", "uav_oa.cli", "sitl", "--no-video", "--duration", "2",
                           "--api-port", str(api), "--api-local-port", "0", "--gcs-port", "0"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "stopped after" in done.stdout
    bad = subprocess.run([sys.executable, "-m", "uav_oa.cli", "sitl", "--world", "Nowhere", "--no-video",
                          "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "Nowhere" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("speedup", ["0", "nan"])
def test_sitl_bad_speedup(speedup: str) -> None:
    bad = subprocess.run([sys.executable, "-m", "uav_oa.cli", "sitl", "--speedup", speedup, "--no-video",
                          "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "speedup" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("capacity", ["0", "-5", "nan", "inf"])
def test_sitl_bad_battery_capacity_is_a_one_line_error(capacity: str) -> None:
    bad = subprocess.run([sys.executable, "-m", "uav_oa.cli", "sitl", "--battery-capacity-ah", capacity,
                          "--no-video", "--duration", "1"], capture_output=True, text=True, timeout=60)
    lines = bad.stderr.strip().splitlines()
    assert bad.returncode == 2 and len(lines) == 1, bad.stderr
    assert lines[0].startswith("uav-oa: error: --battery-capacity-ah") and capacity in lines[0]
