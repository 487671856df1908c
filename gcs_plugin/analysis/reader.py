"""Open any flight bag and find its topics by message type.

Accepted ``BAG`` paths (no ROS installation needed; rosbags' :class:`~rosbags.highlevel.AnyReader` does
the reading, with the message definitions stored in the bag):

* ROS 1 ``.bag`` files (several files = the split parts of one recording);
* ROS 2 bags: a bag folder (``metadata.yaml`` + ``.db3`` or ``.mcap`` files, also split bags such as
  those of :class:`gcs_plugin.recorder.BagRecorder`), or a single ``.mcap`` or ``.db3`` file.

Several paths are the parts of **one** recording; analyse flights one at a time. Mixing ROS 1 and
ROS 2 parts is refused. To convert between ROS 1 and ROS 2, use ``rosbags-convert`` (it ships with
rosbags: ``rosbags-convert --src flight.bag --dst flight_ros2`` and back with ``--dst flight.bag``);
analysis reads both as they are, so it does not wrap it.

Damaged input: a file that rosbags cannot open or stops reading (truncated MCAP or ROS 1 bag, a corrupt
chunk) is salvaged (:mod:`gcs_plugin.analysis.salvage`) into a temporary copy and read from there; the
unfinished segment a killed recorder leaves (``.open_<i>/``) is salvaged and read too. A bag without
message definitions (e.g. ROS 2 Foxy/Galactic sqlite3) is read with the standard definitions (Humble or
Noetic), and a topic whose type has no definition at all is skipped. AnyReader refuses a whole bag over
one stored definition that does not parse or match its hash (``ros2 bag record`` stores a service event
topic's ``srv/..._Event`` definition as the service's .srv text); such a bag is opened with rosbags'
per-format readers and a typestore built connection by connection, and only the refused topics are
skipped. Everything lost or assumed is one line of :attr:`FlightBag.skipped`; what cannot be read at all
raises :class:`AnalysisError` naming the bag and the problem.

Topic kinds (:data:`KINDS`) are found by message type, then by name (our topics of
:mod:`gcs_plugin.topics` first, then MAVROS names such as ``/mavros/local_position/pose``,
``/mavros/altitude``, ``/mavros/battery``, ``/mavros/setpoint_velocity/cmd_vel``); ``--topic KIND=NAME``
overrides (:func:`assign_kinds`).
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import operator
import re
import sqlite3
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple, NoReturn

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection, MessageDefinition, MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2 import ReaderError as Reader2Error
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from ruamel.yaml import YAML

from gcs_plugin import topics
from gcs_plugin.analysis.errors import AnalysisError
from gcs_plugin.analysis.names import KINDS
from gcs_plugin.analysis.salvage import SalvageResult, salvage

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict
    from rosbags.typesys.store import Typestore

KIND_TYPES: dict[str, tuple[str, ...]] = {
    "camera": ("sensor_msgs/Image", "sensor_msgs/CompressedImage"),
    "depth": ("sensor_msgs/Image",),
    "command": ("geometry_msgs/TwistStamped", "geometry_msgs/Twist"),
    "velocity": ("geometry_msgs/TwistStamped", "geometry_msgs/Twist"),
    "odometry": ("nav_msgs/Odometry",),
    "pose": ("geometry_msgs/PoseStamped", "geometry_msgs/PoseWithCovarianceStamped"),
    "altitude": ("mavros_msgs/Altitude", "std_msgs/Float64", "std_msgs/Float32"),
    "battery": ("sensor_msgs/BatteryState",),
    "action": ("std_msgs/UInt8", "std_msgs/Int8", "std_msgs/Int32", "std_msgs/UInt32"),
    "q_values": ("std_msgs/Float32MultiArray", "std_msgs/Float64MultiArray"),
    "attention": ("std_msgs/Float32MultiArray", "std_msgs/Float64MultiArray"),
    "events": ("diagnostic_msgs/DiagnosticArray",),
    "state": ("mavros_msgs/State",),
}
"""Message types (ROS 1 spelling) each kind accepts."""

OUR_TOPICS = {
    "camera": topics.CAMERA, "depth": topics.DEPTH, "command": topics.CMD_VEL, "odometry": topics.ODOMETRY,
    "battery": topics.BATTERY, "action": topics.ACTION, "q_values": topics.Q_VALUES, "attention": topics.ATTENTION,
    "events": topics.EVENTS,
}
DEPTH_ENCODINGS = frozenset({"32FC1", "16UC1", "mono16", "TYPE_32FC1", "TYPE_16UC1"})
STORAGE_ERRORS: tuple[type[BaseException], ...] = (
    AnyReaderError, Reader1Error, Reader2Error, sqlite3.Error, OSError, ValueError, KeyError, EOFError,
    AssertionError, IndexError,
)
"""What rosbags' storage layer raises on a damaged file (it asserts on some malformed records)."""


