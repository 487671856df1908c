"""The live Foxglove WebSocket server: our bag's topics, live, for Foxglove (``uav-oa fly --live``).

:class:`LiveServer` listens with the ``foxglove-sdk`` server (Rust, its own threads), advertises one
channel per topic of :data:`gcs_plugin.topics.ALL_TOPICS` with the topic's ROS 2 schema (``ros2msg``
text, :mod:`gcs_plugin.live_schemas`) and sends CDR, exactly what the bag holds, so one Foxglove layout
opens the live flight and its bag.

The flight never waits for it. :meth:`LiveServer.offer` is called on the flight's threads and only puts a
*builder* (a function that makes the message) on a :class:`~gcs_plugin.live_policy.DropQueue`; one thread
of this server builds (JPEG encoding included), serializes and hands the bytes to the SDK, whose per-client
queue (``client_backlog``) drops a slow client's oldest messages. A topic nobody subscribed to is not
even queued. So a slow or absent client costs dropped messages, never a decision.
"""

from __future__ import annotations

import logging
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, NamedTuple

import foxglove
from rosbags.typesys import get_typestore

from gcs_plugin import topics
from gcs_plugin.errors import PluginError
from gcs_plugin.live_address import DEFAULT_HOST, DEFAULT_PORT, LiveAddress, exposure_warning
from gcs_plugin.live_policy import DropQueue, RateCap
from gcs_plugin.live_schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, schema_text
from gcs_plugin.ros_messages import ROS_DISTRO_TYPES

log = logging.getLogger(__name__)

SERVER_NAME = "uav-oa"
"""The name the server gives clients (Foxglove shows it)."""

STOP_TIMEOUT_S = 2.0
"""The longest :meth:`LiveServer.close` waits for the SDK's server to stop."""

Builder = Callable[[], Any]
"""Makes a topic's message object (or None: nothing to send), on the server's thread."""


class LiveError(PluginError):
    """The live server cannot start (the port is taken, the address is not this machine's)."""


@dataclass(frozen=True)
class LiveConfig:
    """What ``--live`` serves."""

    address: LiveAddress = field(default_factory=lambda: LiveAddress(DEFAULT_HOST, DEFAULT_PORT))
    """Where to listen (``--live [HOST:]PORT``)."""
    image_hz: float = 10.0
    """Camera and depth images at most this often (``--live-image-hz``): a 320x240 depth image is 300 KB."""
    max_queue: int = 256
    """Most messages waiting for the server's thread; more drop the oldest."""
    client_backlog: int = 64
    """Most messages the SDK keeps for one client that reads slower than we send; more drop its oldest."""

    def __post_init__(self) -> None:
        RateCap(self.image_hz)  # raises ValueError on a rate that is not > 0
        if self.max_queue < 1 or self.client_backlog < 1:
            raise ValueError(f"LiveConfig: max_queue and client_backlog must be >= 1, got {self.max_queue}, "
                             f"{self.client_backlog}")


def _cannot_listen(address: LiveAddress, reason: str) -> LiveError:
    return LiveError(f"--live {address}: cannot listen there ({reason}); is another flight or Foxglove bridge "
                     f"using it? Pick another port, e.g. --live {address.host}:{address.port + 1}")


def check_address_free(address: LiveAddress) -> None:
    """:class:`LiveError` unless a server could listen on ``address`` now (``uav-oa demo`` asks before its SITL
    starts). Binds and closes a TCP socket with ``SO_REUSEADDR``, as the server's own listener does."""
    try:
        infos = socket.getaddrinfo(address.host, address.port, type=socket.SOCK_STREAM)
    except OSError as err:
        raise _cannot_listen(address, str(err)) from err
    family, _type, _proto, _name, sockaddr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(sockaddr)
        except OSError as err:
            raise _cannot_listen(address, err.strerror or str(err)) from err


class LiveStats(NamedTuple):
    """What the server did so far."""

    published: dict[str, int]
    """Messages handed to the SDK per topic (each subscribed client gets them unless it is too slow)."""
    dropped: dict[str, int]
    """Messages dropped per topic before the SDK: our queue was full."""
    unwatched: int
    """Offers skipped because no client subscribed to the topic."""
    errors: int
    """Messages that failed to build or serialize (logged once)."""
    queue_high_water: int


