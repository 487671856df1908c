"""``uav-oa sitl`` and ``uav-oa fly`` as a user runs them: two real processes, real MAVSDK, real video.

Each test starts the SITL and the plugin as ``python -m uav_oa.cli ...`` subprocesses over loopback
(ports of their own, free ones picked per test), then does to them what a user or the world does: Ctrl-C
mid-flight, the vehicle vanishing, the camera over RTP/H.264 (SDP) and over MPEG-TS, bad input. What
happened is read from the outside only: the SITL's console (it echoes every vehicle event, as PX4's
does), the plugin's stderr and ``--json`` summary, and the flight's bag read back with rosbags'
AnyReader. Flights are kept to a few seconds; the timing bounds leave room for a busy 2-core machine.
"""

from __future__ import annotations

import math
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from cli_harness import (
    FLY_UP_S,
    Cli,
    bag_topics,
    events_of,
    fly,
    fly_true_depth,
    index_of,
    is_zero,
    read_bag,
    refused_with_one_error,
    sitl,
    sitl_events,
    summary_of,
    true_depth_video,
)
from conftest import free_udp_port, free_udp_ports

from gcs_plugin import topics


# ---- 1. Ctrl-C mid-flight ------------------------------------------------------------------------
def test_sigint_mid_flight_holds_lands_disarms_and_leaves_a_readable_bag(tmp_path: Path) -> None:
    """SIGINT to ``uav-oa fly`` while it avoids: zero velocity at once, land, disarm, exit 0, a full bag.

    True depth (no camera image): the bag has no camera topic at all.
    """
    api, video = free_udp_ports(2)
    bag = tmp_path / "flight"
    with sitl(api, *true_depth_video(video), first_frame=f"depth+udp://127.0.0.1:{video}") as vehicle:
        pilot = fly_true_depth(api, video, 60.0, bag)
        try:
            pilot.wait_for(r"fly: offboard; avoiding", FLY_UP_S, stream="err")
            time.sleep(2.0)  # ~2 m of straight flight
            t_sigint = time.monotonic()
            pilot.proc.send_signal(signal.SIGINT)
            rc = pilot.finish(timeout_s=45.0)
            exited_after = time.monotonic() - t_sigint
            events = sitl_events(vehicle)
        finally:
            pilot.kill()
    assert rc == 0, pilot.describe()
    assert exited_after < 40.0, exited_after
    err = pilot.stderr
    assert "signal 2: stopping the flight (land)" in err and "landed and disarmed" in err, pilot.describe()
    assert "Traceback" not in err
    summary = summary_of(pilot)
    assert summary["end_reason"] == "operator stop", summary
    assert summary["landed"] is True, summary
    assert summary["steps"] > 0 and summary["collisions"] == 0 and summary["bag"] == str(bag)
    assert any(t.endswith("->land: operator stop") for t in summary["transitions"]), summary["transitions"]
    # the vehicle's own account: armed, offboard, then a landing on the ground and a disarm
    armed, offboard = index_of(events, "Armed by external command"), index_of(events, "Offboard mode")
    land = index_of(events, "Land mode", offboard)
    touchdown = index_of(events, "Landing detected", land)
    disarmed = index_of(events, "disarm", touchdown)
    assert 0 <= armed < offboard < land < touchdown < disarmed, events
    assert index_of(events[land:touchdown], "Hold mode") == -1, f"the descent was interrupted: {events[land:]}"
    assert index_of(events, "Collision") == -1, events

    # the bag: readable after the exit, the flight in it
    assert not list(bag.glob(".open_*")), "every segment closed"
    names = bag_topics(bag)
    assert topics.CAMERA.name not in names, f"true-depth flight recorded a camera topic: {sorted(names)}"
    msgs = read_bag(bag)
    for topic in (topics.DEPTH, topics.CMD_VEL, topics.ODOMETRY, topics.ACTION, topics.BATTERY, topics.EVENTS):
        assert msgs.get(topic.name), (topic.name, sorted(msgs))
    assert len(msgs[topics.ACTION.name]) >= summary["steps"] - 1
    bag_events = events_of(msgs)
    (t_stop, _, _), = [e for e in bag_events if e[1] == "failsafe" and e[2].endswith("land: operator stop")]
    assert bag_events[-1][1] == "stop" and bag_events[-1][2] == "operator stop", bag_events[-3:]
    # holds: a zero velocity at the stop, then nothing else. (A controller command handed to the gate just
    # before the stop can carry a stamp a few ms after it: its stamp is taken once the gate returns.)
    commands = msgs[topics.CMD_VEL.name]
    assert len([ts for ts, m in commands if ts < t_stop and not is_zero(m)]) >= 5, "the controller flew"
    zeros = [ts for ts, m in commands if ts >= t_stop and is_zero(m)]
    assert zeros and (zeros[0] - t_stop) / 1e9 < 0.5, "no zero velocity at the stop"
    late = [((ts - t_stop) / 1e9, m.twist) for ts, m in commands if ts > t_stop + 100_000_000 and not is_zero(m)]
    assert not late, f"commands sent after the stop: {late}"
    assert is_zero(commands[-1][1])
    # lands: the recorded rangefinder follows the vehicle from the avoidance altitude down to the floor (the
    # odometry is PX4's estimate, which drifts in flight and keeps its error after landing, as SIH's does)
    alt = [(ts, float(m.range)) for ts, m in msgs.get(topics.RANGEFINDER.name, [])]
    flying = [z for ts, z in alt if ts < t_stop]
    landed = [z for ts, z in alt if ts > t_stop]
    assert flying and max(flying) > 1.0, max(flying, default=None)
    assert landed and landed[-1] < 0.3, landed[-5:]
    speeds = [math.hypot(m.twist.twist.linear.x, m.twist.twist.linear.y) for ts, m in msgs[topics.ODOMETRY.name]
              if ts > t_stop + 3e9]
    assert speeds and max(speeds) < 0.3, "still moving 3 s after the stop"