def _is_decompression_error(err: BaseException) -> bool:
    """lz4.frame raises a bare RuntimeError (``LZ4F_decompress failed ...``) on a damaged chunk: storage
    damage like the others, but only that RuntimeError (not every one) is treated as such."""
    return isinstance(err, RuntimeError) and "decompress" in str(err).lower()


READ_ERRORS: tuple[type[BaseException], ...] = (*STORAGE_ERRORS, RuntimeError)
"""Caught while reading messages; a RuntimeError other than a decompression error is re-raised."""

APART_NS = 86_400 * 1_000_000_000
"""Parts of one recording more than a day apart are taken for unrelated bags (a warning)."""


def normalize_type(msgtype: str) -> str:
    """``sensor_msgs/msg/Image`` -> ``sensor_msgs/Image`` (ROS 1 spelling, for comparisons)."""
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return f"{parts[0]}/{parts[2]}"
    return msgtype


class TopicSummary(NamedTuple):
    """One topic of a bag, as ``--list`` prints it."""

    name: str
    msgtype: str
    message_count: int
    start_ns: int | None
    end_ns: int | None

    @property
    def rate_hz(self) -> float | None:
        """Mean message rate over the topic's own time span."""
        n = self.message_count
        if n < 2 or self.start_ns is None or self.end_ns is None or self.end_ns <= self.start_ns:
            return None
        return (n - 1) / ((self.end_ns - self.start_ns) * 1e-9)


@dataclass(frozen=True)
class _Source:
    paths: tuple[Path, ...]
    ros_version: int
    partials: tuple[Path, ...]
    """Unfinished recorder segments (``.open_<i>/*.mcap``) to salvage."""
    storage_files: tuple[Path, ...]
    """Every storage file (for salvage)."""
    empty_partials: tuple[Path, ...] = ()
    """Unfinished segment folders without a storage file (killed while a segment was opened or closed)."""


def _resolve(paths: Sequence[Path | str]) -> _Source:
    if not paths:
        raise AnalysisError("no bag given")
    resolved: list[Path] = []
    partials: list[Path] = []
    files: list[Path] = []
    empty: list[Path] = []
    versions: set[int] = set()
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise AnalysisError(f"{path}: no such file or folder")
        if path.is_dir():
            if not (path / "metadata.yaml").is_file():
                found = sorted([*path.glob("*.mcap"), *path.glob("*.db3")])
                if not found:
                    raise AnalysisError(f"{path}: a folder without metadata.yaml or .mcap/.db3 files is not a bag")
                resolved.extend(found)
                files.extend(found)
            else:
                resolved.append(path)
                files.extend(sorted([*path.glob("*.mcap"), *path.glob("*.db3")]))
            partials.extend(sorted(path.glob(".open_*/*.mcap")))
            empty.extend(d for d in sorted(path.glob(".open_*")) if d.is_dir() and not any(d.glob("*.mcap")))
            versions.add(2)
        elif path.suffix == ".bag":
            resolved.append(path)
            files.append(path)
            versions.add(1)
        elif path.suffix in (".mcap", ".db3"):
            resolved.append(path)
            files.append(path)
            versions.add(2)
        else:
            raise AnalysisError(f"{path}: not a bag (expected a .bag, .mcap or .db3 file or a ROS 2 bag folder)")
    if len(versions) > 1:
        raise AnalysisError("cannot read ROS 1 and ROS 2 bags as one recording; convert with rosbags-convert first")
    return _Source(tuple(resolved), versions.pop(), tuple(partials), tuple(files), tuple(empty))


IDL_HEADER = re.compile(r"^={80}\nIDL: [^\n]*\n", re.MULTILINE)
"""rosbag2 stores an IDL type with its dependencies as one text: each IDL after a line of ``=`` and ``IDL: name``."""