class LiveServer:
    """A Foxglove WebSocket server for our topics; ``with LiveServer(config) as live: live.offer(...)``."""

    def __init__(self, config: LiveConfig | None = None) -> None:
        self.config = config or LiveConfig()
        self._typestore = get_typestore(ROS_DISTRO_TYPES)
        self._queue: DropQueue[tuple[topics.Topic, int, Builder]] = DropQueue(self.config.max_queue)
        self._server: Any = None
        self._context: foxglove.Context | None = None
        self._channels: dict[str, foxglove.Channel] = {}
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._published: dict[str, int] = {}
        self._unwatched = 0
        self._errors = 0
        self._closing = threading.Event()

    @property
    def port(self) -> int:
        """The port listened on (the one asked for, or the kernel's pick for port 0)."""
        return int(self._server.port) if self._server is not None else self.config.address.port

    @property
    def url(self) -> str:
        """The ``ws://`` URL to open in Foxglove."""
        return LiveAddress(self.config.address.host, self.port).url

    def start(self) -> LiveServer:
        """Listen and advertise every topic; :class:`LiveError` (one line, naming the address) if it cannot."""
        address = self.config.address
        context = self._context = foxglove.Context()  # kept: the SDK unlinks the channels of a dropped context
        try:
            self._server = foxglove.start_server(name=SERVER_NAME, host=address.host, port=address.port,
                                                 context=context, message_backlog_size=self.config.client_backlog)
        except RuntimeError as err:  # the SDK says FoxgloveError: Failed to bind port: Address already in use ...
            raise _cannot_listen(address, str(err).removeprefix("FoxgloveError: ")) from err
        for topic in topics.ALL_TOPICS:
            schema = foxglove.Schema(name=topic.msgtype, encoding=SCHEMA_ENCODING,
                                     data=schema_text(topic.msgtype, self._typestore).encode())
            self._channels[topic.name] = foxglove.Channel(topic.name, schema=schema, message_encoding=MESSAGE_ENCODING,
                                                          context=context)
        self._thread = threading.Thread(target=self._run, name="live-server", daemon=True)
        self._thread.start()
        warning = exposure_warning(address)
        if warning is not None:
            log.warning("%s", warning)
        log.info("live: Foxglove WebSocket server at %s (in Foxglove: Open connection -> Foxglove WebSocket; "
                 "layout docs/foxglove-layout.json)", self.url)
        return self

    def wants(self, topic: topics.Topic) -> bool:
        """True while a client is subscribed to ``topic`` (cheap: the flight asks before any work)."""
        channel = self._channels.get(topic.name)
        return channel is not None and channel.has_sinks()

    def offer(self, topic: topics.Topic, log_time_ns: int, build: Builder) -> bool:
        """Queue ``build`` for ``topic`` at ``log_time_ns`` (bag clock); returns at once, True when queued.

        Nothing is queued while no client subscribes to the topic, or once the server is closed.
        """
        if not self.wants(topic):
            with self._lock:
                self._unwatched += 1
            return False
        return self._queue.put(topic.name, (topic, log_time_ns, build))

    def _run(self) -> None:
        while not self._closing.is_set():
            got = self._queue.get(timeout_s=0.25)
            if got is None:
                continue
            _key, (topic, log_time_ns, build) = got
            channel = self._channels[topic.name]
            if not channel.has_sinks():  # the client left while it waited
                continue
            try:
                msg = build()
                if msg is None:
                    continue
                data = bytes(self._typestore.serialize_cdr(msg, topic.msgtype))
                channel.log(data, log_time=int(log_time_ns))
            except Exception as err:  # a live view must never take the flight down
                with self._lock:
                    self._errors += 1
                    first = self._errors == 1
                if first:
                    log.warning("live: could not publish %s: %s", topic.name, err)
                continue
            with self._lock:
                self._published[topic.name] = self._published.get(topic.name, 0) + 1

    def close(self) -> LiveStats:
        """Stop the thread (what is still queued is left unsent) and the server; idempotent."""
        self._closing.set()
        self._queue.close()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        server, self._server = self._server, None
        if server is not None:
            for channel in self._channels.values():
                channel.close()
            # The SDK's stop waits for every client's connection to close, and one that stopped reading never
            # does: it is given STOP_TIMEOUT_S, then left to the process's exit (measured: the exit is not held).
            stopper = threading.Thread(target=server.stop, name="live-server-stop", daemon=True)
            stopper.start()
            stopper.join(STOP_TIMEOUT_S)
            if stopper.is_alive():
                log.warning("live: a client that stopped reading held the server's shutdown for %g s; it is "
                            "left to the exit", STOP_TIMEOUT_S)
        return self.stats

    @property
    def stats(self) -> LiveStats:
        queued = self._queue.stats
        with self._lock:
            return LiveStats(dict(self._published), queued.dropped, self._unwatched, self._errors, queued.high_water)

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
