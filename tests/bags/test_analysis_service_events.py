"""ROS 2 bags that record service events: ``ros2 bag record`` stores a ``srv/..._Event`` topic's definition
as the service's .srv text (``SRV: pkg/srv/Name``, request ``---`` response), which rosbags' message parser
rejects ("Could not parse"), and AnyReader then refuses the whole bag. analyze skips that topic, says why
under ``skipped`` and reads the rest, in MCAP and in sqlite3 bags alike."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import analysis_bags as ab
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

analyze, last_json = ab.analyze, ab.last_json

SERVICE_TOPIC = "/add_two_ints/_service_event"
SERVICE_TYPE = "example_interfaces/srv/AddTwoInts_Event"
SRV_DEFINITION = "=" * 80 + "\nSRV: example_interfaces/srv/AddTwoInts\nint64 a\nint64 b\n---\nint64 sum\n"
"""The definition ros2 bag record stores for the service event topic: the .srv, not the event message."""
EVENT_MSG = "example_interfaces/msg/AddTwoIntsEvent"
"""The event message under a message name, only to serialize events (rosbags' msg parser would file
``pkg/srv/Name`` as ``pkg/srv/msg/Name``)."""
CALLS = 6
"""Service calls; each is two events (request received, response sent)."""
FLIGHT_TOPICS = ("/odom", "/cmd_vel", "/battery_state")


def event_store() -> Any:
    """A typestore that serializes AddTwoInts events (the CDR layout of the generated ``_Event`` message)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    defs = {
        "example_interfaces/msg/AddTwoIntsRequest": "int64 a\nint64 b\n",
        "example_interfaces/msg/AddTwoIntsResponse": "int64 sum\n",
        EVENT_MSG: (
            "service_msgs/ServiceEventInfo info\n"
            "example_interfaces/AddTwoIntsRequest[<=1] request\n"
            "example_interfaces/AddTwoIntsResponse[<=1] response\n"
        ),
    }
    for name, text in defs.items():
        store.register(get_types_from_msg(text, name))
    return store