def _parse_definition(msgdef: MessageDefinition, msgtype: str) -> Typesdict:
    """The types one connection's stored definition declares (rosbags' public parsers)."""
    if msgdef.format == MessageDefinitionFormat.MSG:
        return get_types_from_msg(msgdef.data, msgtype)
    types: Typesdict = {}
    for idl in IDL_HEADER.split(msgdef.data):
        if idl.strip():
            types.update(get_types_from_idl(idl))
    return types


def _first_line(err: BaseException) -> str:
    """rosbags' parse errors quote the whole definition; its first line is enough for a skipped line."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    return (lines[0].rstrip(":") if lines else type(err).__name__)[:200]


def _unparsable(conn: Connection, err: BaseException) -> str:
    """Why a topic's stored definition is refused, for :attr:`FlightBag.skipped`."""
    why = f"the definition of {conn.msgtype} stored in the bag does not parse (rosbags: {_first_line(err)})"
    if "\nSRV: " in f"\n{conn.msgdef.data}":
        why += ": it is the service's .srv text (ros2 bag record stores that for a service event), not a message"
    return why


class _TopicByTopicReader:
    """A bag read with a typestore built connection by connection (rosbags' per-format readers).

    AnyReader refuses a whole bag when one stored definition does not parse (ROS 2 records a service
    event's ``srv/..._Event`` with the service's .srv text) or does not match its hash; this reader
    leaves such a connection's type out of :attr:`typestore` and says why in :attr:`refused`, so the
    other topics are read. It offers what :class:`FlightBag` uses of an AnyReader.
    """

    def __init__(self, paths: Sequence[Path]) -> None:
        self.paths = list(paths)
        self.is2 = any(p.suffix != ".bag" for p in self.paths)
        self.readers: list[Reader1 | Reader2] = []
        self.connections: list[Connection] = []
        self.typestore: Typestore = get_typestore(Stores.EMPTY)
        self.refused: dict[str, str] = {}
        """Topic -> why its stored definition was not used."""
        self._owned: dict[int, set[int]] = {}
        """Part -> its connections (by id: a connection's ``owner`` is rosbags' inner storage reader)."""
        self._stack = contextlib.ExitStack()

    def open(self) -> None:
        """Open every part and register each connection's definition that parses and matches its hash."""
        for path in self.paths:
            reader: Reader1 | Reader2 = Reader2(path) if self.is2 else Reader1(path)
            self._stack.enter_context(reader)
            self.readers.append(reader)
            self._owned[id(reader)] = {id(conn) for conn in reader.connections}
        self.connections = [conn for reader in self.readers for conn in reader.connections]
        for conn in self.connections:
            if conn.msgdef.format != MessageDefinitionFormat.NONE:
                self._define(conn)

    def _define(self, conn: Connection) -> None:
        try:
            types = _parse_definition(conn.msgdef, conn.msgtype)
            alone = get_typestore(Stores.EMPTY)
            alone.register(types)
        except Exception as err:  # rosbags' parsers raise more than TypesysError on bad text: refuse this topic
            self.refused.setdefault(conn.topic, _unparsable(conn, err))
            return
        if conn.digest and self._digest(alone, conn.msgtype) != conn.digest:
            self.refused.setdefault(
                conn.topic, f"the definition of {conn.msgtype} stored in the bag does not match its hash")
            return
        try:
            self.typestore.register(types)
        except Exception as err:  # the same type defined differently by an earlier connection
            self.refused.setdefault(
                conn.topic, f"the definition of {conn.msgtype} stored in the bag conflicts with another topic's "
                            f"(rosbags: {_first_line(err)})")

    def _digest(self, store: Typestore, msgtype: str) -> str | None:
        """The hash the bag stores for a type: RIHS01 (ROS 2) or the MD5 sum (ROS 1)."""
        try:
            return store.hash_rihs01(msgtype) if self.is2 else store.generate_msgdef(msgtype)[1]
        except Exception:  # a definition that lacks a dependency cannot be hashed: it does not match
            return None

    @property
    def message_count(self) -> int:
        return sum(r.message_count for r in self.readers)

    @property
    def start_time(self) -> int:
        return min(r.start_time for r in self.readers)

    @property
    def end_time(self) -> int:
        return max(r.end_time for r in self.readers)

    def messages(self, connections: Sequence[Connection] = ()) -> Iterator[tuple[Connection, int, bytes]]:
        """``(connection, log time, raw)`` of ``connections`` (all when empty) across the parts, in time order."""
        chosen = list(connections) or self.connections
        streams = [
            reader.messages(connections=mine)
            for reader in self.readers
            if (mine := [c for c in chosen if id(c) in self._owned[id(reader)]])
        ]
        return heapq.merge(*streams, key=operator.itemgetter(1))

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        if self.is2:
            return self.typestore.deserialize_cdr(raw, msgtype)
        return self.typestore.deserialize_ros1(raw, msgtype)

    def close(self) -> None:
        """Close every part; idempotent."""
        self._stack.close()
        self.readers.clear()
        self._owned.clear()