# ---- 2. the vehicle vanishes ---------------------------------------------------------------------
def test_vehicle_killed_mid_flight_is_reported_and_fly_exits_in_bounded_time(tmp_path: Path) -> None:
    """SIGKILL the SITL while ``uav-oa fly`` avoids: a clear "no telemetry / vehicle lost", an exit, a bag."""
    api, video = free_udp_ports(2)
    bag = tmp_path / "flight"
    with sitl(api, *true_depth_video(video), first_frame=f"depth+udp://127.0.0.1:{video}") as vehicle:
        pilot = fly_true_depth(api, video, 60.0, bag)
        try:
            pilot.wait_for(r"fly: offboard; avoiding", FLY_UP_S, stream="err")
            time.sleep(1.5)
            vehicle.kill()
            t_kill = time.monotonic()
            rc = pilot.finish(timeout_s=60.0)
            exited_after = time.monotonic() - t_kill
        finally:
            pilot.kill()
    err = pilot.stderr
    assert "Traceback" not in err, pilot.describe()
    # the supervisor names the loss (3 s of silence) and the landing wait gives up at once, not after 60 s
    assert re.search(r"no telemetry for \d+\.\d s", err), pilot.describe()
    assert "vehicle lost: no telemetry" in err, pilot.describe()
    assert exited_after < 30.0, f"exit {exited_after:.1f} s after the vehicle vanished:\n{pilot.describe()}"
    assert rc == 3, pilot.describe()  # the landing was never confirmed: not a success
    assert "the landing was never confirmed" in err, pilot.describe()
    summary = summary_of(pilot)
    assert summary["landed"] is False, summary
    assert summary["end_reason"].startswith("vehicle: no telemetry for"), summary
    assert summary["steps"] > 0
    assert not list(bag.glob(".open_*"))
    msgs = read_bag(bag)
    assert msgs.get(topics.ACTION.name) and msgs.get(topics.ODOMETRY.name), sorted(msgs)
    kinds = [(kind, text) for _, kind, text in events_of(msgs)]
    assert any(kind == "failsafe" and "no telemetry" in text for kind, text in kinds), kinds
    assert kinds[-1] == ("stop", summary["end_reason"]), kinds[-3:]


