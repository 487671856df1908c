"""A bag read with a typestore built connection by connection, for bags AnyReader refuses whole.

AnyReader refuses a whole bag when one stored definition does not parse (``ros2 bag record`` stores a
service event's ``srv/..._Event`` with the service's .srv text) or does not match its hash;
:class:`TopicByTopicReader` opens it with rosbags' public per-format readers instead, leaves out only
the refused connections' types, and offers what :class:`bags.reader.Bag` uses of an AnyReader.
"""

from __future__ import annotations

import contextlib
import heapq
import operator
import re
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rosbags.interfaces import Connection, MessageDefinition, MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag2 import Reader as Reader2
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict
    from rosbags.typesys.store import Typestore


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
    """Why a topic's stored definition is refused, for :attr:`bags.reader.Bag.skipped`."""
    why = f"the definition of {conn.msgtype} stored in the bag does not parse (rosbags: {_first_line(err)})"
    if "\nSRV: " in f"\n{conn.msgdef.data}":
        why += ": it is the service's .srv text (ros2 bag record stores that for a service event), not a message"
    return why


class TopicByTopicReader:
    """A bag read with a typestore built connection by connection (rosbags' per-format readers).

    AnyReader refuses a whole bag when one stored definition does not parse (ROS 2 records a service
    event's ``srv/..._Event`` with the service's .srv text) or does not match its hash; this reader
    leaves such a connection's type out of :attr:`typestore` and says why in :attr:`refused`, so the
    other topics are read. It offers what :class:`~bags.reader.Bag` uses of an AnyReader.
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