BagReader = AnyReader | _TopicByTopicReader
"""What :class:`FlightBag` reads through."""


class _SalvageRetryError(Exception):
    """A storage error while reading: the bag is to be reopened from salvaged copies."""

    def __init__(self, err: BaseException) -> None:
        super().__init__(str(err))
        self.err = err


class FlightBag:
    """One recording, opened for analysis (a context manager).

    ``salvage_all=True`` reads every MCAP / ROS 1 storage file through :mod:`~.salvage` (used after a
    storage error). Use :func:`read_bag` to get the retry on damage for free.
    """

    def __init__(self, paths: Sequence[Path | str], *, salvage_all: bool = False, reason: str = "") -> None:
        self.source = _resolve(paths)
        self.name = ", ".join(str(p) for p in paths)
        self.salvage_all = salvage_all
        self.reason = reason
        """Why the bag is read from salvaged copies (rosbags' own error)."""
        self.skipped: list[str] = []
        self.warnings: list[str] = []
        """Doubts about the input that do not lose data (metadata vs messages, unrelated bags)."""
        self._reader: BagReader | None = None
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self._unread: set[str] = set()
        """Topics without a usable definition (not read)."""
        self._refused: dict[str, str] = {}
        """Topic -> why its stored definition was refused (read topic by topic, see :meth:`_by_topic`)."""
        self._bad_messages: dict[str, int] = {}
        self._scan: dict[str, tuple[int, int, int]] | None = None
        self.salvage_counts: dict[str, Any] | None = None
        """``{read, expected, lost, source_of_expected}`` over the salvaged files; None when nothing was salvaged."""

    @property
    def ros_version(self) -> int:
        """1 or 2."""
        return self.source.ros_version

    # -- opening -----------------------------------------------------------------------------------
    def open(self) -> FlightBag:
        """Open (all or nothing); raises :class:`AnalysisError` naming the bag and what is wrong."""
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        return self

    def _tmpdir(self) -> Path:
        if self._tmp is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="uav-oa-salvage-")
        return Path(self._tmp.name)

    def _salvaged(self, file: Path, why: str) -> Path | None:
        dst = self._tmpdir() / f"{len(list(self._tmpdir().iterdir()))}"
        dst.mkdir()
        try:
            result = salvage(file, dst)
        except Exception as err:  # best effort: whatever stops a salvage, the file is reported as lost
            self.skipped.append(f"{file}: {why}; salvage failed: {err}")
            return None
        if result.expected is None:
            result.expected = _metadata_count(file)
            result.expected_source = None if result.expected is None else "metadata.yaml"
        problems = "".join(f"; {p}" for p in result.problems)
        self.skipped.append(f"{file}: {why}; salvaged: {result.counts_text()}{problems}")
        self._count_salvage(result)
        return result.output

    def _count_salvage(self, result: SalvageResult) -> None:
        """Add one salvaged file to :attr:`salvage_counts` (the total stays unknown if one file's is)."""
        info = self.salvage_counts or {"read": 0, "expected": 0, "lost": 0, "source_of_expected": None}
        info["read"] += result.messages
        if info["expected"] is None or result.expected is None:
            info["expected"] = info["lost"] = None
        else:
            info["expected"] += result.expected
            info["lost"] = max(info["expected"] - info["read"], 0)
            sources = {s for s in (info["source_of_expected"], result.expected_source) if s}
            info["source_of_expected"] = ", ".join(sorted(sources)) or None
        if info["expected"] is None:
            info["source_of_expected"] = None
        self.salvage_counts = info

    def _open(self) -> None:
        paths: list[Path] = list(self.source.paths)
        if self.salvage_all:
            paths = []
            for file in self.source.storage_files:
                if file.suffix == ".db3":
                    paths.append(file)
                    continue
                out = self._salvaged(file, f"unreadable by rosbags ({self.reason})" if self.reason else "unreadable")
                if out is not None:
                    paths.append(out)
            if not paths:
                raise AnalysisError(f"{self.name}: nothing could be read or salvaged: " + "; ".join(self.skipped))
            self.skipped.append(f"{self.name}: read from salvaged copies")
        for partial in self.source.partials:
            out = self._salvaged(partial, "unfinished segment (the recorder was killed)")
            if out is not None:
                paths.append(out)
        for folder in self.source.empty_partials:
            self.skipped.append(f"{folder}: unfinished segment (the recorder was killed) held no data")
        info = self.salvage_counts
        only_salvaged = self.salvage_all and not any(f.suffix == ".db3" for f in self.source.storage_files)
        if only_salvaged and info is not None and info["read"] == 0:  # damaged, not empty: say so
            details = "; ".join(line for line in self.skipped if not line.endswith("read from salvaged copies"))
            raise AnalysisError(f"{self.name}: unreadable (damaged, not empty): no message could be salvaged: "
                                f"{details}")
        self._reader = self._any_reader(paths)
        self._check_apart()
        if self._reader.message_count == 0 and not any(c.msgcount for c in self._reader.connections):
            self.skipped.append(f"{self.name}: the bag holds no messages")
        self._skip_undefined()

    def _skip_undefined(self) -> None:
        """One line of :attr:`skipped` per topic that is not read: its type has no definition, or its own
        stored definition was refused (even where another topic defines the type: the bag's hash or text
        says this topic's messages may not match it)."""
        store = self.reader.typestore
        for conn in self.reader.connections:
            if conn.topic in self._unread or (conn.msgtype in store.fielddefs and conn.topic not in self._refused):
                continue
            self._unread.add(conn.topic)
            why = self._refused.get(conn.topic, f"message type {conn.msgtype} has no definition in the bag")
            self.skipped.append(f"topic {conn.topic}: {why}; not read")

    def _check_apart(self) -> None:
        """Warn where the parts given together are far apart in time: parts of one recording follow each
        other, so a gap of more than :data:`APART_NS` means unrelated bags (and a meaningless duration)."""
        spans = sorted(
            (r.start_time, r.end_time, str(r.path)) for r in self.reader.readers if r.message_count
        )
        for (_, end, a), (start, _, b) in itertools.pairwise(spans):
            if start - end > APART_NS:
                self.warnings.append(
                    f"{a} and {b} are {(start - end) * 1e-9 / 86400:.1f} days apart: they look like unrelated "
                    "recordings, not parts of one; the duration and rates span the gap (analyse them one at a time)"
                )

    def _any_reader(self, paths: list[Path]) -> BagReader:
        try:
            reader = AnyReader(paths)
        except (AnyReaderError, FileNotFoundError) as err:
            raise AnalysisError(f"{self.name}: {err}") from err
        try:
            reader.open()
            return reader
        except AnyReaderError as err:
            if "no type definitions" not in str(err):
                return self._by_topic(paths, err)
        except STORAGE_ERRORS as err:
            return self._open_damaged(paths, err)
        store = get_typestore(Stores.ROS2_HUMBLE if self.ros_version == 2 else Stores.ROS1_NOETIC)
        distro = "ROS 2 Humble" if self.ros_version == 2 else "ROS 1 Noetic"
        reader = AnyReader(paths, default_typestore=store)
        try:
            reader.open()
        except STORAGE_ERRORS as err:
            raise AnalysisError(f"{self.name}: {err}") from err
        self.skipped.append(f"{self.name}: the bag stores no message definitions; standard {distro} ones assumed")
        return reader

    def _by_topic(self, paths: list[Path], err: AnyReaderError) -> BagReader:
        """AnyReader refuses a whole bag over one stored definition it cannot parse (a service event's) or
        whose hash differs: read the other topics (:class:`_TopicByTopicReader`). Where no definition is at
        fault, the bag is damaged."""
        reader = _TopicByTopicReader(paths)
        try:
            reader.open()
        except STORAGE_ERRORS:
            reader.close()
            return self._open_damaged(paths, err)
        if not reader.refused:
            reader.close()
            return self._open_damaged(paths, err)
        self._refused = dict(reader.refused)
        return reader

    def _open_damaged(self, paths: list[Path], err: BaseException) -> NoReturn:
        if self.salvage_all:
            raise AnalysisError(f"{self.name}: unreadable even after salvage: {err}") from err
        if not any(f.suffix in (".mcap", ".bag") for f in self.source.storage_files):
            raise AnalysisError(f"{self.name}: unreadable ({_describe(err)})") from err
        raise _SalvageRetryError(err)

    def close(self) -> None:
        """Close the reader and delete salvaged copies; idempotent."""
        reader, self._reader = self._reader, None
        if reader is not None:
            with contextlib.suppress(Exception):
                reader.close()
        tmp, self._tmp = self._tmp, None
        if tmp is not None:
            tmp.cleanup()

    def __enter__(self) -> FlightBag:
        return self.open()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- contents ----------------------------------------------------------------------------------
    @property
    def reader(self) -> BagReader:
        if self._reader is None:
            raise AnalysisError(f"{self.name}: the bag is not open")
        return self._reader

    @property
    def start_ns(self) -> int | None:
        """Earliest log time, or None for an empty bag (ROS 2: of the messages themselves, see :meth:`scan`)."""
        if self.ros_version == 2:
            firsts = [first for _, first, _ in self.scan().values()]
            return min(firsts) if firsts else None
        return self.reader.start_time if self.reader.message_count else None

    @property
    def end_ns(self) -> int | None:
        """Latest log time, or None for an empty bag (ROS 2: of the messages themselves)."""
        if self.ros_version == 2:
            lasts = [last for _, _, last in self.scan().values()]
            return max(lasts) if lasts else None
        return self.reader.end_time - 1 if self.reader.message_count else None

    def scan(self) -> dict[str, tuple[int, int, int]]:
        """Topic -> (count, first, last log time) of the messages as read (one pass, nothing decoded; cached).

        A ROS 2 bag's counts and time span come from metadata.yaml (or the MCAP summary), which a tool or a
        killed recorder can leave wrong; the messages themselves are the truth, and every disagreement is
        one line of :attr:`warnings`.
        """
        if self._scan is not None:
            return self._scan
        found: dict[str, tuple[int, int, int]] = {}
        for topic, ts, _ in self._raw(self.reader.connections):
            n, first, last = found.get(topic, (0, ts, ts))
            found[topic] = (n + 1, min(first, ts), max(last, ts))
        self._scan = found
        self._check_index(found)
        return found

    def _check_index(self, found: dict[str, tuple[int, int, int]]) -> None:
        index = "metadata.yaml" if any(p.is_dir() for p in self.source.paths) else "the bag's index"
        for topic, listed in sorted(self._index_counts().items()):
            read = found.get(topic, (0, 0, 0))[0]
            if read != listed:
                self.warnings.append(
                    f"topic {topic}: {index} says {listed} messages, {read} were read; the read count is used")
        if self.reader.message_count and found:
            meta = (self.reader.start_time, self.reader.end_time - 1)
            msgs = (min(f for _, f, _ in found.values()), max(last for _, _, last in found.values()))
            if abs(meta[0] - msgs[0]) > 1_000_000 or abs(meta[1] - msgs[1]) > 1_000_000:  # > 1 ms apart
                self.warnings.append(
                    f"{index} says the bag spans {(meta[1] - meta[0]) * 1e-9:.3f} s, its messages span "
                    f"{(msgs[1] - msgs[0]) * 1e-9:.3f} s (first to last log time); the messages' span is used")

    def topic_types(self) -> dict[str, str]:
        """Topic name -> message type (as stored; ROS 2 spelling ``pkg/msg/Type``)."""
        return {c.topic: c.msgtype for c in self.reader.connections}

    def undefined_topics(self) -> set[str]:
        """Topics that are not read: their type has no definition, or their stored one was refused."""
        return set(self._unread)

    def _index_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for c in self.reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        return counts

    def topic_counts(self) -> dict[str, int]:
        """Topic name -> message count: ROS 1 from the index (rebuilt from the chunks, no scan), ROS 2 as read
        (:meth:`scan`: metadata.yaml may be wrong), so ``--list`` and ``--json`` agree."""
        if self.ros_version == 2:
            found = self.scan()
            return {topic: found.get(topic, (0, 0, 0))[0] for topic in self._index_counts()}
        return self._index_counts()

    def summaries(self) -> list[TopicSummary]:
        """Every topic with count and time span (one pass over the raw messages, nothing decoded)."""
        found = self.scan()
        types = self.topic_types()
        return [
            TopicSummary(name, types[name], *found.get(name, (0, None, None)))
            for name in sorted(types)
        ]

    def _raw(self, connections: Sequence[Any]) -> Iterator[tuple[str, int, bytes]]:
        if not connections:
            return
        it = self.reader.messages(connections=connections)
        last = None
        while True:
            try:
                conn, ts, raw = next(it)
            except StopIteration:
                return
            except READ_ERRORS as err:
                if not isinstance(err, STORAGE_ERRORS) and not _is_decompression_error(err):
                    raise
                if not self.salvage_all and any(f.suffix in (".mcap", ".bag") for f in self.source.storage_files):
                    # salvage reads .mcap and .bag files
                    raise _SalvageRetryError(err) from err
                when = "at the start" if last is None else f"after t={last * 1e-9:.3f} s (log time)"
                self.skipped.append(f"{self.name}: reading stopped {when}: {_describe(err)}")
                return
            last = ts
            yield conn.topic, ts, raw

    def messages(self, topic: str) -> Iterator[tuple[int, Any]]:
        """``(log_time_ns, message)`` of one topic in time order; undecodable messages are counted in
        :attr:`skipped` (one line per topic, added by :meth:`finish`)."""
        if topic in self._unread:
            return
        conns = [c for c in self.reader.connections if c.topic == topic]
        for name, ts, raw in self._raw(conns):
            msgtype = next(c.msgtype for c in conns if c.topic == name)
            try:
                msg = self.reader.deserialize(raw, msgtype)
            except Exception:  # a message that does not match its definition: count it, go on
                self._bad_messages[topic] = self._bad_messages.get(topic, 0) + 1
                continue
            yield ts, msg

    def finish(self) -> list[str]:
        """The skipped list, with one line per topic that had undecodable messages."""
        lines = list(self.skipped)
        for topic, n in sorted(self._bad_messages.items()):
            lines.append(f"topic {topic}: {n} messages could not be decoded with the stored definition; skipped")
        return lines

    def first_message(self, topic: str) -> Any | None:
        """The first decodable message of ``topic`` (used to tell depth images from camera images)."""
        for _, msg in self.messages(topic):
            return msg
        return None


