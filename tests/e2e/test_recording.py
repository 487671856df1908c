"""What a flight leaves on disk: nothing when it fails before there is anything to keep, and a bag as heavy as
``--record`` asks for when it flies.

A failed ``uav-oa fly`` or ``uav-oa sim view`` runs as a user runs it (a real process) and must leave no new
folder; a folder the user already had keeps what it held. The recording profiles are measured twice: in
process on a synthetic flight (exact counts and byte ratios), and on one real ``--record light`` flight
against the SITL, whose bag ``uav-oa analyze`` reads.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_harness import ROOT, Cli, fly, read_bag, sitl, summary_of
from conftest import free_udp_ports
from rosbags.highlevel import AnyReader

from gcs_plugin import topics

USERS_FILE = "notes.txt"


def users_folder(tmp_path: Path) -> Path:
    """A folder the user had before: it must survive a failed command with what it held."""
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / USERS_FILE).write_text("the user's own file\n")
    return folder


def untouched(folder: Path) -> bool:
    return sorted(p.name for p in folder.iterdir()) == [USERS_FILE]


def run_cli(cwd: Path, *args: str, timeout_s: float = 90.0) -> subprocess.CompletedProcess[str]:
    """``uav-oa ARGS`` from ``cwd`` (relative default folders land there), the code of this checkout."""
    env = os.environ | {"PYTHONPATH": str(ROOT), "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, "-m", "uav_oa.cli", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout_s)


def stamp_ns(msg: Any) -> int:
    """A message's ``header.stamp`` in nanoseconds."""
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


def one_error_line(done: subprocess.CompletedProcess[str]) -> str:
    assert done.returncode == 2, done.stderr[-3000:]
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith("uav-oa: error: ")]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr[-3000:]
    return lines[0]


# ---- 1. a failed command leaves nothing new ------------------------------------------------------
FAILED_FLY = {
    # nothing listening: the camera never sends a frame (10 s), no vehicle is ever heard (on free ports)
    "no camera, no vehicle": (("--url", "udpin://0.0.0.0:{api}", "--video", "jpeg+udp://127.0.0.1:{video}",
                               "--policy", "straight"), r"no frame from jpeg\+udp://127\.0\.0\.1:{video}"),
    "bad controller weights": (("--policy", "darqn", "--checkpoint", "/nonexistent/darqn.pt"),
                               r"no weights at /nonexistent/darqn\.pt"),
}


@pytest.mark.parametrize("case", list(FAILED_FLY))
def test_a_failed_fly_leaves_no_bag_or_view_folder(case: str, tmp_path: Path) -> None:
    """The bag (``--bag``, or the default ``uav-oa-flights/<date>-<time>``) and the ``--view`` folder appear only
    with a vehicle; the user's folder around them is left as it was."""
    args, message = FAILED_FLY[case]
    api, video = free_udp_ports(2)
    args, message = tuple(a.format(api=api, video=video) for a in args), message.format(video=video)
    mine, cwd = users_folder(tmp_path), tmp_path / "cwd"
    cwd.mkdir()
    bag_args = ("--bag", str(mine / "flight")) if case == "no camera, no vehicle" else ()  # else the default
    done = run_cli(cwd, "fly", *args, *bag_args, "--view", str(tmp_path / "new" / "view"), "--duration", "2",
                   "--quiet")
    assert re.search(message, one_error_line(done)), done.stderr[-3000:]
    assert untouched(mine), sorted(p.name for p in mine.iterdir())
    assert not (tmp_path / "new").exists(), "the --view folder of a flight that never flew"
    assert list(cwd.iterdir()) == [], f"left in the working folder: {list(cwd.rglob('*'))}"


