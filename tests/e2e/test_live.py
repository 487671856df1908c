"""``uav-oa fly --live`` on a real flight: ``uav-oa sitl`` + ``uav-oa fly`` with the shipped networks on the
JPEG camera, a Foxglove WebSocket client reading every topic at full rate and another that subscribes and
never reads. What the reader got is decoded with rosbags from the schema text the server advertised; the
flight's decisions keep their 0.2 s period. A port in use for ``--live`` is one error line and no arming.
"""

from __future__ import annotations

import re
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from cli_harness import FLY_UP_S, Cli, bag_topics, fly, index_of, read_bag, sitl, sitl_events, summary_of
from conftest import free_udp_ports
from live_clients import Reader, StalledClient, decoder

from gcs_plugin import topics

DURATION_S = 14.0
IMAGE_HZ = 4.0
"""Below the camera's and perception's rates on a busy 2-core machine, so the cap is what sets the image rate."""


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def camera_sitl() -> Iterator[tuple[Cli, int, int]]:
    """``uav-oa sitl`` (Env-1) with a 320x240 JPEG/UDP camera at 20 fps: (it, API port, camera port)."""
    api, jpeg = free_udp_ports(2)
    with sitl(api, "--rtp-port", "0", "--jpeg-url", f"jpeg+udp://127.0.0.1:{jpeg}", "--fps", "20",
              first_frame=f"jpeg+udp://127.0.0.1:{jpeg}") as vehicle:
        yield vehicle, api, jpeg


def test_a_port_in_use_for_live_is_one_error_before_take_off(camera_sitl: tuple[Cli, int, int]) -> None:
    vehicle, api, jpeg = camera_sitl
    events_before = len(sitl_events(vehicle))
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = int(holder.getsockname()[1])
        pilot = fly(api, "--video", f"jpeg+udp://127.0.0.1:{jpeg}", "--policy", "straight", "--duration", "5",
                    "--live", f"127.0.0.1:{port}")
        try:
            rc = pilot.finish(timeout_s=90.0)
        finally:
            pilot.kill()
    errors = [line for line in pilot.stderr.splitlines() if line.startswith("uav-oa: error: ")]
    assert rc == 2, pilot.describe()
    assert len(errors) == 1 and re.search(rf"--live 127\.0\.0\.1:{port}: cannot listen there \(.*in use", errors[0]), \
        pilot.describe()
    assert "Traceback" not in pilot.stderr and "arming" not in pilot.stderr
    assert index_of(sitl_events(vehicle), "Armed", events_before) == -1, sitl_events(vehicle)


