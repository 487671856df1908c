"""The pure parts of ``--live``: the address, the image rate cap, the drop policy, the schemas it advertises."""

from __future__ import annotations

import math
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from flight.actions import Action, VelocityCommand
from gcs_plugin import topics
from gcs_plugin.live_address import (
    DEFAULT_LIVE,
    LiveAddress,
    exposure_warning,
    is_loopback,
    parse_live_address,
)
from gcs_plugin.live_policy import DropQueue, RateCap
from gcs_plugin.live_schemas import schema_text
from gcs_plugin.live_server import LiveConfig
from gcs_plugin.ros_messages import FlightMessages
from uav_oa.cli_options import LIVE_DEFAULT
from uav_oa.cli_parser import build_parser
from uav_oa.vehicle_commands import live_config

ROOT = Path(__file__).resolve().parents[2]


# ---- the address ---------------------------------------------------------------------------------
@pytest.mark.parametrize(("text", "expected"), [
    ("8765", LiveAddress("127.0.0.1", 8765)),
    ("127.0.0.1:9001", LiveAddress("127.0.0.1", 9001)),
    ("0.0.0.0:8765", LiveAddress("0.0.0.0", 8765)),
    ("localhost:1", LiveAddress("localhost", 1)),
    ("[::1]:65535", LiveAddress("::1", 65535)),
    (" gcs.local:8765 ", LiveAddress("gcs.local", 8765)),
])
def test_addresses_parse(text: str, expected: LiveAddress) -> None:
    assert parse_live_address(text) == expected


@pytest.mark.parametrize(("text", "message"), [
    ("", r"port must be a number"),
    ("host:", r"port must be a number"),
    (":8765", r"no host before the ':'"),
    ("::1:8765", r"IPv6 address in brackets"),
    ("[::1]", r"\[ADDRESS\]:PORT"),
    ("70000", r"port must be 1\.\.65535, got 70000"),
    ("0", r"port must be 1\.\.65535, got 0"),
    ("127.0.0.1:http", r"port must be a number 1\.\.65535, got 'http'"),
])
def test_bad_addresses_are_one_clear_error_naming_the_option(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message) as err:
        parse_live_address(text)
    assert str(err.value).startswith("--live ") and "\n" not in str(err.value)


def test_the_default_and_the_urls() -> None:
    assert LIVE_DEFAULT == DEFAULT_LIVE == "127.0.0.1:8765"  # --help's copy of it is the same
    assert parse_live_address(DEFAULT_LIVE).url == "ws://127.0.0.1:8765"
    assert LiveAddress("0.0.0.0", 9000).url == "ws://127.0.0.1:9000"  # a wildcard is opened on loopback here
    assert LiveAddress("::1", 9000).url == "ws://[::1]:9000" and str(LiveAddress("::1", 9000)) == "[::1]:9000"


def test_only_loopback_goes_without_a_warning() -> None:
    for host in ("127.0.0.1", "127.8.0.1", "::1", "localhost"):
        assert is_loopback(host) and exposure_warning(LiveAddress(host, 8765)) is None
    for host in ("0.0.0.0", "192.168.1.20", "::", "gcs.local"):
        warning = exposure_warning(LiveAddress(host, 8765))
        assert warning is not None and "no authentication" in warning, host


# ---- the image rate cap --------------------------------------------------------------------------
def test_a_30_fps_camera_capped_at_10_hz_gives_10_hz() -> None:
    cap = RateCap(10.0)
    allowed = [k for k in range(300) if cap.allow(k / 30.0)]  # 10 s of frames
    assert len(allowed) == 100
    assert set(np.diff(allowed)) == {3}  # every third frame, evenly


def test_jittery_frames_keep_the_average_and_never_exceed_the_cap() -> None:
    rng = np.random.default_rng(0)
    times = np.cumsum(rng.uniform(0.02, 0.047, size=3000))  # ~30 fps with jitter, ~100 s
    cap = RateCap(10.0)
    passed = np.array([t for t in times if cap.allow(float(t))])
    assert len(passed) == pytest.approx(10.0 * (times[-1] - times[0]), rel=0.02)
    window = np.searchsorted(passed, passed + 1.0) - np.arange(len(passed))
    assert window.max() <= 11  # never more than the cap in any second (one frame of slack at the edge)


def test_a_stall_releases_no_burst() -> None:
    cap = RateCap(10.0)
    assert cap.allow(0.0)
    after_stall = [t for t in np.arange(5.0, 5.5, 1 / 30) if cap.allow(float(t))]
    assert len(after_stall) == 5  # 0.5 s at 10 Hz, not the 50 missed during the stall


@pytest.mark.parametrize("hz", [0.0, -1.0, math.inf, math.nan])
def test_a_cap_must_be_a_positive_rate(hz: float) -> None:
    with pytest.raises(ValueError, match="rate cap"):
        RateCap(hz)
    with pytest.raises(ValueError, match="rate cap"):
        LiveConfig(image_hz=hz)


# ---- the drop policy -----------------------------------------------------------------------------
def test_a_full_queue_drops_its_oldest_and_counts_it_per_topic() -> None:
    q: DropQueue[int] = DropQueue(3)
    for i, key in enumerate(["depth", "depth", "odom", "depth", "odom"]):  # nobody consumes: put never waits
        assert q.put(key, i)
    assert len(q) == 3
    assert q.stats.dropped == {"depth": 2} and q.stats.accepted == 5 and q.stats.high_water == 3
    assert [q.get(0.0) for _ in range(3)] == [("odom", 2), ("depth", 3), ("odom", 4)]  # newest kept, in order
    assert q.get(0.0) is None