def test_a_failed_sim_view_leaves_no_out_folder(tmp_path: Path) -> None:
    """An unknown world and a world file that does not parse: no ``--out`` folder; an existing one keeps its files."""
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [\n")
    mine = users_folder(tmp_path)
    for world, message, out in (("NOPE", "unknown world 'NOPE'", tmp_path / "new" / "view"),
                                (str(bad), "TOML syntax error", tmp_path / "new2"),
                                ("NOPE", "unknown world 'NOPE'", mine)):
        done = run_cli(ROOT, "sim", "view", "--world", world, "--out", str(out), "--steps", "5", "--poses", "1")
        assert message in one_error_line(done), done.stderr[-3000:]
    assert not (tmp_path / "new").exists() and not (tmp_path / "new2").exists()
    assert untouched(mine)


def test_a_demo_whose_sitl_fails_leaves_no_out_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    """The demo's ``--out`` is made with the bag, once the vehicle is connected: a SITL that never comes up
    leaves none (and an existing ``--out`` is left as it was)."""
    import uav_oa.demo as demo
    from gcs_plugin.errors import PluginError
    from uav_oa.cli import main

    class DeadSitl:
        def __init__(self, *_args: object, **_kw: object) -> None:
            """Stands in for :class:`uav_oa.sitl_child.SitlChild`."""

        def start(self) -> DeadSitl:
            raise PluginError("the SITL child exited with status 1")

    monkeypatch.setattr(demo, "SitlChild", DeadSitl)
    mine = users_folder(tmp_path)
    for out in (tmp_path / "new" / "demo", mine):
        api, video = free_udp_ports(2)
        rc = main(["demo", "--policy", "straight", "--out", str(out), "--api-port", str(api), "--video-port",
                   str(video), "--quiet"])
        assert rc == 2 and "SITL child exited" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()
    assert untouched(mine)


# ---- 2. the recording profiles, in process -------------------------------------------------------
def synthetic_flight(path: Path, profile: str, seconds: float = 10.0) -> dict[str, list[tuple[int, Any]]]:
    """30 fps of 320x240 frames and a decision every 0.2 s on the newest, plus one frame decided on twice;
    the bag read back by topic."""
    from flight.actions import Action, VelocityCommand
    from gcs_plugin.controllers import Decision
    from gcs_plugin.flight_log import FlightLog
    from gcs_plugin.pipeline import DecisionRecord, Perceived
    from gcs_plugin.video import Frame

    log = FlightLog(path, profile=profile)
    log.event("state", "video: waiting for the first frame", 100.0)
    assert not path.exists(), "nothing on disk before open()"
    log.open()
    ramp = np.linspace(0, 255, 320, dtype=np.uint8)
    depth = np.linspace(0.5, 9.5, 320 * 240, dtype=np.float32).reshape(240, 320)
    depth[0, :10] = np.inf  # no return
    t0 = 100.0
    decided = None
    for i in range(int(seconds * 30)):
        t = t0 + i / 30
        image = np.dstack([np.tile(np.roll(ramp, i), (240, 1))] * 3)
        frame = Frame(image, i + 1, None, t, t)
        perceived = Perceived(np.zeros((84, 84), np.float32), depth, frame, t + 0.01)
        log.perceived(perceived)
        if i % 6 == 0:
            decided = perceived
            log.decision(DecisionRecord(t + 0.02, frame, perceived, Decision(Action.STRAIGHT, None, None),
                                        VelocityCommand(1.0, 0.0, 0.0, 0.0), True, 0.02))
    assert decided is not None  # a slow perception: the next decision is on the same frame again
    log.decision(DecisionRecord(t0 + seconds + 0.1, decided.frame, decided, Decision(Action.LEFT, None, None),
                                VelocityCommand(1.0, 0.0, 0.0, 0.0), True, 0.3))
    log.close()
    assert log.bytes_written is not None and log.bytes_written > 0 and "MB per minute" in log.cost_text()
    return read_bag(path)


def test_the_light_profiles_thin_the_images_and_keep_the_rest(tmp_path: Path) -> None:
    from gcs_plugin.analysis.series import decode_depth

    bags = {p: synthetic_flight(tmp_path / p, p) for p in ("full", "light", "no-images")}
    count = {p: {t: len(m) for t, m in msgs.items()} for p, msgs in bags.items()}
    cam, dep = topics.CAMERA.name, topics.DEPTH.name
    # full: every frame and every decision's depth; light: the 50 frames decided on (the one decided on twice
    # once), one depth a second; no-images: none
    assert count["full"][cam] == 300 and count["full"][dep] == 51
    assert count["light"][cam] == 50 and count["light"][dep] == 11
    assert cam not in count["no-images"] and dep not in count["no-images"]
    for p in bags:  # the small topics are whole in every profile
        assert count[p][topics.ACTION.name] == count[p][topics.CMD_VEL.name] == 51, (p, count[p])
    # light's camera frames are exactly the decided-on ones (replay finds every decision's frame)
    light = bags["light"]
    decided = {stamp_ns(m) for _, m in light[topics.CMD_VEL.name]}
    framed = {stamp_ns(m) for _, m in light[cam]}
    assert framed == decided
    # depth in millimetres: half the bytes a frame, the same metres to 0.5 mm, no return still no return
    (_, mm), (_, metres) = light[dep][0], bags["full"][dep][0]
    assert mm.encoding == "16UC1" and metres.encoding == "32FC1"
    assert len(mm.data) * 2 == len(metres.data)
    a, b = decode_depth(mm), decode_depth(metres)
    seen = np.isfinite(b)
    assert np.array_equal(np.isfinite(a), seen) and np.abs(a[seen] - b[seen]).max() <= 0.5e-3 + 1e-6
    # the image bytes: light ~ 1/10 of full's depth, 1/6 of its camera
    size = {p: {t: sum(len(m.data) for _, m in msgs.get(t, [])) for t in (cam, dep)}
            for p, msgs in bags.items()}
    assert size["light"][dep] * 9 < size["full"][dep] < size["light"][dep] * 10
    assert size["light"][cam] * 5 < size["full"][cam] < size["light"][cam] * 7
    # the events logged before the bag existed are in it, and the profile is recorded
    events = [m.status[0].message for _, m in light[topics.EVENTS.name]]
    assert events[:2] == ["video: waiting for the first frame", "recording: light"], events


# ---- 3. a real --record light flight, read by uav-oa analyze -------------------------------------
@pytest.fixture(scope="module")
def camera_sitl() -> Iterator[tuple[Cli, int, int]]:
    """A SITL with only the JPEG/UDP camera, 320x240 at 15 fps, on free ports: (it, API port, JPEG port)."""
    api, jpeg = free_udp_ports(2)
    with sitl(api, "--rtp-port", "0", "--jpeg-url", f"jpeg+udp://127.0.0.1:{jpeg}", "--fps", "15",
              first_frame=f"jpeg+udp://127.0.0.1:{jpeg}") as vehicle:
        yield vehicle, api, jpeg


def test_a_light_flight_records_the_decided_frames_and_analyze_reads_it(
    tmp_path: Path, camera_sitl: tuple[Cli, int, int]
) -> None:
    _vehicle, api, jpeg = camera_sitl
    bag = tmp_path / "flight"
    pilot = fly(api, "--video", f"jpeg+udp://127.0.0.1:{jpeg}", "--policy", "straight", "--duration", "4",
                "--record", "light", bag=bag)
    try:
        assert pilot.finish(timeout_s=120.0) == 0, pilot.describe()
    finally:
        pilot.kill()
    summary = summary_of(pilot)
    assert summary["record"] == "light" and summary["bag"] == str(bag), summary
    assert 0 < summary["bag_mb"] < 5 and summary["bag_mb_per_min"] > 0, summary
    assert "MB per minute (--record light)" in pilot.stderr, pilot.describe()
    msgs = read_bag(bag)
    frames, depth = msgs[topics.CAMERA.name], msgs[topics.DEPTH.name]
    actions = len(msgs[topics.ACTION.name])
    assert actions == summary["steps"] >= 10, summary
    # the camera at the decision rate (~5/s of the stream's 15 fps), each decision's own frame
    assert 0.3 * actions <= len(frames) <= actions, (len(frames), actions)  # a frame decided on twice: once
    span_s = (frames[-1][0] - frames[0][0]) / 1e9
    assert len(frames) <= 6.0 * span_s + 1, f"{len(frames)} frames over {span_s:.1f} s: not thinned from 15 fps"
    stamps = {stamp_ns(m) for _, m in frames}
    # the controller's commands carry their frame's stamp (the supervisor's zeros their send time)
    controller = [stamp_ns(m) for ts, m in msgs[topics.CMD_VEL.name] if stamp_ns(m) != ts]
    assert controller and set(controller) <= stamps, "a decision's frame is missing"
    # depth once a second, in millimetres
    assert 3 <= len(depth) <= span_s + 2, (len(depth), span_s)
    assert {m.encoding for _, m in depth} == {"16UC1"}
    # uav-oa analyze reads it all
    analyzed = Cli("analyze", str(bag), "--json", "--no-progress")
    try:
        assert analyzed.finish(timeout_s=60.0) == 0, analyzed.describe()
    finally:
        analyzed.kill()
    result = json.loads(analyzed.stdout.strip().splitlines()[-1])
    assert result["camera_frames"] == len(frames) and result["depth_frames"] == len(depth), result
    assert 0.3 <= result["min_clearance_m"] <= 10.0 and result["camera_fps"] < 6.0, result
    with AnyReader([bag]) as reader:
        assert {c.topic for c in reader.connections} >= {topics.ODOMETRY.name, topics.BATTERY.name, topics.EVENTS.name}
