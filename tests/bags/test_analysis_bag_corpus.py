"""A corpus of damaged bags, each with its expected outcome: ROS 1 (no, bz2, lz4 chunks), ROS 2 sqlite3 and
MCAP, cut inside a record header, a compressed payload, the index / summary, or with random bytes in chunk
data; a ROS 1 chunk cut in its middle (record by record salvage); MCAP bags with service events."""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import analysis_bags as ab
import lz4.frame
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1

N = 100
"""Odometry messages of every corpus bag (one every 0.1 s)."""
ROS1_MAGIC = b"#ROSBAG V2.0\n"


analyze, last_json = ab.analyze, ab.last_json


def odom_streams(ros1: bool, n: int = N) -> list[ab.Stream]:
    m = ab.Msgs(ab.ros1_store(), True) if ros1 else ab.Msgs(ab.ros2_store(), False)
    return [("/odom", "nav_msgs/msg/Odometry", [(ab.ns(k / 10), m.odometry(ab.ns(k / 10), k / 10)) for k in range(n)])]


def write_ros1(path: Path, compression: str | None, chunk_bytes: int = 4096, n: int = N) -> Path:
    """ROS 1 bag of ``n`` odometry messages in chunks of about ``chunk_bytes`` (lz4 with content checksums)."""
    store = ab.ros1_store()
    writer = Writer1(path)
    writer.chunk_threshold = chunk_bytes
    if compression is not None:
        writer.set_compression(Writer1.CompressionFormat[compression.upper()])
        if compression == "lz4":
            writer.compressor = lambda data: lz4.frame.compress(data, 0, content_checksum=True)
    with writer:
        (topic, msgtype, msgs), = odom_streams(True, n)
        conn = writer.add_connection(topic, msgtype, typestore=store)
        for ts, msg in msgs:
            writer.write(conn, ts, store.serialize_ros1(msg, msgtype))
    return path


# ---- an independent, minimal view of the files' layout (the oracle of the expected counts) -------------------
@dataclass
class Rec:
    op: int
    start: int
    data: int
    end: int


def ros1_records(buf: bytes, pos: int, end: int) -> list[Rec]:
    out = []
    while pos < end:
        hlen = struct.unpack_from("<I", buf, pos)[0]
        header = buf[pos + 4 : pos + 4 + hlen]
        op = header[header.index(b"op=") + 3]
        dlen = struct.unpack_from("<I", buf, pos + 4 + hlen)[0]
        out.append(Rec(op, pos, pos + 8 + hlen, pos + 8 + hlen + dlen))
        pos += 8 + hlen + dlen
    return out


def ros1_chunks(buf: bytes) -> list[Rec]:
    return [r for r in ros1_records(buf, len(ROS1_MAGIC), len(buf)) if r.op == 0x05]


def ros1_chunk_messages(buf: bytes, chunk: Rec) -> list[Rec]:
    """Message records of an uncompressed chunk (offsets in the file)."""
    return [r for r in ros1_records(buf, chunk.data, chunk.end) if r.op == 0x02]


def ros1_counts(path: Path) -> list[int]:
    """Messages per chunk, from an uncompressed copy with the same chunking."""
    buf = path.read_bytes()
    return [len(ros1_chunk_messages(buf, c)) for c in ros1_chunks(buf)]


def mcap_records(buf: bytes) -> list[Rec]:
    pos, out = 8, []
    while pos + 9 <= len(buf) - 8:
        op = buf[pos]
        length = struct.unpack_from("<Q", buf, pos + 1)[0]
        out.append(Rec(op, pos, pos + 9, pos + 9 + length))
        pos += 9 + length
        if op == 0x02:
            break
    return out


def mcap_file(folder: Path) -> Path:
    return next(folder.glob("*.mcap"))


def random_bytes(path: Path, at: int, n: int) -> None:
    raw = bytearray(path.read_bytes())
    raw[at : at + n] = np.random.default_rng(7).integers(0, 256, n, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(raw))


def cut(path: Path, at: int) -> None:
    path.write_bytes(path.read_bytes()[:at])


# ---- the corpus ------------------------------------------------------------------------------------------------
@dataclass
class Case:
    """A damaged (or intact) bag and what ``analyze --json`` must say about it."""

    rc: int
    read: tuple[int, int] | None = None
    """The messages read (inclusive range; equal ends for an exact count); None: no salvage happens."""
    expected: int | None = None
    """The salvage's expected total (None: unknown)."""
    error: str = ""
    """Part of the one error line (rc 2)."""


Build = Callable[[Path], tuple[Path, Case]]


def intact_ros1(compression: str | None) -> Build:
    def build(tmp: Path) -> tuple[Path, Case]:
        return write_ros1(tmp / "b.bag", compression), Case(0)
    return build


def intact_ros2(storage: str) -> Build:
    def build(tmp: Path) -> tuple[Path, Case]:
        return ab.write_ros2(tmp / "r2", odom_streams(False), storage), Case(0)
    return build