def _metadata_count(file: Path) -> int | None:
    """The message count metadata.yaml lists for one storage file of a rosbag2 folder, or None."""
    meta = file.parent / "metadata.yaml"
    if not meta.is_file():
        return None
    try:
        info = YAML(typ="safe").load(meta.read_text())["rosbag2_bagfile_information"]
        for entry in info.get("files") or ():
            if entry.get("path") == file.name:
                return int(entry["message_count"])
    except Exception:  # a damaged metadata.yaml only means the total is unknown
        return None
    return None


def _describe(err: BaseException) -> str:
    text = str(err) or type(err).__name__
    if isinstance(err, AnyReaderError | Reader1Error | Reader2Error):
        return text
    return f"{type(err).__name__}: {text}"


def read_bag(paths: Sequence[Path | str], use: Any) -> Any:
    """``use(bag)`` on the open bag; on a storage error, once more on salvaged copies.

    ``use`` must read everything it needs before it returns (the bag is closed afterwards).
    """
    try:
        with FlightBag(paths) as bag:
            return use(bag)
    except _SalvageRetryError as retry:
        first_error = _describe(retry.err)
    with FlightBag(paths, salvage_all=True, reason=first_error) as bag:
        try:
            return use(bag)
        except _SalvageRetryError as err:  # pragma: no cover - salvage_all never raises it
            raise AnalysisError(f"{bag.name}: {err}") from err


