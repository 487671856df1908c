"""Opening bags: topics found by type and name, overrides, and every kind of bad input (a clear error naming
what is wrong, or analysis of what can still be read with a ``skipped`` list)."""

from __future__ import annotations

import sqlite3
import struct
from pathlib import Path
from typing import Any

import analysis_bags as ab
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1

from gcs_plugin import topics
from gcs_plugin.analysis.errors import AnalysisError
from gcs_plugin.analysis.metrics import compute
from gcs_plugin.analysis.reader import FlightBag, assign_kinds, parse_topic_overrides, read_bag
from gcs_plugin.analysis.series import FlightData, load_flight


def flight(paths: list[Path], overrides: dict[str, str] | None = None) -> FlightData:
    return read_bag(paths, lambda bag: load_flight(bag, overrides))


# ---- kinds ------------------------------------------------------------------------------------------
def test_kinds_by_type_and_name() -> None:
    types = {
        "/mavros/local_position/pose": "geometry_msgs/PoseStamped",
        "/mavros/setpoint_position/local": "geometry_msgs/PoseStamped",
        "/mavros/local_position/velocity_local": "geometry_msgs/TwistStamped",
        "/mavros/setpoint_velocity/cmd_vel": "geometry_msgs/TwistStamped",
        "/mavros/altitude": "mavros_msgs/Altitude",
        "/mavros/battery": "sensor_msgs/BatteryState",
        "/camera/color/image_raw": "sensor_msgs/Image",
        "/camera/depth/image_rect_raw": "sensor_msgs/Image",
        "/camera/aligned": "sensor_msgs/Image",
        "/diagnostics": "diagnostic_msgs/DiagnosticArray",
    }
    enc = {"/camera/color/image_raw": "rgb8", "/camera/depth/image_rect_raw": "16UC1", "/camera/aligned": "32FC1"}
    kinds = assign_kinds(types, {}, enc)
    assert kinds == {
        "camera": "/camera/color/image_raw",
        "depth": "/camera/depth/image_rect_raw",  # the name says depth; 32FC1 alone scores lower
        "command": "/mavros/setpoint_velocity/cmd_vel",
        "velocity": "/mavros/local_position/velocity_local",  # a measurement, not a command
        "pose": "/mavros/local_position/pose",  # not the setpoint
        "altitude": "/mavros/altitude",
        "battery": "/mavros/battery",
    }  # /diagnostics is not ours: events only by --topic


def test_a_range_topic_is_the_rangefinder_unless_its_name_faces_elsewhere() -> None:
    down = {"/mavros/rangefinder/rangefinder": "sensor_msgs/Range", "/sonar_front": "sensor_msgs/Range"}
    assert assign_kinds(down, {})["rangefinder"] == "/mavros/rangefinder/rangefinder"
    for other in ("/sonar_front", "/range/left", "/tof_up", "/lidar-rear"):
        assert "rangefinder" not in assign_kinds({other: "sensor_msgs/msg/Range"}, {}), other
    assert assign_kinds({"/lidar_lite": "sensor_msgs/msg/Range"}, {})["rangefinder"] == "/lidar_lite"
    assert assign_kinds({"/sonar_front": "sensor_msgs/Range"}, {}, overrides={"rangefinder": "/sonar_front"}) == {
        "rangefinder": "/sonar_front"}


def test_our_topics_win_over_lookalikes_and_ties_go_to_more_messages() -> None:
    types = {t.name: t.msgtype for t in topics.ALL_TOPICS} | {"/odom": "nav_msgs/msg/Odometry",
                                                               "/cam_a": "sensor_msgs/msg/CompressedImage",
                                                               "/cam_b": "sensor_msgs/msg/CompressedImage"}
    kinds = assign_kinds(types, {"/cam_b": 10, "/cam_a": 5}, {topics.DEPTH.name: "32FC1"})
    assert {k: kinds[k] for k in ("camera", "depth", "command", "odometry", "action", "events")} == {
        "camera": topics.CAMERA.name, "depth": topics.DEPTH.name, "command": topics.CMD_VEL.name,
        "odometry": topics.ODOMETRY.name, "action": topics.ACTION.name, "events": topics.EVENTS.name,
    }
    others = {"/cam_a": "sensor_msgs/msg/CompressedImage", "/cam_b": "sensor_msgs/msg/CompressedImage"}
    assert assign_kinds(others, {"/cam_b": 10, "/cam_a": 5})["camera"] == "/cam_b"


