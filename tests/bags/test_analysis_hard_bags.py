"""Hard bags: damaged chunks (LZ4, random bytes), honest salvage counts, unreadable vs empty bags, --list vs
--json counts, metadata.yaml that disagrees with the messages, unrelated bags together, bursty poses."""

from __future__ import annotations

import sqlite3
import struct
from pathlib import Path

import analysis_bags as ab
import lz4.frame
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1

from gcs_plugin.analysis.metrics import compute
from gcs_plugin.analysis.series import FlightData

analyze, last_json = ab.analyze, ab.last_json


def big_streams(ros1: bool = True) -> list[ab.Stream]:
    """~5 MB of incompressible camera frames over 10 s (several chunks) and odometry (150 messages)."""
    m = ab.Msgs(ab.ros1_store(), True) if ros1 else ab.Msgs(ab.ros2_store(), False)
    rng = np.random.default_rng(0)
    frames = []
    for i in range(50):
        t = ab.ns(i * 0.2)
        img = m.compressed(t, ab.rgb_frame(i))
        img.data = rng.integers(0, 255, 100_000, dtype=np.uint8)
        frames.append((t, img))
    odom = [(ab.ns(k / 10), m.odometry(ab.ns(k / 10), k / 10)) for k in range(100)]
    return [("/camera/image/compressed", "sensor_msgs/msg/CompressedImage", frames),
            ("/odom", "nav_msgs/msg/Odometry", odom)]


def write_ros1_compressed(path: Path, compression: str | None, streams: list[ab.Stream]) -> Path:
    store = ab.ros1_store()
    writer = Writer1(path)
    if compression is not None:
        writer.set_compression(Writer1.CompressionFormat[compression.upper()])
        if compression == "lz4":  # frames with a content checksum, so damage is detected on reading
            writer.compressor = lambda data: lz4.frame.compress(data, 0, content_checksum=True)
    with writer:
        conns = {t: writer.add_connection(t, mt, typestore=store) for t, mt, _ in streams}
        items = sorted((ts, t, mt, msg) for t, mt, msgs in streams for ts, msg in msgs)
        for ts, t, mt, msg in items:
            writer.write(conns[t], ts, store.serialize_ros1(msg, mt))
    return path


def ros1_chunks(buf: bytes) -> list[tuple[int, int]]:
    """(data start, data length) of the top-level chunk records of a ROS 1 bag."""
    pos, out = len(b"#ROSBAG V2.0\n"), []
    while pos + 4 <= len(buf):
        hlen = struct.unpack_from("<I", buf, pos)[0]
        header = buf[pos + 4 : pos + 4 + hlen]
        dlen = struct.unpack_from("<I", buf, pos + 4 + hlen)[0]
        if b"op=\x05" in header:
            out.append((pos + 8 + hlen, dlen))
        pos += 8 + hlen + dlen
    return out


def damage_chunks(path: Path, which: list[int], size: int = 8192, middle: bool = False) -> None:
    """Random bytes over ``size`` bytes near the start of each chosen chunk's data (over its first records),
    or in its middle."""
    raw = bytearray(path.read_bytes())
    chunks = ros1_chunks(bytes(raw))
    rng = np.random.default_rng(1)
    for k in which:
        start, length = chunks[k]
        n = min(size, length - 64)
        at = start + (length - n) // 2 if middle else start + 16
        raw[at : at + n] = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(raw))


def total_messages(streams: list[ab.Stream]) -> int:
    return sum(len(msgs) for _, _, msgs in streams)


# ---- 1. LZ4 chunk with random bytes ---------------------------------------------------------------------
def test_lz4_chunk_with_random_bytes_is_salvaged_not_a_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = write_ros1_compressed(tmp_path / "lz4.bag", "lz4", big_streams())
    assert len(ros1_chunks(bag.read_bytes())) >= 3
    damage_chunks(bag, [1], middle=True)  # the frame header is intact, its content checksum is not
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    result = last_json(out)
    assert any("contentChecksum_invalid" in s for s in result["skipped"]), result["skipped"]
    assert any("corrupt chunk" in s for s in result["skipped"]), result["skipped"]
    assert 0 < result["camera_frames"] < 50


