"""The flight recorder: every topic round-trips, the bag is closed on every exit path, a SIGKILL leaves a
readable bag, full queues drop and count, and the write throughput is enough for a flight."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_harness import read_bag
from rosbags.highlevel import AnyReader

from flight.actions import Action, VelocityCommand
from flight.frames import quaternion_from_euler, world_to_body
from gcs_plugin import topics
from gcs_plugin.recorder import BagRecorder, RecorderConfig, RecorderError
from gcs_plugin.ros_messages import command_to_flu, flu_to_command

ROOT = Path(__file__).resolve().parents[2]
T0 = 1_750_000_000_000_000_000


def stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


def record_everything(rec: BagRecorder) -> None:
    rec.record_camera(b"\xff\xd8jpeg-bytes\xff\xd9", T0, log_time_ns=T0 + 1)
    depth = np.array([[1.5, np.inf], [0.25, 3.0]], dtype=np.float32)
    rec.record_depth(depth, T0, log_time_ns=T0 + 2)
    rec.record_command(VelocityCommand(1.0, 0.2, -0.3, 45.0), T0, log_time_ns=T0 + 12_000_000)
    rec.record_odometry((1.0, 2.0, 1.2), (0.0, 1.0, 0.0), math.pi / 2, stamp_ns=T0, log_time_ns=T0 + 3,
                        angular_velocity_flu=(0.0, 0.0, 0.1))
    rec.record_battery(15.8, 12.5, 0.75, T0, log_time_ns=T0 + 4)
    rec.record_action(Action.RIGHT, log_time_ns=T0 + 12_000_000)
    rec.record_q_values([0.1, -0.2, 0.3], log_time_ns=T0 + 12_000_000)
    rec.record_attention(np.linspace(0, 1, 10), log_time_ns=T0 + 12_000_000)
    rec.record_event("failsafe", "stale frame: hover", {"age_s": 0.42}, stamp_ns=T0, log_time_ns=T0 + 5)
    rec.record_supervisor_state("hover", log_time_ns=T0 + 6)
    rec.record_latency(12.5, log_time_ns=T0 + 12_000_000)
    rec.record_rangefinder(1.18, 0.1, 10.0, T0 + 7, log_time_ns=T0 + 7)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_every_topic_round_trips(tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "flight"
    with BagRecorder(bag, RecorderConfig(storage=storage)) as rec:  # type: ignore[arg-type]
        record_everything(rec)
    assert rec.stats.written == 12 and rec.stats.dropped == {}
    assert not list(bag.glob(".open_*"))
    assert (bag / f"flight_0.{'mcap' if storage == 'mcap' else 'db3'}").is_file()
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {t.name: t.msgtype for t in topics.ALL_TOPICS}
    msgs = read_bag(bag)
    (ts, cam), = msgs[topics.CAMERA.name]
    assert (ts, stamp(cam), cam.format, bytes(cam.data)) == (T0 + 1, T0, "jpeg", b"\xff\xd8jpeg-bytes\xff\xd9")
    assert cam.header.frame_id == topics.CAMERA_FRAME
    (_, dep), = msgs[topics.DEPTH.name]
    assert (dep.encoding, dep.height, dep.width, dep.step, dep.is_bigendian) == ("32FC1", 2, 2, 8, 0)
    np.testing.assert_array_equal(np.frombuffer(dep.data.tobytes(), "<f4").reshape(2, 2), [[1.5, np.inf], [0.25, 3.0]])
    (ts, cmd), = msgs[topics.CMD_VEL.name]
    tw = cmd.twist
    # FRD (1, 0.2 right, -0.3 down = up) and +45 deg/s (right) -> FLU (1, -0.2, +0.3), angular.z = -pi/4
    assert (tw.linear.x, tw.linear.y, tw.linear.z) == pytest.approx((1.0, -0.2, 0.3))
    assert tw.angular.z == pytest.approx(-math.pi / 4)
    assert ts - stamp(cmd) == 12_000_000  # the frame -> command latency convention
    (_, odo), = msgs[topics.ODOMETRY.name]
    assert (odo.header.frame_id, odo.child_frame_id) == (topics.ODOM_FRAME, topics.BODY_FRAME)
    p, q = odo.pose.pose.position, odo.pose.pose.orientation
    assert (p.x, p.y, p.z) == pytest.approx((1.0, 2.0, 1.2))
    assert (q.z, q.w) == pytest.approx((math.sin(math.pi / 4), math.cos(math.pi / 4)))
    v = odo.twist.twist.linear  # flying north with yaw = north: body forward
    assert (v.x, v.y, v.z) == pytest.approx((1.0, 0.0, 0.0), abs=1e-9)
    assert odo.twist.twist.angular.z == pytest.approx(0.1)
    (_, bat), = msgs[topics.BATTERY.name]
    assert (bat.voltage, bat.current, bat.percentage) == pytest.approx((15.8, -12.5, 0.75))
    assert bat.power_supply_status == 2  # DISCHARGING
    (_, act), = msgs[topics.ACTION.name]
    assert act.data == int(Action.RIGHT)
    (_, qv), = msgs[topics.Q_VALUES.name]
    np.testing.assert_allclose(qv.data, [0.1, -0.2, 0.3], rtol=1e-6)
    assert (qv.layout.dim[0].label, qv.layout.dim[0].size) == ("action", 3)
    (_, att), = msgs[topics.ATTENTION.name]
    np.testing.assert_allclose(att.data, np.linspace(0, 1, 10), rtol=1e-6)
    (_, ev), = msgs[topics.EVENTS.name]
    status, = ev.status
    assert (status.name, status.message, status.level) == (topics.EVENT_NAME, "stale frame: hover", 2)
    assert [(kv.key, kv.value) for kv in status.values] == [("kind", "failsafe"), ("age_s", "0.42")]
    (ts, state), = msgs[topics.SUPERVISOR_STATE.name]
    assert (ts, state.data) == (T0 + 6, "hover")
    (_, latency), = msgs[topics.LATENCY.name]
    assert latency.data == pytest.approx(12.5)
    (ts, rng), = msgs[topics.RANGEFINDER.name]
    assert (ts, stamp(rng), rng.header.frame_id) == (T0 + 7, T0 + 7, topics.BODY_FRAME)
    assert (rng.range, rng.min_range, rng.max_range, rng.radiation_type) == pytest.approx((1.18, 0.1, 10.0, 1))


def test_conversions_are_inverse_and_signed_as_documented() -> None:
    cmd = VelocityCommand(0.5, -0.1, 0.2, -45.0)  # LEFT is a negative MAVSDK yaw speed
    vx, vy, vz, wz = command_to_flu(cmd)
    assert wz > 0  # ... and a positive ROS angular.z
    assert tuple(flu_to_command(vx, vy, vz, wz)) == pytest.approx(tuple(cmd))
    q = quaternion_from_euler(0.1, -0.2, 0.7)
    assert sum(c * c for c in q) == pytest.approx(1.0)
    assert world_to_body((1.0, 0.0, 0.0), 0.0, 0.0, math.pi / 2) == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)


def test_segments_are_listed_and_read_together(tmp_path: Path) -> None:
    bag = tmp_path / "seg"
    cfg = RecorderConfig(segment_s=0.15)
    with BagRecorder(bag, cfg) as rec:
        for i in range(40):
            rec.record_action(i % 3, log_time_ns=T0 + i * 10_000_000)
            time.sleep(0.01)
    assert rec.stats.segments >= 2
    files = sorted(p.name for p in bag.glob("seg_*.mcap"))
    assert len(files) == rec.stats.segments
    text = (bag / "metadata.yaml").read_text()
    assert all(f in text for f in files)
    msgs = read_bag(bag)[topics.ACTION.name]
    assert [m.data for _, m in msgs] == [i % 3 for i in range(40)]


def test_a_segment_folder_killed_before_its_file_existed_is_reported_not_lost_silently(tmp_path: Path) -> None:
    from gcs_plugin.analysis.reader import read_bag

    bag = tmp_path / "k"
    with BagRecorder(bag) as rec:
        for i in range(5):
            rec.record_action(i % 3, log_time_ns=T0 + i * 10_000_000)
    (bag / ".open_3").mkdir()  # what a kill between a segment's mkdir and its file leaves
    count, skipped = read_bag([bag], lambda b: (b.reader.message_count, b.finish()))
    assert count == 5
    assert any(".open_3: unfinished segment" in s and "held no data" in s for s in skipped)


def test_full_queue_drops_oldest_or_newest_and_counts(tmp_path: Path) -> None:
    for drop, kept in (("oldest", list(range(6, 10))), ("newest", list(range(4)))):
        bag = tmp_path / drop
        rec = BagRecorder(bag, RecorderConfig(max_queue=4, drop=drop)).open()  # type: ignore[arg-type]
        with rec._cond:  # the writer thread cannot take anything while we hold its lock (re-entrant for us)
            for i in range(10):
                rec.record_q_values([float(i)], log_time_ns=T0 + i)
        stats = rec.close()
        assert stats.dropped == {topics.Q_VALUES.name: 6}
        assert stats.queue_high_water == 4 and stats.written == 4
        assert [int(m.data[0]) for _, m in read_bag(bag)[topics.Q_VALUES.name]] == kept


def test_recording_after_close_is_dropped_and_counted(tmp_path: Path) -> None:
    rec = BagRecorder(tmp_path / "b").open()
    rec.record_action(0)
    rec.close()
    rec.record_action(1)  # a late call from another thread must not crash the flight
    assert rec.stats.dropped == {topics.ACTION.name: 1}
    assert rec.close().written == 1  # idempotent


def test_exception_in_the_with_block_still_closes_the_bag(tmp_path: Path) -> None:
    bag = tmp_path / "crash"
    with pytest.raises(RuntimeError, match="boom"), BagRecorder(bag) as rec:
        rec.record_action(2, log_time_ns=T0)
        raise RuntimeError("boom")
    assert [m.data for _, m in read_bag(bag)[topics.ACTION.name]] == [2]


def test_bad_input_and_existing_bag_are_refused(tmp_path: Path) -> None:
    (tmp_path / "exists").mkdir()
    with pytest.raises(RecorderError, match="exists already"):
        BagRecorder(tmp_path / "exists").open()
    with BagRecorder(tmp_path / "ok") as rec:
        with pytest.raises(ValueError, match="kind"):
            rec.record_event("explosion", "?")
        with pytest.raises(ValueError, match="fraction"):
            rec.record_battery(16.0, 1.0, 75.0)
        with pytest.raises(ValueError, match=r"\(H, W\)"):
            rec.record_depth(np.zeros(3))
    with pytest.raises(ValueError, match="storage"):
        RecorderConfig(storage="rosbag1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="segment_s"):
        RecorderConfig(segment_s=0)


def test_writer_failure_is_raised_by_close_with_its_cause(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rec = BagRecorder(tmp_path / "fail").open()

    def broken(msg: object, msgtype: str) -> bytes:
        raise OSError("disk full")

    monkeypatch.setattr(rec._typestore, "serialize_cdr", broken)
    rec.record_action(0)
    deadline = time.monotonic() + 5
    while rec._error is None and time.monotonic() < deadline:
        time.sleep(0.01)
    rec.record_action(1)  # after the failure: dropped, no exception
    with pytest.raises(RecorderError, match="disk full") as info:
        rec.close()
    assert isinstance(info.value.__cause__, OSError)
    with AnyReader([tmp_path / "fail"]) as reader:  # still a readable (empty) bag
        assert reader.message_count == 0


CHILD = textwrap.dedent(
    """
    import signal, sys, time
    from pathlib import Path
    from gcs_plugin.recorder import BagRecorder, RecorderConfig
    mode = sys.argv[2]
    cfg = RecorderConfig(segment_s=1.0 if mode == "kill" else 0.5, flush_interval_s=0.1,
                         handle_sigterm=(mode == "sigterm"))
    rec = BagRecorder(Path(sys.argv[1]), cfg).open()
    jpeg = bytes(range(256)) * 40
    n = 0
    print("started", flush=True)
    while True:
        now = time.time_ns()
        rec.record_camera(jpeg, now, log_time_ns=now)
        rec.record_odometry((n * 0.01, 0.0, 1.2), (1.0, 0.0, 0.0), 0.0, log_time_ns=now)
        n += 1
        if mode == "exit" and n == 50:
            sys.exit(0)  # no close(): the atexit hook must close the bag
        time.sleep(0.01)
    """
)


def _child(tmp_path: Path, mode: str) -> tuple[subprocess.Popen[bytes], Path]:
    bag = tmp_path / f"child_{mode}"
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    proc = subprocess.Popen([sys.executable, str(script), str(bag), mode], stdout=subprocess.PIPE, cwd=ROOT,
                            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == b"started"
    return proc, bag


def test_sigkill_mid_recording_leaves_a_bag_read_up_to_near_the_kill(tmp_path: Path) -> None:
    from gcs_plugin.analysis.reader import read_bag

    proc, bag = _child(tmp_path, "kill")
    time.sleep(2.5)  # segments roll at ~1 s and ~2 s: the kill lands mid-segment, 0.5 s from either roll
    killed_ns = time.time_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    assert list(bag.glob(".open_*")), "the kill should have interrupted a segment"
    with AnyReader([bag]) as reader:  # plain rosbags, no help from us: the closed segments
        last_plain = reader.end_time
        assert reader.message_count > 50
    assert (killed_ns - last_plain) * 1e-9 < 1.0 + 0.5  # at most one segment (1 s) plus scheduling slack
    # uav-oa analyze salvages the unfinished segment's flushed chunks as well
    last, skipped = read_bag([bag], lambda b: (b.end_ns, b.finish()))
    assert any("unfinished segment" in s for s in skipped)
    assert last >= last_plain
    assert (killed_ns - last) * 1e-9 < 0.1 + 0.4


def test_sigterm_handler_and_atexit_close_the_bag(tmp_path: Path) -> None:
    proc, bag = _child(tmp_path, "sigterm")
    time.sleep(0.8)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 128 + signal.SIGTERM
    assert not list(bag.glob(".open_*"))
    with AnyReader([bag]) as reader:
        assert reader.message_count > 20
    proc, bag = _child(tmp_path, "exit")
    assert proc.wait(timeout=10) == 0
    assert not list(bag.glob(".open_*"))
    assert len(read_bag(bag)[topics.CAMERA.name]) == 50


def test_write_throughput_is_far_above_a_flight(tmp_path: Path) -> None:
    """30 fps of 17 KB JPEGs + 84x84 depth + the small topics is ~300 msgs/s; measure what it sustains."""
    jpeg = bytes(17_000)
    depth = np.ones((84, 84), np.float32)
    n = 400
    cfg = RecorderConfig(max_queue=10 * n, max_queue_bytes=2**30)
    started = time.perf_counter()
    with BagRecorder(tmp_path / "tp", cfg) as rec:
        for i in range(n):
            t = T0 + i * 33_000_000
            rec.record_camera(jpeg, t, log_time_ns=t)
            rec.record_depth(depth, t, log_time_ns=t)
            rec.record_odometry((0, 0, 1), (1, 0, 0), 0.0, log_time_ns=t)
            rec.record_command(VelocityCommand(1, 0, 0, 0), t, log_time_ns=t)
    elapsed = time.perf_counter() - started
    stats = rec.stats
    rate = stats.written / elapsed
    print(f"recorder: {rate:.0f} msgs/s, {stats.payload_bytes / elapsed / 1e6:.1f} MB/s")
    assert stats.written == 4 * n and not stats.dropped
    assert rate > 1000