def test_topic_overrides_are_checked() -> None:
    types = {"/x": "geometry_msgs/msg/Twist", "/img": "sensor_msgs/msg/Image"}
    assert assign_kinds(types, {}, {}, {"command": "/x"})["command"] == "/x"
    with pytest.raises(AnalysisError, match=r"has no topic '/nope'"):
        assign_kinds(types, {}, {}, {"command": "/nope"})
    with pytest.raises(AnalysisError, match=r"type sensor_msgs/msg/Image, which analyze cannot use as battery"):
        assign_kinds(types, {}, {}, {"battery": "/img"})
    with pytest.raises(AnalysisError, match="expected KIND=NAME"):
        parse_topic_overrides(["camera"])
    with pytest.raises(AnalysisError, match="unknown kind 'lidar'"):
        parse_topic_overrides(["lidar=/scan"])
    assert parse_topic_overrides(["camera=/a=b"]) == {"camera": "/a=b"}


def test_override_reaches_the_analysis(tmp_path: Path) -> None:
    bag = ab.mavros_bag(tmp_path / "f.bag")
    data = flight([bag], {"command": "/mavros/local_position/velocity_local"})
    assert data.kinds["command"] == "/mavros/local_position/velocity_local"
    assert "velocity" not in data.kinds or data.kinds["velocity"] != data.kinds["command"]


# ---- bad input ----------------------------------------------------------------------------------------
def big_streams(store_ros1: bool = False) -> list[ab.Stream]:
    """~5 MB of camera frames over 10 s (several chunks) and odometry."""
    m = ab.Msgs(ab.ros1_store() if store_ros1 else ab.ros2_store(), store_ros1)
    rng = np.random.default_rng(0)
    frames = []
    for i in range(50):
        t = ab.ns(i * 0.2)
        img = m.compressed(t, ab.rgb_frame(i))
        img.data = rng.integers(0, 255, 100_000, dtype=np.uint8)  # incompressible payload
        frames.append((t, img))
    odom = [(ab.ns(k / 10), m.odometry(ab.ns(k / 10), k / 10)) for k in range(100)]
    return [("/camera/image/compressed", "sensor_msgs/msg/CompressedImage", frames),
            ("/odom", "nav_msgs/msg/Odometry", odom)]


def mcap_chunks(buf: bytes) -> list[int]:
    """Offsets of the top-level chunk records of an MCAP file."""
    pos, out = 8, []
    while pos + 9 <= len(buf):
        op, length = buf[pos], struct.unpack_from("<Q", buf, pos + 1)[0]
        if op == 0x06:
            out.append(pos)
        if op == 0x02:
            break
        pos += 9 + length
    return out


def test_truncated_mcap_file_is_read_up_to_the_cut(tmp_path: Path) -> None:
    src = ab.write_ros2(tmp_path / "b", big_streams(), "mcap") / "b.mcap"
    buf = src.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(buf[: int(len(buf) * 0.7)])
    data = flight([cut])
    assert any("file truncated" in s and "salvaged" in s for s in data.skipped), data.skipped
    assert any("File end magic is invalid" in s for s in data.skipped)
    r = compute(data)
    assert r.camera_frames is not None and 10 < r.camera_frames < 50
    assert r.duration_s is not None and 2.0 < r.duration_s < 9.95