# ---- topic kinds ---------------------------------------------------------------------------------
def _score(kind: str, name: str, msgtype: str, encoding: str | None) -> int | None:
    """How well topic ``name`` fits ``kind`` (higher is better), or None if it does not."""
    t = normalize_type(msgtype)
    lname = name.lower()
    ours = OUR_TOPICS.get(kind)
    if ours is not None and name == ours.name and normalize_type(ours.msgtype) == t:
        return 100
    if t not in KIND_TYPES[kind]:
        return None
    depthish = "depth" in lname or (encoding is not None and encoding in DEPTH_ENCODINGS)
    if kind == "state":
        return 10
    if kind == "camera":
        if depthish or "compresseddepth" in lname:
            return None
        return 10 + sum(k in lname for k in ("image", "color", "rgb", "camera"))
    if kind == "depth":
        if t != "sensor_msgs/Image" or not depthish:
            return None
        return 10 + ("depth" in lname)
    if kind == "command":
        if any(k in lname for k in ("cmd", "setpoint")):
            return 10
        if "velocity" in lname or "odom" in lname:
            return None
        return 1
    if kind == "velocity":
        if "setpoint" in lname or "cmd" in lname:
            return None
        return 10 if "velocity" in lname else None
    if kind in ("odometry", "pose"):
        if "setpoint" in lname or "target" in lname:
            return None
        return 10 + ("local_position" in lname) + ("odom" in lname) + ("pose" in lname)
    if kind == "altitude":
        if t == "mavros_msgs/Altitude":
            return 10
        return 5 if "rel_alt" in lname or "altitude" in lname else None
    if kind == "battery":
        return 10 + ("battery" in lname)
    return None  # action, q_values, attention, events: our topics only (or --topic)


