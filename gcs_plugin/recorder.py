"""The flight recorder: a ROS 2 bag of every topic of :mod:`gcs_plugin.topics`, written off the flight loop.

:class:`BagRecorder` is a context manager. Each ``record_*`` call builds a standard ROS 2 message (Humble
definitions, stored in the bag; :mod:`gcs_plugin.ros_messages` builds them) and puts it on a bounded
queue; one background thread serializes and writes with rosbags' :class:`rosbags.rosbag2.Writer`.
A full queue drops the **oldest** queued message by default (the newest data matters most when a flight
ends badly; ``drop="newest"`` keeps the old ones instead); every drop is counted per topic in
:attr:`BagRecorder.stats`. ``record_*`` never blocks on the disk and never raises because of it: a
writer failure is kept and raised by :meth:`close`.

Robustness against a killed process (measured, see ``tests/gcs_plugin/test_recorder.py``): rosbags' MCAP writer
keeps the current chunk in memory and writes the summary, the footer and ``metadata.yaml`` only on close,
so an MCAP file whose writer was killed is unreadable by rosbags (``File end magic is invalid``; without
``metadata.yaml`` the folder is not a bag at all). The sqlite3 writer commits only on close, too. The
recorder therefore writes the bag in **segments**, the standard ROS 2 split-bag layout::

    flight/                        (the bag: open it with AnyReader, ros2 bag, or uav-oa analyze)
      metadata.yaml                lists the closed segments; rewritten atomically after each one
      flight_0.mcap  flight_1.mcap ...   complete, indexed files (or .db3 with storage="sqlite3")
      .open_7/.open_7.mcap         the segment being written (absent after a clean close)

A segment is closed every ``segment_s`` seconds (and at ``segment_bytes``), so after a SIGKILL
``AnyReader`` reads the folder up to at most ``segment_s`` plus the queue before the kill. The open
segment's complete chunks are also flushed every ``flush_interval_s`` (MCAP only), and
``uav-oa analyze`` salvages them (:mod:`bags.salvage`), so it loses only the last
fraction of a second. ``metadata.yaml`` exists from the start (empty), so even a flight killed in its
first segment leaves a readable (empty) bag.

Throughput (measured on this project's 2-core machine, writer thread and producer sharing the cores):
MCAP ~23,000 odometry msgs/s, ~24,000 17 KB JPEG frames/s (~420 MB/s), ~1,600 320x240 32FC1 depth
frames/s (~500 MB/s); sqlite3 about half of that for images. A ``record_*`` call costs ~5 us (JPEG)
to ~30 us (odometry) on the calling thread. A flight (30 fps camera + depth + the small topics, a few
hundred messages/s) uses about 1 % of that; ``tests/gcs_plugin/test_recorder.py`` asserts > 1,000 msgs/s mixed.

Closing: :meth:`close` (idempotent), leaving the ``with`` block (also on an exception), an ``atexit``
hook (``RecorderConfig.close_at_exit``), and optionally a SIGTERM handler that turns SIGTERM into
``SystemExit`` so the normal unwinding closes the bag (``handle_sigterm``; off by default, because
the plugin's own supervisor owns SIGTERM). The writer thread is a daemon thread, so a recorder that was
never closed cannot keep the interpreter alive; ``atexit`` still drains and closes it.

Topics: a topic is in the bag once it has a message (a segment declares only the topics written into
it), so a flight without camera images (true depth) or without Q-values (a baseline) has no such topic.

Time: every message has a *log time* (the bag's timestamp, nanoseconds of ``time.time_ns()``, default:
the time of the ``record_*`` call) and, where the type has a header, a ``header.stamp`` (default: the
log time). Frame receive times from :class:`gcs_plugin.video.FrameSource` are ``time.monotonic()``;
:meth:`BagRecorder.stamp_from_monotonic` maps them onto the bag clock.
"""

from __future__ import annotations

import atexit
import collections
import contextlib
import json
import math
import os
import shutil
import signal
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any, Literal, NamedTuple

import numpy.typing as npt
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import get_typestore
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from flight.actions import Action, VelocityCommand
from gcs_plugin import topics
from gcs_plugin.errors import PluginError
from gcs_plugin.folders import folder_problem
from gcs_plugin.ros_messages import ROS_DISTRO_TYPES, FlightMessages

BAG_VERSION: Literal[9] = 9
"""rosbag2 metadata version written."""