def test_corrupt_mcap_chunk_is_skipped_and_the_rest_read(tmp_path: Path) -> None:
    src = ab.write_ros2(tmp_path / "b", big_streams(), "mcap") / "b.mcap"
    buf = bytearray(src.read_bytes())
    chunks = mcap_chunks(bytes(buf))
    assert len(chunks) >= 4
    body = chunks[1] + 9
    buf[body + 24 : body + 28] = struct.pack("<I", 0xDEADBEEF)  # the chunk's CRC no longer matches its data
    src.write_bytes(bytes(buf))
    data = flight([src.parent])
    assert any("corrupt chunk" in s for s in data.skipped), data.skipped
    frames = data.camera_t.size
    assert 20 < frames < 50  # one chunk's frames lost, the chunks after it read
    assert data.camera_t.max() >= ab.ns(9.6)
    assert data.position_t.size > 50


def ros1_chunk_offsets(buf: bytes) -> list[int]:
    pos, out = len(b"#ROSBAG V2.0\n"), []
    while pos + 4 <= len(buf):
        hlen = struct.unpack_from("<I", buf, pos)[0]
        header = buf[pos + 4 : pos + 4 + hlen]
        dlen = struct.unpack_from("<I", buf, pos + 4 + hlen)[0]
        if b"op=\x05" in header:
            out.append(pos + 8 + hlen)
        pos += 8 + hlen + dlen
    return out


def test_truncated_and_corrupt_ros1_bags(tmp_path: Path) -> None:
    src = ab.write_ros1(tmp_path / "full.bag", big_streams(store_ros1=True))
    buf = src.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(buf[: int(len(buf) * 0.6)])  # `rosbag record` killed: no index
    data = flight([cut])
    assert any("Bag index looks damaged" in s or "not indexed" in s for s in data.skipped), data.skipped
    assert any("salvaged" in s for s in data.skipped)
    assert 10 < data.camera_t.size < 50
    # a bz2 bag with one damaged chunk
    store = ab.ros1_store()
    bz = tmp_path / "bz.bag"
    writer = Writer1(bz)
    writer.set_compression(Writer1.CompressionFormat.BZ2)
    streams = big_streams(store_ros1=True)
    with writer:
        conns = {t: writer.add_connection(t, mt, typestore=store) for t, mt, _ in streams}
        items = sorted((ts, t, mt, msg) for t, mt, msgs in streams for ts, msg in msgs)
        for ts, t, mt, msg in items:
            writer.write(conns[t], ts, store.serialize_ros1(msg, mt))
    raw = bytearray(bz.read_bytes())
    offsets = ros1_chunk_offsets(bytes(raw))
    assert len(offsets) >= 3
    raw[offsets[1] + 100 : offsets[1] + 140] = b"\x00" * 40
    bz.write_bytes(bytes(raw))
    data = flight([bz])
    assert any("corrupt chunk" in s for s in data.skipped), data.skipped
    assert 10 < data.camera_t.size < 50


def test_undefined_message_type_is_skipped_by_name(tmp_path: Path) -> None:
    m = ab.Msgs(ab.ros2_store(), False)
    streams = [
        ("/mavros/altitude", "mavros_msgs/msg/Altitude",
         [(ab.ns(k / 10), m.altitude(ab.ns(k / 10), 1.5)) for k in range(20)]),
        ("/odom", "nav_msgs/msg/Odometry", [(ab.ns(k / 10), m.odometry(ab.ns(k / 10), k / 10)) for k in range(20)]),
    ]
    bag = ab.write_ros2(tmp_path / "undef", streams, "sqlite3")
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as con:
        con.execute("DELETE FROM message_definitions WHERE topic_type = 'mavros_msgs/msg/Altitude'")
    data = flight([bag])
    assert "topic /mavros/altitude: message type mavros_msgs/msg/Altitude has no definition in the bag; not read" \
        in data.skipped
    assert "altitude" not in data.kinds
    assert data.altitude == pytest.approx(np.full(20, 1.2))  # from the odometry instead
    with sqlite3.connect(db) as con:  # no definitions at all (a ROS 2 Foxy-era bag): standard ones assumed
        con.execute("DELETE FROM message_definitions")
    data = flight([bag])
    assert any("no message definitions; standard ROS 2 Humble ones assumed" in s for s in data.skipped)
    assert data.position_t.size == 20


