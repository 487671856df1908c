"""The live server over a real loopback socket with real WebSocket clients: what it advertises, what a client
decodes with rosbags from that alone, the image cap, the drop policy with a client that never reads, and the
errors before a flight (a port in use, an old client)."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import cv2
import numpy as np
import pytest
from live_clients import Reader, StalledClient, decoder
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from flight.actions import Action, VelocityCommand
from gcs_plugin import topics
from gcs_plugin.controllers import Decision
from gcs_plugin.link import TelemetrySnapshot
from gcs_plugin.live_address import LiveAddress
from gcs_plugin.live_probe import parse_advertise
from gcs_plugin.live_publisher import LivePublisher
from gcs_plugin.live_server import LiveConfig, LiveError, check_address_free
from gcs_plugin.pipeline import DecisionRecord, Perceived
from gcs_plugin.video import Frame

RNG = np.random.default_rng(0)
IMAGE = RNG.integers(0, 255, size=(240, 320, 3), dtype=np.uint8)


def _wait(what: str, done: Callable[[], bool], timeout_s: float = 15.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not done():
        assert time.monotonic() < deadline, f"no {what} within {timeout_s:g} s"
        time.sleep(0.02)


@pytest.fixture
def publisher() -> Iterator[LivePublisher]:
    pub = LivePublisher(LiveConfig(address=LiveAddress("127.0.0.1", 0), image_hz=10.0)).start()  # the kernel's port
    try:
        yield pub
    finally:
        pub.close()


def _frame(k: int, t: float) -> Perceived:
    depth = np.full((240, 320), 1.0 + k, dtype=np.float32)
    depth[0, 0] = np.inf
    frame = Frame(IMAGE, k, None, t, time.time())
    return Perceived(np.zeros((84, 84), np.float32), depth, frame, t)


def _feed_a_flight(pub: LivePublisher) -> None:
    """3 s of a 30 fps camera (by the perception clock, so the cap is exact), 15 decisions, telemetry..."""
    t0 = time.monotonic()
    for k in range(90):
        p = _frame(k, t0 + k / 30.0)
        pub.perceived(p)
        if k % 6 == 0:
            decision = Decision(Action.LEFT, np.array([0.1, 0.5, 0.2], np.float32), np.full(10, 0.1, np.float32))
            pub.decision(DecisionRecord(p.done_time + 0.02, p.frame, p, decision,
                                        VelocityCommand(1.0, 0.0, 0.0, -30.0), True, 0.021))
        snap = TelemetrySnapshot(position_ned=(2.0, 1.0, -1.2), velocity_ned=(0.5, 0.0, 0.0), roll_deg=0.0,
                                 pitch_deg=0.0, yaw_deg=90.0, battery_remaining=0.75, battery_voltage_v=15.8,
                                 battery_current_a=12.0)
        pub.telemetry(snap, p.done_time, with_battery=k % 30 == 0)
    pub.setpoint(VelocityCommand.zero(), time.monotonic())
    pub.event("failsafe", "stale frame: hover", time.monotonic(), {"age_s": 0.4})
    pub.supervisor_state("hover", time.monotonic())


EXPECTED = {topics.CAMERA.name: 30, topics.DEPTH.name: 30, topics.ACTION.name: 15, topics.Q_VALUES.name: 15,
            topics.ATTENTION.name: 15, topics.LATENCY.name: 15, topics.CMD_VEL.name: 16, topics.ODOMETRY.name: 90,
            topics.BATTERY.name: 3, topics.EVENTS.name: 1, topics.SUPERVISOR_STATE.name: 1}
"""What :func:`_feed_a_flight` sends: 90 frames at 30 fps under the 10 Hz image cap are 30 images of each kind."""


def test_a_client_decodes_every_topic_from_the_advertised_schemas(publisher: LivePublisher) -> None:
    reader = Reader(publisher.server.url)
    _wait("subscription to every topic", lambda: all(publisher.server.wants(t) for t in topics.ALL_TOPICS))
    _feed_a_flight(publisher)
    _wait("every message", lambda: publisher.stats.published == EXPECTED and reader.seen.counts() == EXPECTED)
    time.sleep(0.3)  # nothing more comes
    seen = reader.finish()
    assert {name: (c.schema_name, c.encoding, c.schema_encoding) for name, c in seen.channels.items()} == {
        t.name: (t.msgtype, "cdr", "ros2msg") for t in topics.ALL_TOPICS}
    assert seen.counts() == EXPECTED
    msgs = {name: [decoder(seen.channels[name])(p) for p in payloads] for name, payloads in seen.payloads.items()}

    depth = msgs[topics.DEPTH.name][-1]
    assert (depth.encoding, depth.height, depth.width, depth.step, depth.is_bigendian) == ("32FC1", 240, 320, 1280, 0)
    pixels = np.frombuffer(depth.data.tobytes(), "<f4").reshape(240, 320)
    assert np.isinf(pixels[0, 0]) and pixels[1, 1] == pytest.approx(88.0)  # frames 0, 3, ..., 87: the cap's picks
    cam = msgs[topics.CAMERA.name][0]
    assert cam.format == "jpeg" and cam.header.frame_id == topics.CAMERA_FRAME
    decoded = cv2.imdecode(np.frombuffer(cam.data.tobytes(), np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == IMAGE.shape
    q = msgs[topics.Q_VALUES.name][0]
    np.testing.assert_allclose(q.data, [0.1, 0.5, 0.2], rtol=1e-6)
    assert len(msgs[topics.ATTENTION.name][0].data) == 10
    assert msgs[topics.ACTION.name][0].data == int(Action.LEFT)
    assert msgs[topics.LATENCY.name][0].data == pytest.approx(21.0)
    twist = msgs[topics.CMD_VEL.name][0].twist
    assert (twist.linear.x, twist.angular.z) == pytest.approx((1.0, np.radians(30.0)))  # LEFT: + angular.z (FLU)
    odo = msgs[topics.ODOMETRY.name][0]
    assert (odo.pose.pose.position.x, odo.pose.pose.position.y, odo.pose.pose.position.z) == pytest.approx(
        (1.0, 2.0, 1.2))  # NED (2 north, 1 east, 1.2 up) -> ENU
    assert msgs[topics.BATTERY.name][0].percentage == pytest.approx(0.75)
    assert msgs[topics.SUPERVISOR_STATE.name][0].data == "hover"
    assert msgs[topics.EVENTS.name][0].status[0].message == "stale frame: hover"
    # the log times are the bag's clock (epoch ns), so a live view and the bag line up
    assert abs(seen.log_times[topics.ODOMETRY.name][0] / 1e9 - time.time()) < 60


def test_nothing_is_queued_for_topics_nobody_watches(publisher: LivePublisher) -> None:
    _feed_a_flight(publisher)
    stats = publisher.stats
    assert stats.published == {} and stats.queue_high_water == 0 and stats.unwatched > 0


def test_a_client_that_never_reads_costs_dropped_messages_not_the_loop(publisher: LivePublisher) -> None:
    reader = Reader(publisher.server.url, keep=0)
    _wait("subscription", lambda: publisher.server.wants(topics.DEPTH))
    with connect(publisher.server.url, subprotocols=["foxglove.sdk.v1"], compression=None) as probe:
        probe.recv(timeout=10.0)  # serverInfo
        advertise = probe.recv(timeout=10.0)
    channels = parse_advertise(json.loads(advertise))
    stalled = StalledClient(publisher.server.port, channels)
    try:
        slowest = 0.0
        t0 = time.monotonic()
        for k in range(300):  # ~150 MB of images at 1 ms spacing for a client that reads nothing
            p = _frame(k, t0 + k * 0.2)  # by the perception clock every frame passes the 10 Hz cap
            start = time.perf_counter()
            publisher.perceived(p)
            slowest = max(slowest, time.perf_counter() - start)
            time.sleep(0.001)
        last = publisher.stamp_from_monotonic(p.frame.receive_time)
        _wait("the reader to get the last image", lambda: reader.seen.log_times.get(topics.DEPTH.name, [0])[-1] == last,
              timeout_s=60.0)
    finally:
        stalled.close()
    seen = reader.finish()
    print(f"\nslowest offer {slowest * 1e3:.2f} ms; published {publisher.stats.published}, "
          f"dropped before the SDK {publisher.stats.dropped}; the reader got {seen.counts()}")
    assert slowest < 0.25, "an offer waited on a client"
    assert seen.log_times[topics.DEPTH.name][-1] == last, "the reading client is still served to the end"


def test_a_port_in_use_is_one_clear_error(publisher: LivePublisher) -> None:
    taken = LiveAddress("127.0.0.1", publisher.server.port)
    for start in (lambda: LivePublisher(LiveConfig(address=taken)).start(), lambda: check_address_free(taken)):
        with pytest.raises(LiveError) as err:
            start()
        message = str(err.value)
        assert message.startswith(f"--live 127.0.0.1:{taken.port}: cannot listen there") and "\n" not in message
        assert "in use" in message and f"--live 127.0.0.1:{taken.port + 1}" in message
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        free = LiveAddress("127.0.0.1", int(sock.getsockname()[1]))
    check_address_free(free)  # nothing listens: no error


def test_the_server_speaks_the_sdk_subprotocol_only(publisher: LivePublisher) -> None:
    """The Foxglove WebSocket protocol under its SDK name; a client offering only the older name
    ``foxglove.websocket.v1`` is refused (docs/live.md says which viewers speak which)."""
    with connect(publisher.server.url, subprotocols=["foxglove.websocket.v1", "foxglove.sdk.v1"],
                 compression=None) as ws:
        assert ws.subprotocol == "foxglove.sdk.v1"
        info: Any = ws.recv(timeout=10.0)
        assert '"op":"serverInfo"' in info.replace(" ", "") and "uav-oa" in info
    with pytest.raises(InvalidStatus):
        connect(publisher.server.url, subprotocols=["foxglove.websocket.v1"], compression=None)


def test_closing_does_not_wait_for_a_client_that_stopped_reading() -> None:
    """The SDK's own stop waits for every connection to close, which a stalled client never does: the flight's
    exit must not (the server is left to the process's end after ``STOP_TIMEOUT_S``)."""
    pub = LivePublisher(LiveConfig(address=LiveAddress("127.0.0.1", 0))).start()
    with connect(pub.server.url, subprotocols=["foxglove.sdk.v1"], compression=None, max_size=None) as probe:
        probe.recv(timeout=10.0)
        channels = parse_advertise(json.loads(probe.recv(timeout=10.0)))
    stalled = StalledClient(pub.server.port, channels)
    try:
        _wait("subscription", lambda: pub.server.wants(topics.DEPTH))
        t0 = time.monotonic()
        for k in range(100):  # ~30 MB the client never reads
            pub.perceived(_frame(k, t0 + k * 0.2))
            time.sleep(0.005)
        closer = threading.Thread(target=pub.close, daemon=True)
        closer.start()
        closer.join(15.0)
        assert not closer.is_alive(), "close() waited on the stalled client"
    finally:
        stalled.close()