# ---- 2. salvage counts ------------------------------------------------------------------------------------
def test_salvage_counts_what_it_lost(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    streams = big_streams()
    bag = write_ros1_compressed(tmp_path / "plain.bag", None, streams)
    chunks = ros1_chunks(bag.read_bytes())
    assert len(chunks) >= 3
    damage_chunks(bag, [len(chunks) // 2])
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    result = last_json(out)
    sv = result["salvage"]
    assert sv["expected"] == total_messages(streams) == 150
    assert sv["source_of_expected"] == "ROS 1 chunk infos"
    assert 0 < sv["read"] < sv["expected"] and sv["lost"] == sv["expected"] - sv["read"]
    assert not any("nothing lost" in s for s in result["skipped"]), result["skipped"]
    assert any(f"{sv['read']} of 150 messages read, {sv['lost']} lost" in s for s in result["skipped"])
    rc, out, _ = analyze([str(bag)], capsys)
    assert rc == 0 and f"{sv['read']} of 150 messages read, {sv['lost']} lost" in out
    # a bag cut short has no index: the total is unknown, and said so
    cut = tmp_path / "cut.bag"
    cut.write_bytes(write_ros1_compressed(tmp_path / "full.bag", None, streams).read_bytes()[: 3_000_000])
    rc, out, err = analyze([str(cut), "--json"], capsys)
    assert rc == 0, err
    sv = last_json(out)["salvage"]
    assert sv["expected"] is None and sv["lost"] is None and sv["source_of_expected"] is None and sv["read"] > 0
    assert any("messages read, the total is unknown" in s for s in last_json(out)["skipped"])


# ---- 3. nothing salvaged: unreadable, not empty -------------------------------------------------------------
def test_bag_that_salvages_nothing_is_unreadable_not_empty(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_ros1_compressed(tmp_path / "dead.bag", "bz2", big_streams())
    damage_chunks(bag, list(range(len(ros1_chunks(bag.read_bytes())))))  # every chunk, the index survives
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("uav-oa analyze: error:"), err
    assert "unreadable" in lines[0] and "empty bag" not in lines[0] and "holds no messages" not in lines[0]
    assert "0 of 150 messages read" in lines[0]


# ---- 4. --list and --json agree on counts --------------------------------------------------------------------
def listed_counts(out: str) -> dict[str, int]:
    counts = {}
    for line in out.splitlines()[2:]:
        parts = line.split()
        if parts and parts[0].startswith("/"):
            counts[parts[0]] = int(parts[2])
    return counts


def test_list_and_json_report_the_same_counts_when_metadata_is_stale(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = ab.ros2_bag(tmp_path / "r2")
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as con:  # the messages are gone, metadata.yaml still counts 20
        con.execute("DELETE FROM messages WHERE topic_id = (SELECT id FROM topics WHERE name = '/battery_state')")
    rc, out, err = analyze([str(bag), "--list"], capsys)
    assert rc == 0, err
    listed = listed_counts(out)
    assert "warning: topic /battery_state: metadata.yaml says 20 messages, 0 were read" in out
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    result = last_json(out)
    assert {name: info["count"] for name, info in result["bag_topics"].items()} == listed
    assert listed["/battery_state"] == 0 and listed["/odom"] == 191
    assert result["messages"] == sum(listed.values())
    assert any("/battery_state" in w for w in result["warnings"])


# ---- 5. duration from the messages, not metadata.yaml -----------------------------------------------------------
def test_duration_comes_from_the_messages_when_metadata_disagrees(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = ab.ros2_bag(tmp_path / "r2")
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert text.count("nanoseconds: 19000000000") == 2
    meta.write_text(text.replace("nanoseconds: 19000000000", "nanoseconds: 3600000000000"))  # says 1 hour
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    result = last_json(out)
    assert result["duration_s"] == pytest.approx(19.0, abs=0.01)
    assert any("metadata.yaml says the bag spans 3600.000 s, its messages span 19.000 s" in w
               for w in result["warnings"]), result["warnings"]
    rc, out, _ = analyze([str(bag)], capsys)
    assert rc == 0 and "warning: metadata.yaml says the bag spans 3600.000 s" in out


# ---- 6. unrelated bags given together ------------------------------------------------------------------------------
def odom_streams(t0_s: float, n: int = 50) -> list[ab.Stream]:
    m = ab.Msgs(ab.ros1_store(), True)
    return [("/odom", "nav_msgs/msg/Odometry",
             [(ab.ns(t0_s + k / 10), m.odometry(ab.ns(t0_s + k / 10), k / 10)) for k in range(n)])]


def test_unrelated_bags_far_apart_are_warned_about(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = ab.write_ros1(tmp_path / "a.bag", odom_streams(0.0))
    b = ab.write_ros1(tmp_path / "b.bag", odom_streams(30 * 86400.0))  # a month later
    rc, out, err = analyze([str(a), str(b), "--json"], capsys)
    assert rc == 0, err
    warnings = last_json(out)["warnings"]
    assert len(warnings) == 1 and "30.0 days apart" in warnings[0] and "unrelated" in warnings[0], warnings
    rc, out, _ = analyze([str(a), str(b)], capsys)
    assert rc == 0 and "warning: " in out and "days apart" in out
    # the parts of one recording, back to back: no warning
    c = ab.write_ros1(tmp_path / "c.bag", odom_streams(5.0))
    rc, out, _ = analyze([str(a), str(c), "--json"], capsys)
    assert rc == 0 and last_json(out)["warnings"] == []


# ---- 7. speed over a window, not sample to sample ----------------------------------------------------------------
def test_speed_from_bursty_motion_capture_poses_is_over_a_window() -> None:
    rng = np.random.default_rng(2)
    t_s = np.repeat(np.arange(0.0, 10.0, 0.01), 2)
    t_s[1::2] += 2e-6  # bursts: two samples 2 us apart every 10 ms
    pos = np.stack([t_s * 1.0, np.zeros_like(t_s), np.full_like(t_s, 1.2)], axis=1)  # east at 1 m/s
    pos[:, :2] += rng.normal(0.0, 0.001, (t_s.size, 2))  # 1 mm of mocap noise
    t_ns = np.asarray([ab.ns(t) for t in t_s], np.int64)
    data = FlightData(
        name="mocap", ros_version=1, start_ns=int(t_ns[0]), end_ns=int(t_ns[-1]), kinds={"pose": "/mocap/pose"},
        topic_types={"/mocap/pose": "geometry_msgs/msg/PoseStamped"}, topic_counts={"/mocap/pose": t_s.size},
        position_t=t_ns, position=pos,
    )
    r = compute(data)
    assert r.speed_max_m_s is not None and r.speed_mean_m_s is not None
    assert r.speed_max_m_s < 1.2, r.speed_max_m_s
    assert r.speed_mean_m_s == pytest.approx(1.0, abs=0.02)


def test_salvage_counts_of_mcap_from_its_summary_and_of_a_cut_one_from_metadata_yaml(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = ab.write_ros2(tmp_path / "m", big_streams(ros1=False), "mcap")
    mcap = next(bag.glob("*.mcap"))
    buf = bytearray(mcap.read_bytes())
    chunks, pos = [], 8
    while buf[pos] != 0x02:  # up to the footer
        if buf[pos] == 0x06:
            chunks.append(pos)
        pos += 9 + struct.unpack_from("<Q", buf, pos + 1)[0]
    pos = chunks[1]  # the second chunk (the first holds the channels)
    buf[pos + 9 + 24 : pos + 9 + 28] = struct.pack("<I", 0xDEADBEEF)  # its CRC no longer matches
    mcap.write_bytes(bytes(buf))
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    sv = last_json(out)["salvage"]
    assert sv["expected"] == 150 and sv["source_of_expected"] == "MCAP summary statistics", sv
    assert 0 < sv["read"] < 150 and sv["lost"] == 150 - sv["read"]
    mcap.write_bytes(bytes(buf[: len(buf) // 2]))  # cut: no summary, metadata.yaml still lists the file
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    sv = last_json(out)["salvage"]
    assert sv["expected"] == 150 and sv["source_of_expected"] == "metadata.yaml", sv
    assert 0 < sv["read"] < 150