def test_the_demo_refuses_a_port_in_use_before_its_sitl_starts(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    import uav_oa.demo as demo
    from uav_oa.cli import main

    def no_child(*_a: object, **_k: object) -> None:
        raise AssertionError("a SITL was started")

    monkeypatch.setattr(demo, "SitlChild", no_child)
    api, video = free_udp_ports(2)
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        port = int(holder.getsockname()[1])
        rc = main(["demo", "--policy", "straight", "--out", str(tmp_path / "out"), "--api-port", str(api),
                   "--video-port", str(video), "--live", str(port)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("uav-oa: error:")]
    assert rc == 2 and len(lines) == 1 and f"--live 127.0.0.1:{port}: cannot listen there" in lines[0], err
    assert not (tmp_path / "out").exists()


def test_a_live_flight_streams_every_topic_and_a_stalled_client_costs_no_decision(
    camera_sitl: tuple[Cli, int, int], tmp_path: Path
) -> None:
    vehicle, api, jpeg = camera_sitl
    port = free_tcp_port()
    bag = tmp_path / "flight"
    pilot = fly(api, "--video", f"jpeg+udp://127.0.0.1:{jpeg}", "--policy", "darqn", "--duration", f"{DURATION_S:g}",
                "--live", f"127.0.0.1:{port}", "--live-image-hz", f"{IMAGE_HZ:g}", bag=bag)
    stalled: StalledClient | None = None
    reader: Reader | None = None
    try:
        pilot.wait_for(rf"live: Foxglove WebSocket server at ws://127\.0\.0\.1:{port}", 60.0, stream="err")
        reader = Reader(f"ws://127.0.0.1:{port}", keep=400)
        deadline = time.monotonic() + 15.0
        while len(reader.seen.channels) < len(topics.ALL_TOPICS) and time.monotonic() < deadline:
            time.sleep(0.05)
        stalled = StalledClient(port, list(reader.seen.channels.values()))  # subscribes to everything, reads nothing
        t_avoid, _ = pilot.wait_for(r"fly: offboard; avoiding", FLY_UP_S, stream="err")
        t_end, _ = pilot.wait_for(r"fly: ending flight", DURATION_S + 60.0, stream="err")
        rc = pilot.finish(timeout_s=90.0)
    finally:
        pilot.kill()
        if stalled is not None:
            stalled.close()
    assert reader is not None
    seen = reader.finish()
    assert rc == 0, pilot.describe()
    summary = summary_of(pilot)

    # the flight is unaffected: a decision every 0.2 s, none lost (latency is a benchmark's figure, `bench live`,
    # not a timed assertion: this 2-core host's load moves it by seconds)
    assert summary["end_reason"] == "duration", summary
    assert summary["steps"] >= 0.8 * DURATION_S / 0.2, summary
    msgs = read_bag(bag)
    decided = np.array([ts for ts, _ in msgs[topics.ACTION.name]]) / 1e9
    gaps = np.diff(decided)
    assert 0.18 <= float(np.median(gaps)) <= 0.22 and float(gaps.max()) < 1.0, (np.median(gaps), gaps.max())
    assert {t.name for t in topics.ALL_TOPICS} <= bag_topics(bag)  # the new topics are in the bag too

    # the live topics are the bag's, advertised with their ROS 2 schemas
    assert {name: c.schema_name for name, c in seen.channels.items()} == {t.name: t.msgtype for t in topics.ALL_TOPICS}
    window = (t_avoid + 1.5, t_end - 0.5)
    rates = seen.rates_hz(*window)
    print(f"\nlive rates over {window[1] - window[0]:.1f} s of avoidance: "
          f"{ {k: round(v, 2) for k, v in sorted(rates.items())} }; steps {summary['steps']}, "
          f"p99 {summary['latency_ms_p99']:.1f} ms")
    for topic in (topics.CAMERA, topics.DEPTH):
        assert 0.6 * IMAGE_HZ <= rates.get(topic.name, 0.0) <= 1.1 * IMAGE_HZ, (topic.name, rates)
    for topic in (topics.ACTION, topics.Q_VALUES, topics.ATTENTION, topics.LATENCY):
        assert 4.0 <= rates.get(topic.name, 0.0) <= 5.5, (topic.name, rates)
    # the commands sent: the decisions' (less those a hover held back) and the supervisor's zeros at each hover
    assert 2.5 <= rates.get(topics.CMD_VEL.name, 0.0) <= 12.0, rates
    assert rates.get(topics.ODOMETRY.name, 0.0) >= 5.0, rates
    assert 0.5 <= rates.get(topics.BATTERY.name, 0.0) <= 1.6, rates
    assert 0.7 <= rates.get(topics.SUPERVISOR_STATE.name, 0.0) <= 3.0, rates
    assert 5.0 <= rates.get(topics.RANGEFINDER.name, 0.0) <= 12.0, rates  # the SITL's 10 Hz DISTANCE_SENSOR
    assert seen.counts().get(topics.EVENTS.name, 0) >= 3

    # every message decodes with rosbags from the advertised text, and says what the flight did
    decoded = {name: [decoder(seen.channels[name])(p) for p in payloads] for name, payloads in seen.payloads.items()}
    depth = decoded[topics.DEPTH.name][-1]
    d = np.frombuffer(depth.data.tobytes(), "<f4").reshape(depth.height, depth.width)
    assert (depth.encoding, depth.width, depth.height) == ("32FC1", 320, 240)
    assert np.all(np.isfinite(d)) and 0.3 <= d.min() < d.max() <= 10.0
    assert all(bytes(m.data[:2]) == b"\xff\xd8" and m.format == "jpeg" for m in decoded[topics.CAMERA.name])
    assert all(len(m.data) == 3 for m in decoded[topics.Q_VALUES.name])
    assert all(len(m.data) == 10 and abs(float(np.sum(m.data)) - 1.0) < 1e-3 for m in decoded[topics.ATTENTION.name])
    assert {m.data for m in decoded[topics.ACTION.name]} <= {0, 1, 2}
    assert all(0.0 < m.data < 2000.0 for m in decoded[topics.LATENCY.name])
    assert {m.data for m in decoded[topics.SUPERVISOR_STATE.name]} <= {"fly", "hover", "land", "rtl"}
    assert "fly" in {m.data for m in decoded[topics.SUPERVISOR_STATE.name]}
    odo = decoded[topics.ODOMETRY.name][-1]
    assert (odo.header.frame_id, odo.child_frame_id) == (topics.ODOM_FRAME, topics.BODY_FRAME)
    assert 0.0 < decoded[topics.BATTERY.name][-1].percentage <= 1.0
    ranges = np.array([float(m.range) for m in decoded[topics.RANGEFINDER.name]])  # the floor, then the hold
    at_hold = int(((ranges >= 0.9) & (ranges <= 1.5)).sum())  # PX4-like, the take-off may end high or short
    assert ranges.min() <= 0.05 and at_hold >= 30, (ranges.min(), ranges.max(), at_hold)
    # the live decisions are the bag's: the same Q-values at the same log times (each clock is read once, so
    # the two stamps of one decision differ by microseconds)
    bag_times = np.array([ts for ts, _ in msgs[topics.Q_VALUES.name]])
    same = 0
    for ts, m in zip(seen.log_times[topics.Q_VALUES.name], decoded[topics.Q_VALUES.name], strict=False):
        i = int(np.argmin(np.abs(bag_times - ts)))
        near = abs(int(bag_times[i]) - ts) < 1_000_000
        same += near and np.allclose(msgs[topics.Q_VALUES.name][i][1].data, m.data, rtol=1e-6)
    assert same >= 0.9 * len(decoded[topics.Q_VALUES.name]), (same, len(decoded[topics.Q_VALUES.name]))
    assert vehicle.proc.poll() is None