def assign_kinds(
    types: Mapping[str, str],
    counts: Mapping[str, int],
    encodings: Mapping[str, str] | None = None,
    overrides: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """Kind -> topic name, for the kinds the bag has (pure: tested on tables).

    ``types`` maps topic -> message type, ``counts`` topic -> message count (ties go to the topic with
    more messages), ``encodings`` topic -> the first Image's encoding, ``overrides`` kind -> topic
    (``--topic``; checked against :data:`KIND_TYPES`, raising :class:`AnalysisError`).
    """
    encodings = encodings or {}
    chosen: dict[str, str] = {}
    for kind, name in (overrides or {}).items():
        if kind not in KINDS:
            raise AnalysisError(f"--topic {kind}={name}: unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
        if name not in types:
            raise AnalysisError(f"--topic {kind}={name}: the bag has no topic {name!r}")
        if normalize_type(types[name]) not in KIND_TYPES[kind]:
            raise AnalysisError(
                f"--topic {kind}={name}: the topic has type {types[name]}, which analyze cannot use as {kind} "
                f"(it takes {', '.join(KIND_TYPES[kind])})"
            )
        chosen[kind] = name
    taken = set(chosen.values())
    for kind in KINDS:
        if kind in chosen:
            continue
        best: tuple[int, int, str] | None = None
        for name, msgtype in types.items():
            if name in taken:
                continue
            score = _score(kind, name, msgtype, encodings.get(name))
            if score is None:
                continue
            key = (score, counts.get(name, 0), name)
            if best is None or key[:2] > best[:2]:
                best = key
        if best is not None:
            chosen[kind] = best[2]
            taken.add(best[2])
    return chosen


def find_kinds(bag: FlightBag, overrides: Mapping[str, str] | None = None) -> dict[str, str]:
    """:func:`assign_kinds` for an open bag (peeks at the first message of each Image topic)."""
    types = {name: t for name, t in bag.topic_types().items() if name not in bag.undefined_topics()}
    encodings: dict[str, str] = {}
    for name, msgtype in types.items():
        if normalize_type(msgtype) == "sensor_msgs/Image":
            msg = bag.first_message(name)
            if msg is not None:
                encodings[name] = str(msg.encoding)
    return assign_kinds(types, bag.topic_counts(), encodings, overrides)


def parse_topic_overrides(items: Sequence[str]) -> dict[str, str]:
    """``["camera=/cam/image", ...]`` -> ``{"camera": "/cam/image"}``; AnalysisError on a malformed item."""
    out: dict[str, str] = {}
    for item in items:
        kind, sep, name = item.partition("=")
        if not sep or not kind or not name:
            raise AnalysisError(f"--topic {item!r}: expected KIND=NAME, e.g. camera=/camera/image_raw")
        if kind not in KINDS:
            raise AnalysisError(f"--topic {item}: unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
        out[kind] = name
    return out