# ---- 3. the camera path: predicted depth on RTP/H.264 and on MPEG-TS -----------------------------
def camera_video(rtp_port: int, sdp: Path) -> tuple[str, ...]:
    """SITL options: the PX4-style RTP/H.264 stream only (320x240, 15 fps)."""
    return ("--rtp-port", str(rtp_port), "--sdp", str(sdp), "--jpeg-url", "", "--fps", "15")


def check_camera_flight(pilot: Cli, vehicle: Cli, bag: Path, duration_s: float) -> None:
    rc = pilot.finish(timeout_s=90.0)
    assert rc == 0, pilot.describe()
    summary = summary_of(pilot)
    assert summary["end_reason"] == "duration", summary
    assert summary["steps"] >= 0.5 * duration_s / 0.2, summary  # decisions every 0.2 s, on a busy machine
    assert "landed and disarmed" in pilot.stderr, pilot.describe()
    events = sitl_events(vehicle)
    offboard = index_of(events, "Offboard mode")
    assert 0 <= index_of(events, "Takeoff detected") < offboard < index_of(events, "Landing detected", offboard), events
    # predicted depth: the camera frames are in the bag, with the depth the network made of them
    msgs = read_bag(bag)
    frames = msgs.get(topics.CAMERA.name, [])
    assert len(frames) >= 2 * duration_s, f"{len(frames)} camera frames"  # ~15 fps sent
    cam = frames[len(frames) // 2][1]
    assert cam.format == "jpeg" and bytes(cam.data[:2]) == b"\xff\xd8"
    (_, depth), *_ = msgs[topics.DEPTH.name]
    d = np.frombuffer(depth.data.tobytes(), "<f4").reshape(depth.height, depth.width)
    assert (depth.width, depth.height) == (320, 240) and np.all(np.isfinite(d)) and 0.3 <= d.min() < d.max() <= 10.0
    assert len(msgs[topics.ACTION.name]) == summary["steps"]


def test_predicted_depth_flight_on_the_rtp_h264_stream(tmp_path: Path) -> None:
    """``--video cam.sdp`` (PX4's RTP/H.264 on UDP) with the shipped depth network and DARQN in int8
    (``--int8``): take off, decide, land."""
    api, rtp = free_udp_ports(2, pair=True)  # RTP sends RTCP on rtp + 1
    sdp, bag = tmp_path / "cam.sdp", tmp_path / "flight"
    with sitl(api, *camera_video(rtp, sdp), first_frame=sdp) as vehicle:
        assert sdp.is_file()
        # no OPENCV_FFMPEG_CAPTURE_OPTIONS from outside: the plugin sets protocol_whitelist;file,rtp,udp itself
        pilot = Cli("fly", "--url", f"udpin://0.0.0.0:{api}", "--video", str(sdp), "--policy", "darqn", "--int8",
                    "--duration", "4", "--bag", str(bag), "--json", env={"OPENCV_FFMPEG_LOGLEVEL": "8"},
                    unset=("OPENCV_FFMPEG_CAPTURE_OPTIONS",))
        try:
            check_camera_flight(pilot, vehicle, bag, 4.0)
        finally:
            pilot.kill()


def test_predicted_depth_flight_on_an_mpegts_udp_stream(tmp_path: Path) -> None:
    """``--video udp://...`` MPEG-TS: the SITL's H.264 re-muxed by ffmpeg (as a companion computer or an
    IP camera would send it), the shipped depth network on it: take off, decide, land."""
    api, rtp, ts_port = free_udp_ports(3, pair=True)
    sdp, bag = tmp_path / "cam.sdp", tmp_path / "flight"
    with sitl(api, *camera_video(rtp, sdp), first_frame=sdp) as vehicle:
        remux = subprocess.Popen(
            ["ffmpeg", "-hide_banner", "-loglevel", "error", "-protocol_whitelist", "file,rtp,udp", "-i", str(sdp),
             "-c", "copy", "-f", "mpegts", f"udp://127.0.0.1:{ts_port}?pkt_size=1316"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            pilot = fly(api, "--video", f"udp://127.0.0.1:{ts_port}", "--policy", "random", "--seed", "3",
                        "--duration", "4", bag=bag, env={"OPENCV_FFMPEG_LOGLEVEL": "8"})
            try:
                check_camera_flight(pilot, vehicle, bag, 4.0)
            finally:
                pilot.kill()
            assert remux.poll() is None, remux.stderr.read() if remux.stderr else ""
        finally:
            remux.kill()
            remux.wait(timeout=10)


# ---- 5. bad input: a clear error before take-off -------------------------------------------------
@pytest.fixture(scope="module")
def small_camera_sitl() -> Iterator[tuple[Cli, int, int, int]]:
    """One SITL for the error cases: a 32x24 JPEG/UDP camera and true depth; (it, API port, JPEG port, its local
    API port)."""
    api, jpeg, depth, local = free_udp_ports(4)
    with sitl(api, "--rtp-port", "0", "--jpeg-url", f"jpeg+udp://127.0.0.1:{jpeg}", "--depth-url",
              f"depth+udp://127.0.0.1:{depth}", "--camera-width", "32", "--camera-height", "24", "--fps", "10",
              first_frame=f"jpeg+udp://127.0.0.1:{jpeg}", local_port=local) as v:
        yield v, api, jpeg, local


BAD_INPUT = {
    "unknown video scheme": (("--video", "foo://cam"), r"video foo://cam: unsupported URL scheme 'foo'"),
    "missing SDP file": (("--video", "/nonexistent/cam.sdp"), r"cam\.sdp: SDP file not found"),
    "unknown controller checkpoint": (("--policy", "darqn", "--checkpoint", "/nonexistent/darqn.pt"),
                                      r"policy 'darqn': no weights at /nonexistent/darqn\.pt"),
    "unknown depth checkpoint": (("--depth-checkpoint", "/nonexistent/depth.pt"),
                                 r"depth checkpoint /nonexistent/depth\.pt does not exist"),
    "frames too small": (("--video", "jpeg+udp://127.0.0.1:{jpeg}"), r"frames of 32x24 are too small"),
    "colour frames as true depth": (("--depth-source", "true", "--depth-url", "jpeg+udp://127.0.0.1:{jpeg}"),
                                    r"true depth needs \(H, W\) uint16"),
    "no flight-time limit": (("--max-flight-time", "0"), r"--max-flight-time must be > 0 seconds, got 0\.0"),
    "duration past the flight-time limit": (("--max-flight-time", "4"),
                                            r"--duration 5 s is longer than --max-flight-time 4 s"),
}


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_bad_input_is_a_clear_error_before_take_off(case: str, small_camera_sitl: tuple[Cli, int, int, int]) -> None:
    vehicle, api, jpeg, _local = small_camera_sitl
    args, message = BAD_INPUT[case]
    args = tuple(a.format(jpeg=jpeg) for a in args)
    if "--policy" not in args:
        args += ("--policy", "straight")
    if "--video" not in args and "--depth-source" not in args:
        args += ("--video", f"jpeg+udp://127.0.0.1:{jpeg}")
    t0 = time.monotonic()
    _line, err = refused_with_one_error(("fly", "--url", f"udpin://0.0.0.0:{api}", *args, "--duration", "5"), message)
    assert time.monotonic() - t0 < 40.0
    # never armed: the plugin did not get as far, and the vehicle says so
    assert "armed; taking off" not in err and "arming" not in err
    assert index_of(sitl_events(vehicle), "Armed") == -1, sitl_events(vehicle)
    assert vehicle.proc.poll() is None


def test_a_second_sitl_on_taken_ports_is_a_clear_error(small_camera_sitl: tuple[Cli, int, int, int]) -> None:
    """No ghost vehicle: a ``uav-oa sitl`` left running holds its local port (14580 by default), and another says so
    instead of sharing it (two vehicles with system id 1 answering one MAVSDK client)."""
    vehicle, _api, _jpeg, local = small_camera_sitl
    second = Cli("sitl", "--api-port", str(free_udp_port()), "--api-local-port", str(local), "--gcs-port", "0",
                 "--no-video", "--duration", "5")
    try:
        rc = second.finish(timeout_s=60.0)
    finally:
        second.kill()
    assert rc == 1, second.describe()
    expected = f"cannot bind the api link to UDP 0.0.0.0:{local}: Address already in use"
    assert expected in second.stderr, second.describe()
    assert "Traceback" not in second.stderr and vehicle.proc.poll() is None