def test_undecodable_messages_are_counted(tmp_path: Path) -> None:
    m = ab.Msgs(ab.ros2_store(), False)
    good = [(ab.ns(k / 10), m.odometry(ab.ns(k / 10), k / 10)) for k in range(10)]

    def garbage(writer: Any) -> None:
        conn = writer.add_connection("/cmd_vel", "geometry_msgs/msg/TwistStamped", typestore=ab.ros2_store())
        writer.write(conn, ab.ns(0.5), b"\x00\x01\x00\x00\x05")

    bag = ab.write_ros2(tmp_path / "bad", [("/odom", "nav_msgs/msg/Odometry", good)], "mcap", extra=garbage)
    data = flight([bag])
    assert "topic /cmd_vel: 1 messages could not be decoded with the stored definition; skipped" in data.skipped
    assert data.position_t.size == 10


def test_empty_bags(tmp_path: Path) -> None:
    for path in (ab.write_ros2(tmp_path / "e2", [("/odom", "nav_msgs/msg/Odometry", [])], "mcap"),
                 ab.write_ros1(tmp_path / "e1.bag", [("/odom", "nav_msgs/msg/Odometry", [])])):
        data = flight([path])
        assert data.start_ns is None
        assert any("holds no messages" in s for s in data.skipped)
    (tmp_path / "zero.mcap").write_bytes(b"")
    with pytest.raises(AnalysisError, match=r"zero.mcap.*seems to be empty"):
        flight([tmp_path / "zero.mcap"])


def test_no_image_topics_still_analyses_the_rest(tmp_path: Path) -> None:
    m = ab.Msgs(ab.ros2_store(), False)
    odom = [(ab.ns(k / 10), m.odometry(ab.ns(k / 10), k / 10)) for k in range(0, 101)]
    bag = ab.write_ros2(tmp_path / "noimg", [("/odom", "nav_msgs/msg/Odometry", odom)], "sqlite3")
    data = flight([bag])
    assert "camera" not in data.kinds and "depth" not in data.kinds
    assert compute(data).path_length_m == pytest.approx(10.0)


def test_paths_that_are_not_bags(tmp_path: Path) -> None:
    with pytest.raises(AnalysisError, match="no such file or folder"):
        FlightBag([tmp_path / "missing.bag"])
    (tmp_path / "notes.txt").write_text("hi")
    with pytest.raises(AnalysisError, match=r"notes.txt: not a bag"):
        FlightBag([tmp_path / "notes.txt"])
    (tmp_path / "folder").mkdir()
    with pytest.raises(AnalysisError, match=r"folder without metadata\.yaml"):
        FlightBag([tmp_path / "folder"])
    one = ab.write_ros1(tmp_path / "a.bag", [("/odom", "nav_msgs/msg/Odometry", [])])
    two = ab.write_ros2(tmp_path / "b", [("/odom", "nav_msgs/msg/Odometry", [])], "mcap")
    with pytest.raises(AnalysisError, match="ROS 1 and ROS 2"):
        FlightBag([one, two])
    (tmp_path / "junk.bag").write_bytes(b"not a bag at all" * 10)
    with pytest.raises(AnalysisError, match=r"junk\.bag"):
        flight([tmp_path / "junk.bag"])


def test_split_ros1_bags_are_one_recording(tmp_path: Path) -> None:
    streams = ab.flight_streams(ab.Msgs(ab.ros1_store(), True), "mavros")
    half = ab.ns(9.55)
    first = [(t, mt, [x for x in msgs if x[0] < half]) for t, mt, msgs in streams]
    second = [(t, mt, [x for x in msgs if x[0] >= half]) for t, mt, msgs in streams]
    a = ab.write_ros1(tmp_path / "f_0.bag", first)
    b = ab.write_ros1(tmp_path / "f_1.bag", second)
    assert compute(flight([a, b])).path_length_m == pytest.approx(ab.PATH_LENGTH_M)