def service_events(store: Any) -> list[tuple[int, bytes]]:
    """(log time, CDR) of :data:`CALLS` calls ``a + b``, one a second from t = 1 s."""
    t = store.types
    out = []
    for k in range(CALLS):
        stamp = ab.ns(1.0 + k)
        for seq, (event_type, req, resp) in enumerate(
            [(1, [t["example_interfaces/msg/AddTwoIntsRequest"](a=k, b=2)], []),
             (2, [], [t["example_interfaces/msg/AddTwoIntsResponse"](sum=k + 2)])]
        ):
            info = t["service_msgs/msg/ServiceEventInfo"](
                event_type=event_type,
                stamp=t["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9),
                client_gid=np.full(16, 7, dtype=np.uint8), sequence_number=k,
            )
            event = t[EVENT_MSG](info=info, request=req, response=resp)
            out.append((stamp + seq * 1000, bytes(store.serialize_cdr(event, EVENT_MSG))))
    return out


def service_bag(path: Path, storage: str) -> Path:
    """The known flight's odometry, command and battery topics plus a recorded service's events."""
    streams = [s for s in ab.flight_streams(ab.Msgs(ab.ros2_store(), False), "ros2") if s[0] in FLIGHT_TOPICS]
    store = event_store()
    rihs01 = store.hash_rihs01(EVENT_MSG)

    def record_service(writer: Any) -> None:
        conn = writer.add_connection(SERVICE_TOPIC, SERVICE_TYPE, msgdef=SRV_DEFINITION, rihs01=rihs01)
        for ts, raw in service_events(store):
            writer.write(conn, ts, raw)

    return ab.write_ros2(path, streams, storage, extra=record_service)


def check(result: dict[str, Any]) -> None:
    """The flight's topics counted and used; the service topic listed, counted and skipped with a reason."""
    counts = {name: info["count"] for name, info in result["bag_topics"].items()}
    assert counts == {"/odom": 191, "/cmd_vel": ab.DECISIONS, "/battery_state": 20, SERVICE_TOPIC: 2 * CALLS}
    assert result["topics"] == {"odometry": "/odom", "command": "/cmd_vel", "battery": "/battery_state"}
    assert result["path_length_m"] == pytest.approx(ab.PATH_LENGTH_M, abs=0.05)  # decoded, not just counted
    assert result["commands"] == ab.DECISIONS
    service = [s for s in result["skipped"] if s.startswith(f"topic {SERVICE_TOPIC}:")]
    assert len(service) == 1
    assert f"the definition of {SERVICE_TYPE} stored in the bag does not parse" in service[0]
    assert ".srv" in service[0] and service[0].endswith("; not read")
    assert result["salvage"] is None  # a definition problem, not damage
    assert not any("salvage" in s for s in result["skipped"])


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_service_event_topic_is_skipped_and_the_rest_read(
    storage: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = service_bag(tmp_path / f"svc_{storage}", storage)
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    check(last_json(out))
    assert f"skipped: topic {SERVICE_TOPIC}:" in err


def test_service_event_bag_with_the_uav_oa_command(tmp_path: Path) -> None:
    bag = service_bag(tmp_path / "svc_cli", "mcap")
    script = Path(sys.executable).with_name("uav-oa")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "uav_oa.cli"]
    proc = subprocess.run([*command, "analyze", str(bag), "--json"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    check(json.loads(proc.stdout.strip().splitlines()[-1]))


def test_ros1_topic_whose_definition_does_not_parse_is_skipped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """AnyReader refuses a ROS 1 bag over one connection's definition the same way."""
    store = ab.ros1_store()
    wanted = ("/mavros/local_position/pose", "/mavros/setpoint_velocity/cmd_vel")
    streams = [s for s in ab.flight_streams(ab.Msgs(store, True), "mavros") if s[0] in wanted]
    path = tmp_path / "odd.bag"
    with Writer1(path) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=store) for topic, msgtype, _ in streams}
        odd = writer.add_connection("/odd", "odd_msgs/msg/Odd", msgdef="not ? a definition\n", md5sum="0" * 32)
        writer.write(odd, ab.ns(0.0), b"\x00")
        types = {topic: msgtype for topic, msgtype, _ in streams}
        for ts, topic, msg in ab._ordered(streams):
            writer.write(conns[topic], ts, store.serialize_ros1(msg, types[topic]))
    rc, out, err = analyze([str(path), "--json"], capsys)
    assert rc == 0, err
    result = last_json(out)
    assert {name: info["count"] for name, info in result["bag_topics"].items()} == {
        wanted[0]: 191, wanted[1]: ab.DECISIONS, "/odd": 1}
    assert result["path_length_m"] == pytest.approx(ab.PATH_LENGTH_M, abs=0.05)
    assert any(s.startswith("topic /odd: the definition of odd_msgs/msg/Odd stored in the bag does not parse")
               for s in result["skipped"])


def test_a_topic_whose_definition_does_not_match_its_hash_is_skipped_too(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """AnyReader refuses a whole bag over one hash mismatch as well; only that topic is lost."""
    store = ab.ros2_store()
    msgdef, _ = store.generate_msgdef("geometry_msgs/msg/Twist", ros_version=2)

    def stale_hash(writer: Any) -> None:
        writer.add_connection("/cmd_vel_old", "geometry_msgs/msg/Twist", msgdef=msgdef, rihs01="RIHS01_" + "0" * 64)

    streams = [s for s in ab.flight_streams(ab.Msgs(store, False), "ros2") if s[0] == "/odom"]
    bag = ab.write_ros2(tmp_path / "stale", streams, "sqlite3", extra=stale_hash)
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    result = last_json(out)
    assert result["bag_topics"]["/odom"]["count"] == 191
    assert "topic /cmd_vel_old: the definition of geometry_msgs/msg/Twist stored in the bag does not match its " \
           "hash; not read" in result["skipped"]