def test_closing_refuses_new_items_and_hands_out_the_rest() -> None:
    q: DropQueue[str] = DropQueue(4)
    q.put("a", "x")
    q.close()
    assert not q.put("a", "y")
    assert q.get(1.0) == ("a", "x") and q.get(1.0) is None


def test_a_waiting_consumer_wakes_for_an_item() -> None:
    q: DropQueue[int] = DropQueue(2)
    got: list[object] = []
    consumer = threading.Thread(target=lambda: got.append(q.get(10.0)))
    consumer.start()
    q.put("k", 7)
    consumer.join(10.0)
    assert got == [("k", 7)]
    with pytest.raises(ValueError, match="at least 1"):
        DropQueue(0)


# ---- the schemas ---------------------------------------------------------------------------------
def _one_of_each(m: FlightMessages) -> dict[str, object]:
    return {
        topics.CAMERA.name: m.camera(b"\xff\xd8jpeg\xff\xd9", 5),
        topics.DEPTH.name: m.depth(np.array([[1.5, np.inf]], dtype=np.float32), 5),
        topics.CMD_VEL.name: m.command(VelocityCommand(1.0, 0.0, 0.0, 30.0), 5),
        topics.ODOMETRY.name: m.odometry((1.0, 2.0, 1.2), (0.5, 0.0, 0.0), 0.3, 0.0, 0.0, 5),
        topics.BATTERY.name: m.battery(16.0, 10.0, 0.5, 5),
        topics.ACTION.name: m.action(Action.LEFT),
        topics.Q_VALUES.name: m.float_array(topics.Q_VALUES, "action", [0.1, 0.2, 0.3]),
        topics.ATTENTION.name: m.float_array(topics.ATTENTION, "window", np.full(10, 0.1)),
        topics.EVENTS.name: m.event("failsafe", "stale frame", {"age_s": 0.4}, None, 5),
        topics.SUPERVISOR_STATE.name: m.supervisor_state("hover"),
        topics.LATENCY.name: m.latency(21.5),
        topics.RANGEFINDER.name: m.rangefinder(1.25, 0.1, 10.0, 5),
    }


def test_every_topic_has_a_builder_and_its_schema_text_decodes_it() -> None:
    """What the server advertises is enough to decode what it sends: a typestore built from the schema text
    alone (no built-in definitions) reads each message back with the values it was built with."""
    humble = get_typestore(Stores.ROS2_HUMBLE)
    built = _one_of_each(FlightMessages(humble))
    assert set(built) == {t.name for t in topics.ALL_TOPICS}
    for topic in topics.ALL_TOPICS:
        text = schema_text(topic.msgtype)
        assert "MSG: " not in text.split("\n", 1)[0]  # the type's own fields come first
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(text, topic.msgtype))
        raw = humble.serialize_cdr(built[topic.name], topic.msgtype)
        back = store.deserialize_cdr(raw, topic.msgtype)
        assert store.serialize_cdr(back, topic.msgtype) == raw, topic.name
    state = get_typestore(Stores.EMPTY)
    state.register(get_types_from_msg(schema_text(topics.LATENCY.msgtype), topics.LATENCY.msgtype))
    assert state.deserialize_cdr(humble.serialize_cdr(built[topics.LATENCY.name], topics.LATENCY.msgtype),
                                 topics.LATENCY.msgtype).data == pytest.approx(21.5)


def test_an_unknown_type_has_no_schema() -> None:
    with pytest.raises(KeyError, match="no message type 'uav_oa/msg/Nope'"):
        schema_text("uav_oa/msg/Nope")


# ---- the command line ----------------------------------------------------------------------------
def test_live_options_on_fly_and_demo() -> None:
    parser = build_parser()
    for command in ("fly", "demo"):
        assert live_config(parser.parse_args([command])) is None
        alone = live_config(parser.parse_args([command, "--live"]))
        assert alone == LiveConfig(address=LiveAddress("127.0.0.1", 8765), image_hz=10.0)
        given = live_config(parser.parse_args([command, "--live", "0.0.0.0:9100", "--live-image-hz", "4"]))
        assert given is not None and given.address == LiveAddress("0.0.0.0", 9100) and given.image_hz == 4.0
    with pytest.raises(ValueError, match="--live-image-hz needs --live"):
        live_config(parser.parse_args(["fly", "--live-image-hz", "4"]))
    with pytest.raises(ValueError, match=r"--live-image-hz must be a number of Hz > 0, got 0\.0"):
        live_config(parser.parse_args(["fly", "--live", "--live-image-hz", "0"]))
    with pytest.raises(ValueError, match=r"--live 'nope': the port must be a number"):
        live_config(parser.parse_args(["demo", "--live", "nope"]))


def test_the_live_stream_loads_no_network_runtime() -> None:
    """``--live`` is on the flight path, which runs without PyTorch: its modules load neither torch nor ONNX."""
    probe = ("import sys, gcs_plugin.live_publisher, gcs_plugin.live_server, gcs_plugin.live_probe; "
             "print([m for m in ('torch', 'onnx', 'onnxruntime', 'numba') if m in sys.modules])")
    done = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]", done.stdout