def ros1_cut_in_record_header(tmp: Path) -> tuple[Path, Case]:
    bag = write_ros1(tmp / "b.bag", None)
    buf = bag.read_bytes()
    chunks = ros1_chunks(buf)
    counts = [len(ros1_chunk_messages(buf, c)) for c in chunks]
    k = 3
    third = ros1_chunk_messages(buf, chunks[k])[2]
    cut(bag, third.start + 9)  # inside the header of the chunk's third message
    before = sum(counts[:k]) + 2
    return bag, Case(0, (before, before), None)


def ros1_cut_in_compressed_payload(compression: str) -> Build:
    def build(tmp: Path) -> tuple[Path, Case]:
        counts = ros1_counts(write_ros1(tmp / "plain.bag", None))
        bag = write_ros1(tmp / "b.bag", compression)
        chunks = ros1_chunks(bag.read_bytes())
        assert len(chunks) == len(counts)
        k = 3
        cut(bag, chunks[k].data + (chunks[k].end - chunks[k].data) // 2)
        # one compressed block per chunk: nothing of the cut chunk decompresses
        return bag, Case(0, (sum(counts[:k]), sum(counts[:k])), None)
    return build


def ros1_cut_in_index(tmp: Path) -> tuple[Path, Case]:
    bag = write_ros1(tmp / "b.bag", None)
    buf = bag.read_bytes()
    infos = [r for r in ros1_records(buf, len(ROS1_MAGIC), len(buf)) if r.op == 0x06]
    assert len(infos) > 4
    cut(bag, infos[len(infos) // 2].start + 20)  # half the chunk infos are gone: the total is unknown
    return bag, Case(0, (N, N), None)


def ros1_random_bytes_in_chunk(compression: str) -> Build:
    def build(tmp: Path) -> tuple[Path, Case]:
        counts = ros1_counts(write_ros1(tmp / "plain.bag", None))
        bag = write_ros1(tmp / "b.bag", compression)
        chunks = ros1_chunks(bag.read_bytes())
        k = 3
        length = chunks[k].end - chunks[k].data
        random_bytes(bag, chunks[k].data + length // 2, 64)
        # lz4 decodes up to the damage, bz2 checks its block as a whole: records before it may survive
        return bag, Case(0, (N - counts[k], N - 1), N)
    return build


def ros1_cut_in_bag_header(tmp: Path) -> tuple[Path, Case]:
    bag = write_ros1(tmp / "b.bag", None)
    cut(bag, len(ROS1_MAGIC) + 10)
    return bag, Case(2, error="b.bag")


def not_a_bag(tmp: Path) -> tuple[Path, Case]:
    bag = tmp / "noise.bag"
    bag.write_bytes(np.random.default_rng(3).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    return bag, Case(2, error="noise.bag")


def mcap_cut_in_summary(tmp: Path) -> tuple[Path, Case]:
    folder = ab.write_ros2(tmp / "r2", odom_streams(False), "mcap")
    f = mcap_file(folder)
    recs = mcap_records(f.read_bytes())
    data_end = next(r for r in recs if r.op == 0x0F)
    cut(f, data_end.end + 30)  # inside the first summary record
    return folder, Case(0, (N, N), N)  # the total from metadata.yaml


def mcap_cut_in_record_header(tmp: Path) -> tuple[Path, Case]:
    folder = ab.write_ros2(tmp / "r2", odom_streams(False), "mcap")
    f = mcap_file(folder)
    recs = mcap_records(f.read_bytes())
    chunks = [r for r in recs if r.op == 0x06]
    cut(f, chunks[-1].end + 4)  # inside the 9-byte opcode + length of the record after the last chunk
    return folder, Case(0, (N, N), N)


def mcap_cut_in_chunk(tmp: Path) -> tuple[Path, Case]:
    folder = ab.write_ros2(tmp / "r2", odom_streams(False), "mcap")
    f = mcap_file(folder)
    buf = f.read_bytes()
    last = [r for r in mcap_records(buf) if r.op == 0x06][-1]
    slen = struct.unpack_from("<I", buf, last.data + 28)[0]
    assert buf[last.data + 32 : last.data + 32 + slen] == b""  # rosbags writes uncompressed chunks
    at = last.start + (last.end - last.start) // 2
    pos, whole = last.data + 40 + slen, 0
    while pos + 9 <= at:  # the chunk's whole message records before the cut
        end = pos + 9 + struct.unpack_from("<Q", buf, pos + 1)[0]
        whole += buf[pos] == 0x05 and end <= at
        pos = end
    cut(f, at)
    before = N - len(mcap_chunk_messages(buf, last))  # the messages of the chunks before it
    return folder, Case(0, (before + whole, before + whole), N)


def mcap_chunk_messages(buf: bytes, chunk: Rec) -> list[int]:
    slen = struct.unpack_from("<I", buf, chunk.data + 28)[0]
    pos, out = chunk.data + 40 + slen, []
    while pos < chunk.end:
        if buf[pos] == 0x05:
            out.append(pos)
        pos += 9 + struct.unpack_from("<Q", buf, pos + 1)[0]
    return out


def sqlite3_truncated(tmp: Path) -> tuple[Path, Case]:
    folder = ab.write_ros2(tmp / "r2", odom_streams(False), "sqlite3")
    db = next(folder.glob("*.db3"))
    cut(db, 2048)
    return folder, Case(2, error="r2")


CORPUS: dict[str, Build] = {
    "ros1-none-intact": intact_ros1(None),
    "ros1-bz2-intact": intact_ros1("bz2"),
    "ros1-lz4-intact": intact_ros1("lz4"),
    "ros2-sqlite3-intact": intact_ros2("sqlite3"),
    "ros2-mcap-intact": intact_ros2("mcap"),
    "ros1-none-cut-in-record-header": ros1_cut_in_record_header,
    "ros1-bz2-cut-in-compressed-payload": ros1_cut_in_compressed_payload("bz2"),
    "ros1-lz4-cut-in-compressed-payload": ros1_cut_in_compressed_payload("lz4"),
    "ros1-none-cut-in-index": ros1_cut_in_index,
    "ros1-lz4-random-bytes-in-chunk": ros1_random_bytes_in_chunk("lz4"),
    "ros1-bz2-random-bytes-in-chunk": ros1_random_bytes_in_chunk("bz2"),
    "ros1-cut-in-bag-header": ros1_cut_in_bag_header,
    "ros1-not-a-bag": not_a_bag,
    "mcap-cut-in-summary": mcap_cut_in_summary,
    "mcap-cut-in-record-header": mcap_cut_in_record_header,
    "mcap-cut-in-chunk": mcap_cut_in_chunk,
    "sqlite3-truncated": sqlite3_truncated,
}


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_corpus_of_damaged_bags(name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag, case = CORPUS[name](tmp_path)
    rc, out, err = analyze([str(bag), "--json"], capsys)  # an unexpected exception fails the test
    assert "Traceback" not in out + err
    assert rc == case.rc, (rc, err)
    if rc == 2:
        lines = err.strip().splitlines()
        assert out == "" and len(lines) == 1 and lines[0].startswith("uav-oa analyze: error:"), err
        assert case.error in lines[0]
        return
    result = last_json(out)
    sv = result["salvage"]
    if case.read is None:
        assert sv is None, sv
        assert result["bag_topics"]["/odom"]["count"] == N
        return
    assert sv is not None, result["skipped"]
    lo, hi = case.read
    assert lo <= sv["read"] <= hi, (sv, case.read)
    assert result["bag_topics"]["/odom"]["count"] == sv["read"]
    assert sv["expected"] == case.expected, sv
    if case.expected is None:
        assert sv["lost"] is None and sv["source_of_expected"] is None
    else:
        assert sv["lost"] == case.expected - sv["read"]


# ---- 1. a ROS 1 chunk cut in its middle -----------------------------------------------------------------------------
def test_ros1_bag_cut_in_its_only_uncompressed_chunk_keeps_the_whole_records(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = write_ros1(tmp_path / "one.bag", None, chunk_bytes=1 << 20)
    buf = bag.read_bytes()
    (chunk,) = ros1_chunks(buf)
    msgs = ros1_chunk_messages(buf, chunk)
    assert len(msgs) == N
    middle = chunk.data + (chunk.end - chunk.data) // 2
    whole = sum(r.end <= middle for r in msgs)
    assert 0 < whole < N
    cut(bag, middle)
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    result = last_json(out)
    assert result["salvage"]["read"] == whole == result["bag_topics"]["/odom"]["count"]
    assert result["salvage"]["expected"] is None  # the index is gone with the cut
    assert any("cut off with the file" in s for s in result["skipped"]), result["skipped"]
    assert result["path_length_m"] == pytest.approx((whole - 1) / 10, abs=1e-6)


def test_ros1_chunk_with_a_damaged_record_keeps_the_records_before_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = write_ros1(tmp_path / "one.bag", None, chunk_bytes=1 << 20)
    buf = bytearray(bag.read_bytes())
    (chunk,) = ros1_chunks(bytes(buf))
    msgs = ros1_chunk_messages(bytes(buf), chunk)
    buf[msgs[40].start : msgs[40].start + 4] = struct.pack("<I", 0xFFFFFF)  # header length beyond the chunk
    bag.write_bytes(bytes(buf))
    rc, out, err = analyze([str(bag), "--json"], capsys)
    assert rc == 0, err
    sv = last_json(out)["salvage"]
    assert sv["read"] == 40 and sv["expected"] == N and sv["lost"] == N - 40, sv
