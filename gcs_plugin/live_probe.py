"""A Foxglove WebSocket client that subscribes to every channel and keeps what arrives (``uav-oa bench live``).

It speaks the protocol as a viewer does: the server advertises its channels (topic, schema name, schema
text, encodings), the client subscribes to each, and every message arrives as a binary frame
``0x01 | uint32 subscription id | uint64 log time ns | payload``. The subprotocol is
:data:`SUBPROTOCOL` (``foxglove.sdk.v1``: the Foxglove WebSocket protocol under the name the Foxglove SDK
answers to; its messages are those of ``foxglove.websocket.v1``).

It speaks through the ``websockets`` package (a dependency of the project for this client alone): only the
benchmark and the tests watch a flight from Python.
"""

from __future__ import annotations

import json
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect
from websockets.typing import Subprotocol

SUBPROTOCOL = "foxglove.sdk.v1"
"""The WebSocket subprotocol the ``foxglove-sdk`` server accepts."""
MESSAGE_DATA = 0x01
"""Opcode of a server's binary Message Data frame."""
_HEADER = struct.Struct("<BIQ")  # opcode, subscription id, log time ns


@dataclass(frozen=True)
class Advertised:
    """One channel as the server advertised it."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str


@dataclass
class Watched:
    """What a probe saw: the channels, and per topic the receive times and (up to ``keep``) the payloads."""

    channels: dict[str, Advertised] = field(default_factory=dict)
    times: dict[str, list[float]] = field(default_factory=dict)
    """``time.monotonic()`` of each message's arrival, per topic."""
    log_times: dict[str, list[int]] = field(default_factory=dict)
    """The server's log time (ns) of each message, per topic."""
    payloads: dict[str, list[bytes]] = field(default_factory=dict)
    bytes: int = 0

    def counts(self) -> dict[str, int]:
        """Messages per topic so far (a copy: safe while :func:`watch` fills it)."""
        return {topic: len(t) for topic, t in dict(self.times).items()}

    def rates_hz(self, start: float, end: float) -> dict[str, float]:
        """Messages per second of each topic that arrived between ``start`` and ``end`` (monotonic)."""
        span = max(end - start, 1e-9)
        return {topic: sum(start <= x < end for x in list(t)) / span for topic, t in dict(self.times).items()}


def subscribe_request(channels: list[Advertised], first_id: int) -> str:
    """The client's ``subscribe`` message for ``channels``: subscription ids from ``first_id`` in order."""
    subs = [{"id": first_id + i, "channelId": ch.id} for i, ch in enumerate(channels)]
    return json.dumps({"op": "subscribe", "subscriptions": subs})


def parse_advertise(message: dict[str, Any]) -> list[Advertised]:
    """The channels of an ``advertise`` message."""
    return [Advertised(int(c["id"]), str(c["topic"]), str(c["encoding"]), str(c.get("schemaName", "")),
                       str(c.get("schema", "")), str(c.get("schemaEncoding", ""))) for c in message["channels"]]


def watch(url: str, stop: threading.Event | Any, keep: int = 0, ready: threading.Event | Any = None,
          connect_timeout_s: float = 10.0, into: Watched | None = None) -> Watched:
    """Connect to ``url``, subscribe to every channel (also ones advertised later) and read until ``stop`` is
    set (a ``threading`` or ``multiprocessing`` event) or the server closes. ``ready`` is set once the first
    subscription went out; ``into`` is filled as messages arrive (another thread may look at it meanwhile)."""
    seen = into if into is not None else Watched()
    by_sub: dict[int, str] = {}
    next_id = 1
    with connect(url, subprotocols=[Subprotocol(SUBPROTOCOL)], compression=None, max_size=None,
                 open_timeout=connect_timeout_s, max_queue=None) as ws:
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except ConnectionClosed:  # the server went away (the flight ended): what came is the result
                break
            now = time.monotonic()
            if isinstance(frame, str):
                message = json.loads(frame)
                if message.get("op") != "advertise":
                    continue
                fresh = [c for c in parse_advertise(message) if c.topic not in seen.channels]
                if not fresh:
                    continue
                ws.send(subscribe_request(fresh, next_id))
                for i, channel in enumerate(fresh):
                    seen.channels[channel.topic] = channel
                    by_sub[next_id + i] = channel.topic
                next_id += len(fresh)
                if ready is not None:
                    ready.set()
                continue
            if len(frame) < _HEADER.size or frame[0] != MESSAGE_DATA:
                continue
            _op, sub, log_time = _HEADER.unpack_from(frame)
            topic = by_sub.get(sub)
            if topic is None:
                continue
            seen.times.setdefault(topic, []).append(now)
            seen.log_times.setdefault(topic, []).append(log_time)
            seen.bytes += len(frame)
            kept = seen.payloads.setdefault(topic, [])
            if len(kept) < keep:
                kept.append(bytes(frame[_HEADER.size:]))
    return seen


def watch_in_process(url: str, ready: Any, stop: Any, out: Any) -> None:
    """``watch`` as a child process's target: puts ``{"counts", "bytes", "error"}`` on the queue ``out``."""
    try:
        seen = watch(url, stop, ready=ready)
        out.put({"counts": seen.counts(), "bytes": seen.bytes, "error": None})
    except Exception as err:
        ready.set()
        out.put({"counts": {}, "bytes": 0, "error": f"{type(err).__name__}: {err}"})
