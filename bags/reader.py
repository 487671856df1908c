"""Open any ROS 1 or ROS 2 bag, damaged ones included.

Accepted ``BAG`` paths (no ROS installation needed; rosbags' :class:`~rosbags.highlevel.AnyReader` does
the reading, with the message definitions stored in the bag):

* ROS 1 ``.bag`` files (several files = the split parts of one recording);
* ROS 2 bags: a bag folder (``metadata.yaml`` + ``.db3`` or ``.mcap`` files, also split bags such as
  our recorder's), or a single ``.mcap`` or ``.db3`` file.

Several paths are the parts of **one** recording; read recordings one at a time. Mixing ROS 1 and
ROS 2 parts is refused. To convert between ROS 1 and ROS 2, use ``rosbags-convert`` (it ships with
rosbags: ``rosbags-convert --src flight.bag --dst flight_ros2`` and back with ``--dst flight.bag``);
both are read as they are, so it is not wrapped.

Damaged input: a file that rosbags cannot open or stops reading (truncated MCAP or ROS 1 bag, a corrupt
chunk) is salvaged (:mod:`bags.salvage`) into a temporary copy and read from there; the
unfinished segment a killed recorder leaves (``.open_<i>/``) is salvaged and read too. A bag without
message definitions (e.g. ROS 2 Foxy/Galactic sqlite3) is read with the standard definitions (Humble or
Noetic), and a topic whose type has no definition at all is skipped. AnyReader refuses a whole bag over
one stored definition that does not parse or match its hash (``ros2 bag record`` stores a service event
topic's ``srv/..._Event`` definition as the service's .srv text); such a bag is opened with rosbags'
per-format readers and a typestore built connection by connection (:mod:`bags.by_topic`), and only the
refused topics are skipped. Everything lost or assumed is one line of :attr:`Bag.skipped`; what cannot
be read at all raises :class:`~bags.errors.BagError` naming the bag and the problem.

Which topic is what (camera, depth, odometry, ...) is :mod:`bags.kinds`' job.
"""

from __future__ import annotations

import contextlib
import itertools
import sqlite3
import tempfile
from collections.abc import Collection, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple, NoReturn

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import ReaderError as Reader2Error
from rosbags.typesys import Stores, get_typestore
from ruamel.yaml import YAML

from bags.by_topic import TopicByTopicReader
from bags.errors import BagError
from bags.salvage import SalvageResult, salvage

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
        raise BagError("no bag given")
    resolved: list[Path] = []
    partials: list[Path] = []
    files: list[Path] = []
    empty: list[Path] = []
    versions: set[int] = set()
    for raw in paths:
        path = Path(raw)
        if not path.exists():
            raise BagError(f"{path}: no such file or folder")
        if path.is_dir():
            if not (path / "metadata.yaml").is_file():
                found = sorted([*path.glob("*.mcap"), *path.glob("*.db3")])
                if not found:
                    raise BagError(f"{path}: a folder without metadata.yaml or .mcap/.db3 files is not a bag")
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
            raise BagError(f"{path}: not a bag (expected a .bag, .mcap or .db3 file or a ROS 2 bag folder)")
    if len(versions) > 1:
        raise BagError("cannot read ROS 1 and ROS 2 bags as one recording; convert with rosbags-convert first")
    return _Source(tuple(resolved), versions.pop(), tuple(partials), tuple(files), tuple(empty))


BagReader = AnyReader | TopicByTopicReader
"""What :class:`Bag` reads through."""


class _SalvageRetryError(Exception):
    """A storage error while reading: the bag is to be reopened from salvaged copies."""

    def __init__(self, err: BaseException) -> None:
        super().__init__(str(err))
        self.err = err


class Bag:
    """One recording, opened for reading (a context manager).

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
    def open(self) -> Bag:
        """Open (all or nothing); raises :class:`BagError` naming the bag and what is wrong."""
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
                raise BagError(f"{self.name}: nothing could be read or salvaged: " + "; ".join(self.skipped))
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
            raise BagError(f"{self.name}: unreadable (damaged, not empty): no message could be salvaged: "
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
            raise BagError(f"{self.name}: {err}") from err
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
            raise BagError(f"{self.name}: {err}") from err
        self.skipped.append(f"{self.name}: the bag stores no message definitions; standard {distro} ones assumed")
        return reader

    def _by_topic(self, paths: list[Path], err: AnyReaderError) -> BagReader:
        """AnyReader refuses a whole bag over one stored definition it cannot parse (a service event's) or
        whose hash differs: read the other topics (:class:`TopicByTopicReader`). Where no definition is at
        fault, the bag is damaged."""
        reader = TopicByTopicReader(paths)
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
            raise BagError(f"{self.name}: unreadable even after salvage: {err}") from err
        if not any(f.suffix in (".mcap", ".bag") for f in self.source.storage_files):
            raise BagError(f"{self.name}: unreadable ({_describe(err)})") from err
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

    def __enter__(self) -> Bag:
        return self.open()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- contents ----------------------------------------------------------------------------------
    @property
    def reader(self) -> BagReader:
        if self._reader is None:
            raise BagError(f"{self.name}: the bag is not open")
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
        for _, ts, msg in self.messages_of((topic,)):
            yield ts, msg

    def messages_of(self, topics: Collection[str]) -> Iterator[tuple[str, int, Any]]:
        """``(topic, log_time_ns, message)`` of several topics, merged in time order (one pass over the
        bag, e.g. colour and depth images to be paired); undecodable messages as in :meth:`messages`."""
        wanted = set(topics) - self._unread
        conns = [c for c in self.reader.connections if c.topic in wanted]
        for name, ts, raw in self._raw(conns):
            msgtype = next(c.msgtype for c in conns if c.topic == name)
            try:
                msg = self.reader.deserialize(raw, msgtype)
            except Exception:  # a message that does not match its definition: count it, go on
                self._bad_messages[name] = self._bad_messages.get(name, 0) + 1
                continue
            yield name, ts, msg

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
        with Bag(paths) as bag:
            return use(bag)
    except _SalvageRetryError as retry:
        first_error = _describe(retry.err)
    with Bag(paths, salvage_all=True, reason=first_error) as bag:
        try:
            return use(bag)
        except _SalvageRetryError as err:  # pragma: no cover - salvage_all never raises it
            raise BagError(f"{bag.name}: {err}") from err