class RecorderError(PluginError):
    """The bag cannot be created, or its writer failed (the cause is chained)."""


@dataclass(frozen=True)
class RecorderConfig:
    """How the flight bag is written."""

    storage: Literal["mcap", "sqlite3"] = "mcap"
    """Storage plugin of the segments: MCAP (default, what Foxglove opens) or sqlite3 (``.db3``)."""
    segment_s: float = 5.0
    """Seconds of recording per segment: the most a SIGKILL can cost a reader of the folder."""
    segment_bytes: int = 256 * 2**20
    """A segment is also closed once this many payload bytes went into it."""
    flush_interval_s: float = 0.5
    """MCAP: close the current chunk and flush the open segment this often (salvageable after a kill)."""
    max_queue: int = 4096
    """Most messages waiting for the writer thread."""
    max_queue_bytes: int = 128 * 2**20
    """Most payload bytes waiting for the writer thread (images dominate)."""
    drop: Literal["oldest", "newest"] = "oldest"
    """What a full queue drops: the oldest queued message (default) or the one being recorded."""
    fsync: bool = False
    """``os.fsync`` each closed segment and ``metadata.yaml`` (survives power loss; costs latency)."""
    close_at_exit: bool = True
    """Register an ``atexit`` hook that closes the bag."""
    handle_sigterm: bool = False
    """Install a SIGTERM handler (main thread only) that raises ``SystemExit`` so the bag gets closed."""

    def __post_init__(self) -> None:
        if self.storage not in ("mcap", "sqlite3"):
            raise ValueError(f"RecorderConfig.storage must be 'mcap' or 'sqlite3', got {self.storage!r}")
        if self.drop not in ("oldest", "newest"):
            raise ValueError(f"RecorderConfig.drop must be 'oldest' or 'newest', got {self.drop!r}")
        for name in ("segment_s", "flush_interval_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"RecorderConfig.{name} must be a finite number > 0, got {value!r}")
        for name in ("segment_bytes", "max_queue", "max_queue_bytes"):
            if getattr(self, name) < 1:
                raise ValueError(f"RecorderConfig.{name} must be >= 1, got {getattr(self, name)!r}")


class RecorderStats(NamedTuple):
    """What the recorder did so far."""

    recorded: int
    """Messages accepted by ``record_*``."""
    written: int
    """Messages written to segments."""
    dropped: dict[str, int]
    """Messages dropped per topic (full queue, or recorded after close)."""
    queue_high_water: int
    """Largest queue length seen."""
    segments: int
    """Closed segments."""
    payload_bytes: int
    """Serialized bytes written."""


class _Item(NamedTuple):
    topic: topics.Topic
    log_time_ns: int
    msg: Any
    size: int


# ---- the recorder --------------------------------------------------------------------------------
class BagRecorder:
    """Records one flight into a segmented ROS 2 bag folder ``path`` (which must not exist yet).

    Use as ``with BagRecorder(path) as rec: rec.record_camera(jpeg, stamp_ns)``. Every ``record_*``
    method is thread-safe and returns at once.
    """

    def __init__(self, path: Path | str, config: RecorderConfig | None = None) -> None:
        self.path = Path(path)
        self.config = config or RecorderConfig()
        self._typestore = get_typestore(ROS_DISTRO_TYPES)
        self._messages = FlightMessages(self._typestore)
        self._cond = threading.Condition()
        self._queue: collections.deque[_Item] = collections.deque()
        self._queue_bytes = 0
        self._closing = False
        self._closed = False
        self._opened = False
        self._error: BaseException | None = None
        self._recorded = 0
        self._written = 0
        self._payload = 0
        self._high_water = 0
        self._dropped: dict[str, int] = {}
        self._segments: list[dict[str, Any]] = []
        self._topic_meta: dict[str, dict[str, Any]] = {}
        self._topic_counts: dict[str, int] = {}
        self._thread: threading.Thread | None = None
        self._old_sigterm: Any = None
        self._mono_offset_ns = time.time_ns() - time.monotonic_ns()

    # -- lifecycle ---------------------------------------------------------------------------------
    @staticmethod
    def check_path(path: Path) -> None:
        """RecorderError unless :meth:`open` could create the bag folder ``path``; creates nothing, so a
        flight can refuse a bad ``--bag`` before it starts and still make the folder only when it connects."""
        if path.exists():
            raise RecorderError(f"{path} exists already: a bag is never overwritten")
        problem = folder_problem(path)
        if problem is not None:
            raise RecorderError(f"cannot create the bag folder {path}: {problem}")

    def open(self) -> BagRecorder:
        """Create the bag folder and start the writer thread; fails whole (nothing left behind)."""
        if self._opened:
            raise RecorderError(f"bag recorder {self.path} is already open")
        try:
            self.path.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise RecorderError(f"{self.path} exists already: a bag is never overwritten") from None
        except OSError as err:
            raise RecorderError(f"cannot create the bag folder {self.path}: {err}") from err
        try:
            self._write_metadata()
        except OSError as err:
            shutil.rmtree(self.path, ignore_errors=True)
            raise RecorderError(f"cannot write {self.path / 'metadata.yaml'}: {err}") from err
        self._opened = True
        self._thread = threading.Thread(target=self._run, name=f"bag-recorder:{self.path.name}", daemon=True)
        self._thread.start()
        if self.config.close_at_exit:
            atexit.register(self._close_quietly)
        if self.config.handle_sigterm and threading.current_thread() is threading.main_thread():
            self._old_sigterm = signal.signal(signal.SIGTERM, self._on_sigterm)
        return self

    def close(self) -> RecorderStats:
        """Write what is queued, close the segment and ``metadata.yaml``; idempotent.

        Raises :class:`RecorderError` (once) if the writer thread failed; the bag then holds what was
        written before the failure.
        """
        if not self._opened or self._closed:
            return self.stats
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join()
        self._closed = True
        if self.config.close_at_exit:
            atexit.unregister(self._close_quietly)
        if self._old_sigterm is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._old_sigterm)
            self._old_sigterm = None
        if self._error is not None:
            err, self._error = self._error, None
            raise RecorderError(f"bag {self.path}: writing failed: {err}") from err
        return self.stats

    def __enter__(self) -> BagRecorder:
        return self.open()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            with contextlib.suppress(RecorderError):  # never mask the flight's own exception
                self.close()

    def _close_quietly(self) -> None:
        with contextlib.suppress(Exception):
            self.close()

    def _on_sigterm(self, signum: int, frame: FrameType | None) -> None:
        previous = self._old_sigterm
        if callable(previous):
            previous(signum, frame)
            return
        raise SystemExit(128 + signum)

    @property
    def stats(self) -> RecorderStats:
        """Counters so far (see :class:`RecorderStats`)."""
        with self._cond:
            return RecorderStats(
                self._recorded, self._written, dict(self._dropped), self._high_water, len(self._segments),
                self._payload,
            )

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    def stamp_from_monotonic(self, t_monotonic_s: float) -> int:
        """A ``time.monotonic()`` time (e.g. :attr:`gcs_plugin.video.Frame.receive_time`) as bag time, ns."""
        return round(t_monotonic_s * 1e9) + self._mono_offset_ns

    # -- record_* ----------------------------------------------------------------------------------
    def record_camera(
        self, jpeg: bytes, stamp_ns: int | None = None, *, log_time_ns: int | None = None, fmt: str = "jpeg"
    ) -> None:
        """A camera frame, already compressed (``fmt``: ``jpeg`` or ``png``), stamped with its receive time."""
        log = self._log_time(log_time_ns)
        msg = self._messages.camera(jpeg, self._stamp(stamp_ns, log), fmt)
        self._put(topics.CAMERA, log, msg, int(msg.data.size))

    def record_depth(
        self, depth_m: npt.ArrayLike, stamp_ns: int | None = None, *, log_time_ns: int | None = None,
        encoding: Literal["32FC1", "16UC1"] = "32FC1",
    ) -> None:
        """A (H, W) depth image in metres, little-endian: ``32FC1`` metres (``inf`` = no return) or, at half
        the bytes, ``16UC1`` millimetres (REP 118: 0 = no return; 1 mm steps, at most 65.5 m)."""
        log = self._log_time(log_time_ns)
        msg = self._messages.depth(depth_m, self._stamp(stamp_ns, log), encoding)
        self._put(topics.DEPTH, log, msg, int(msg.data.size))

    def record_command(
        self, command: VelocityCommand, frame_stamp_ns: int | None = None, *, log_time_ns: int | None = None
    ) -> None:
        """The command actually sent, as FLU ``TwistStamped`` (see :mod:`gcs_plugin.topics`).

        ``frame_stamp_ns`` is the receive time of the frame the decision was made on; the log time is
        the send time, so their difference is the frame -> command latency.
        """
        log = self._log_time(log_time_ns)
        self._put(topics.CMD_VEL, log, self._messages.command(command, self._stamp(frame_stamp_ns, log)), 64)

    def record_odometry(
        self,
        position_enu: Sequence[float],
        velocity_enu: Sequence[float],
        yaw_rad: float,
        roll_rad: float = 0.0,
        pitch_rad: float = 0.0,
        stamp_ns: int | None = None,
        *,
        angular_velocity_flu: Sequence[float] | None = None,
        log_time_ns: int | None = None,
    ) -> None:
        """Telemetry as ``nav_msgs/Odometry``: pose in ``odom`` (ENU), twist in ``base_link`` (FLU).

        ``velocity_enu`` is the world-frame velocity (m/s); it is rotated into the body frame, as the
        Odometry message defines its twist in ``child_frame_id``. Yaw is ENU (counter-clockwise from
        east); ``angular_velocity_flu`` (rad/s) is optional (zeros).
        """
        log = self._log_time(log_time_ns)
        msg = self._messages.odometry(
            position_enu, velocity_enu, yaw_rad, roll_rad, pitch_rad, self._stamp(stamp_ns, log), angular_velocity_flu
        )
        self._put(topics.ODOMETRY, log, msg, 700)

    def record_battery(
        self,
        voltage_v: float,
        discharge_current_a: float,
        remaining: float = math.nan,
        stamp_ns: int | None = None,
        *,
        log_time_ns: int | None = None,
    ) -> None:
        """Battery state. ``discharge_current_a`` is positive while discharging (as MAVLink reports it);
        it is stored with the ROS sign (``current = -discharge_current_a``). ``remaining`` is 0..1 (NaN:
        unknown) and goes to ``percentage``. NaN voltage or current means "not measured"."""
        log = self._log_time(log_time_ns)
        msg = self._messages.battery(voltage_v, discharge_current_a, remaining, self._stamp(stamp_ns, log))
        self._put(topics.BATTERY, log, msg, 120)

    def record_rangefinder(
        self, distance_m: float, min_m: float, max_m: float, stamp_ns: int | None = None, *,
        log_time_ns: int | None = None,
    ) -> None:
        """A downward rangefinder reading (metres, the sensor's range limits), stamped with its receive time."""
        log = self._log_time(log_time_ns)
        self._put(topics.RANGEFINDER, log, self._messages.rangefinder(distance_m, min_m, max_m,
                                                                      self._stamp(stamp_ns, log)), 48)

    def record_action(self, action: Action | int, *, log_time_ns: int | None = None) -> None:
        """The chosen :class:`flight.Action` (its index; ``UInt8`` has no header: the log time is its time)."""
        log = self._log_time(log_time_ns)
        self._put(topics.ACTION, log, self._messages.action(action), 1)

    def record_q_values(self, q_values: Sequence[float] | npt.ArrayLike, *, log_time_ns: int | None = None) -> None:
        """The controller's Q-values (one per action, :class:`flight.Action` order)."""
        self._put_array(topics.Q_VALUES, "action", q_values, log_time_ns)

    def record_attention(self, weights: Sequence[float] | npt.ArrayLike, *, log_time_ns: int | None = None) -> None:
        """DARQN's temporal attention weights over the window (L values, oldest first)."""
        self._put_array(topics.ATTENTION, "window", weights, log_time_ns)

    def record_supervisor_state(self, state: str, *, log_time_ns: int | None = None) -> None:
        """The supervisor's decision (``fly``, ``hover``, ``land``, ``rtl``; ``String``, stamped by its log time)."""
        log = self._log_time(log_time_ns)
        self._put(topics.SUPERVISOR_STATE, log, self._messages.supervisor_state(state), 8)

    def record_latency(self, latency_ms: float, *, log_time_ns: int | None = None) -> None:
        """A decision's frame -> command latency in milliseconds (``Float32``, at the decision's log time)."""
        log = self._log_time(log_time_ns)
        self._put(topics.LATENCY, log, self._messages.latency(latency_ms), 4)

    def record_event(
        self,
        kind: str,
        message: str,
        values: Mapping[str, object] | None = None,
        *,
        level: int | None = None,
        stamp_ns: int | None = None,
        log_time_ns: int | None = None,
    ) -> None:
        """A state change, failsafe, collision, warning or stop (``kind`` in :data:`gcs_plugin.topics.EVENT_KINDS`).

        ``values`` become ``KeyValue`` pairs after ``kind`` (values as ``str``); ``level`` defaults to
        OK for state/stop, WARN for warning, ERROR for failsafe/collision.
        """
        log = self._log_time(log_time_ns)
        msg = self._messages.event(kind, message, values, level, self._stamp(stamp_ns, log))
        self._put(topics.EVENTS, log, msg, 64 + len(message))

    # -- helpers -----------------------------------------------------------------------------------
    @staticmethod
    def _log_time(log_time_ns: int | None) -> int:
        return time.time_ns() if log_time_ns is None else int(log_time_ns)

    @staticmethod
    def _stamp(stamp_ns: int | None, log_ns: int) -> int:
        """A message's ``header.stamp``: the one given, else its log time."""
        return log_ns if stamp_ns is None else int(stamp_ns)

    def _put_array(
        self, topic: topics.Topic, label: str, values: Sequence[float] | npt.ArrayLike, log: int | None
    ) -> None:
        log_ns = self._log_time(log)
        msg = self._messages.float_array(topic, label, values)
        self._put(topic, log_ns, msg, 4 * int(msg.data.size) + 32)

    def _put(self, topic: topics.Topic, log_ns: int, msg: Any, size: int) -> None:
        cfg = self.config
        with self._cond:
            if not self._opened or self._closing or self._error is not None:
                self._dropped[topic.name] = self._dropped.get(topic.name, 0) + 1
                return
            while self._queue and (len(self._queue) >= cfg.max_queue or self._queue_bytes + size > cfg.max_queue_bytes):
                if cfg.drop == "newest":
                    self._dropped[topic.name] = self._dropped.get(topic.name, 0) + 1
                    return
                old = self._queue.popleft()
                self._queue_bytes -= old.size
                self._dropped[old.topic.name] = self._dropped.get(old.topic.name, 0) + 1
            self._queue.append(_Item(topic, log_ns, msg, size))
            self._queue_bytes += size
            self._recorded += 1
            self._high_water = max(self._high_water, len(self._queue))
            self._cond.notify()

    # -- writer thread -----------------------------------------------------------------------------
    def _run(self) -> None:
        seg: _Segment | None = None
        index = 0
        last_flush = time.monotonic()
        try:
            while True:
                with self._cond:
                    if not self._queue and not self._closing:
                        self._cond.wait(timeout=min(self.config.flush_interval_s, 0.25))
                    batch = list(self._queue)
                    self._queue.clear()
                    self._queue_bytes = 0
                    closing = self._closing
                for item in batch:
                    if seg is None:
                        seg = _Segment(self.path, index, self.config.storage, self._typestore)
                        index += 1
                    data = self._typestore.serialize_cdr(item.msg, item.topic.msgtype)
                    seg.write(item.topic, item.log_time_ns, data)
                    with self._cond:
                        self._written += 1
                        self._payload += len(data)
                    if seg.bytes >= self.config.segment_bytes:
                        self._finish(seg)
                        seg = None
                now = time.monotonic()
                if seg is not None and now - seg.opened >= self.config.segment_s:
                    self._finish(seg)
                    seg = None
                elif seg is not None and now - last_flush >= self.config.flush_interval_s:
                    seg.flush()
                    last_flush = now
                if closing:
                    break
            if seg is not None:
                self._finish(seg)
                seg = None
        except BaseException as err:  # kept for close(); the flight goes on without a recorder
            with self._cond:
                self._error = err
                self._queue.clear()
                self._queue_bytes = 0
            if seg is not None:
                seg.abort()

    def _finish(self, seg: _Segment) -> None:
        info = seg.close(self.config.fsync)
        if info is None:
            return
        self._segments.append(info["file"])
        for topic in info["topics"]:
            name = topic["topic_metadata"]["name"]
            self._topic_meta.setdefault(name, topic["topic_metadata"])
            self._topic_counts[name] = self._topic_counts.get(name, 0) + int(topic["message_count"])
        self._write_metadata()

    def _write_metadata(self) -> None:
        """``metadata.yaml`` listing every closed segment, rewritten atomically. Written as JSON, which is YAML
        (every YAML 1.2 reader, rosbags' and ROS 2's, reads it): its C encoder takes ~1 ms for 350 segments
        where ruamel.yaml's pure-Python dump took 180 ms holding the GIL, every 5 s, late in a 30-minute flight
        (the decision latency's p99 grew with the flight's length; docs/performance.md)."""
        files = self._segments
        count = sum(int(f["message_count"]) for f in files)
        start = min((int(f["starting_time"]["nanoseconds_since_epoch"]) for f in files), default=0)
        end = max(
            (int(f["starting_time"]["nanoseconds_since_epoch"]) + int(f["duration"]["nanoseconds"]) for f in files),
            default=0,
        )
        info = {
            "version": BAG_VERSION,
            "storage_identifier": self.config.storage,
            "relative_file_paths": [f["path"] for f in files],
            "duration": {"nanoseconds": max(0, end - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": meta, "message_count": self._topic_counts.get(name, 0)}
                for name, meta in self._topic_meta.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": files,
            "custom_data": {"writer": "uav-oa BagRecorder", "segment_s": str(self.config.segment_s)},
            "ros_distro": "rosbags",
        }
        text = json.dumps({"rosbag2_bagfile_information": info}) + "\n"
        target = self.path / "metadata.yaml"
        tmp = target.with_suffix(".yaml.tmp")
        with tmp.open("w", encoding="utf8") as fh:
            fh.write(text)
            fh.flush()
            if self.config.fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, target)


class _Segment:
    """One rosbags bag in ``bag/.open_<i>/`` while it is written; its storage file moves up on close."""

    def __init__(self, bag: Path, index: int, storage: str, typestore: Typestore) -> None:
        self.bag = bag
        self.index = index
        self.tmpdir = bag / f".open_{index}"
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self.suffix = ".mcap" if storage == "mcap" else ".db3"
        self.writer = Writer(self.tmpdir, version=BAG_VERSION, storage_plugin=plugin)
        try:
            self.writer.open()
        except (WriterError, OSError) as err:
            raise RecorderError(f"cannot open bag segment {self.tmpdir}: {err}") from err
        self.typestore = typestore
        self.connections: dict[str, Any] = {}
        """Topic name -> rosbags connection, added with the topic's first message in this segment."""
        self.opened = time.monotonic()
        self.bytes = 0
        self.count = 0

    def write(self, topic: topics.Topic, log_ns: int, data: bytes | memoryview) -> None:
        connection = self.connections.get(topic.name)
        if connection is None:  # only topics with messages exist: a true-depth flight has no camera topic
            connection = self.writer.add_connection(topic.name, topic.msgtype, typestore=self.typestore)
            self.connections[topic.name] = connection
        self.writer.write(connection, log_ns, data)
        self.bytes += len(data)
        self.count += 1

    def flush(self) -> None:
        """MCAP: end the current chunk and push it to the OS, so a killed recorder leaves it salvageable."""
        storage = self.writer.storage
        close_chunk: Callable[[], None] | None = getattr(storage, "close_chunk", None)
        chunk = getattr(storage, "chunk", None)
        bio = getattr(storage, "bio", None)
        if close_chunk is None or bio is None or chunk is None or not chunk.msgs:
            return
        close_chunk()
        bio.flush()

    def close(self, fsync: bool) -> dict[str, Any] | None:
        """Close; move the storage file to ``bag/<bag>_<i><suffix>``; its metadata, or None if empty."""
        if self.count == 0:
            self.abort()
            return None
        self.writer.close()
        src = self.tmpdir / f"{self.tmpdir.name}{self.suffix}"
        name = f"{self.bag.name}_{self.index}{self.suffix}"
        yaml = YAML(typ="safe")
        meta = yaml.load((self.tmpdir / "metadata.yaml").read_text(encoding="utf8"))["rosbag2_bagfile_information"]
        if fsync:
            with src.open("rb") as fh:
                os.fsync(fh.fileno())
        os.replace(src, self.bag / name)
        shutil.rmtree(self.tmpdir, ignore_errors=True)
        file_info = dict(meta["files"][0])
        file_info["path"] = name
        return {"file": file_info, "topics": meta["topics_with_message_count"]}

    def abort(self) -> None:
        with contextlib.suppress(Exception):
            self.writer.abort()
        shutil.rmtree(self.tmpdir, ignore_errors=True)
