"""The SITL vehicle's UDP links: their sockets, the peers they answer and the frames they receive.

As PX4 SITL does it, the vehicle *binds its own local port* per link and *sends to* a remote port:

============  ====================  ======================  ==============================
link          local (bound) port    sends to                who listens there
============  ====================  ======================  ==============================
``api``       14580                 127.0.0.1:14540         MAVSDK ``udpin://0.0.0.0:14540``
``gcs``       18570                 127.0.0.1:14550         QGroundControl / MAVProxy
============  ====================  ======================  ==============================

(all configurable in :class:`sim.sitl.vehicle.SitlConfig`; a local port of 0 takes any free one).  Every
client that sends a valid MAVLink frame to a link becomes a *peer* of it and gets everything that link
sends (until it is silent for :data:`PEER_TIMEOUT_S` wall time); with no live peer the link sends to its
configured remote.  Each peer address has its own parser and every datagram is parsed as whole frames,
so a client sending garbage cannot disturb another one.

A link also keeps its own stream schedule (which message is due when, changed per link by
SET_MESSAGE_INTERVAL) and its own MAVLink sequence numbers; what the streams carry is
:mod:`sim.sitl.telemetry`'s, how received messages are answered :mod:`sim.sitl.inbound`'s.
"""

from __future__ import annotations

import contextlib
import logging
import math
import socket
import time
from collections.abc import Iterator, Mapping
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["PEER_TIMEOUT_S", "Link"]

log = logging.getLogger(__name__)

PEER_TIMEOUT_S = 10.0
"""A peer silent this long (wall time) is forgotten."""


class Link:
    """One UDP endpoint: socket, peers, per-peer parsers, stream schedule, sequence numbers."""

    def __init__(
        self,
        name: str,
        bind: tuple[str, int],
        remote: tuple[str, int],
        rates: Mapping[int, float],
        system_id: int,
        max_peers: int = 8,
    ) -> None:
        self.name = name
        # no SO_REUSEADDR: on UDP it would let a second vehicle bind the same port and answer the same
        # client as a ghost with the same system id (a stale SITL left running); a port in use is an error
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):  # best effort: room for bursts
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        try:
            self.sock.bind(bind)
        except OSError as err:
            self.sock.close()
            raise OSError(err.errno, f"cannot bind the {name} link to UDP {bind[0]}:{bind[1]}: {err.strerror} "
                          "(is another SITL, PX4 or uav-oa sitl, running?)") from err
        self.sock.setblocking(False)
        self.local_port: int = self.sock.getsockname()[1]
        self.remote = remote
        self.max_peers = max_peers
        self.peers: dict[tuple[str, int], float] = {}
        """Addresses that sent a valid frame -> wall time of the last one."""
        self.parsers: dict[tuple[str, int], Any] = {}
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.default_intervals: dict[int, float] = {mid: 1.0 / hz for mid, hz in rates.items() if hz > 0}
        self.intervals: dict[int, float] = dict(self.default_intervals)
        self.next_due: dict[int, float] = {}
        self.tx_errors = 0
        self.tx_packets = 0

    def close(self) -> None:
        self.sock.close()

    def parser_for(self, addr: tuple[str, int]) -> Any:
        parser = self.parsers.get(addr)
        if parser is None:
            if len(self.parsers) >= 4 * self.max_peers:
                self.parsers.pop(next(iter(self.parsers)))
            parser = mavlink2.MAVLink(None, srcSystem=0, srcComponent=0)
            parser.robust_parsing = True
            self.parsers[addr] = parser
        return parser

    def drop_parser(self, addr: tuple[str, int]) -> None:
        self.parsers.pop(addr, None)

    def heard(self, addr: tuple[str, int], now: float) -> None:
        """``addr`` sent a valid frame: it is (still) a peer."""
        if addr not in self.peers and len(self.peers) >= self.max_peers:
            del self.peers[min(self.peers, key=self.peers.__getitem__)]
        self.peers[addr] = now

    def expire(self, now: float) -> None:
        for addr in [a for a, t in self.peers.items() if now - t > PEER_TIMEOUT_S]:
            del self.peers[addr]
            self.parsers.pop(addr, None)

    def receive(self, stats: dict[str, int]) -> Iterator[Any]:
        """The valid messages waiting on the socket, oldest first (at most 256 datagrams' worth), each
        yielded once its sender is a peer, so it is answered before the next datagram is read.

        Counts into ``stats`` (``rx_datagrams``, ``rx_messages``, ``rx_bad``, ``rx_partial``,
        ``rx_parser_errors``): a datagram that does not parse as whole frames is garbage, its sender's
        parser starts clean.
        """
        for _ in range(256):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            stats["rx_datagrams"] += 1
            parser = self.parser_for(addr)
            try:
                msgs = parser.parse_buffer(data) or []
                leftover = parser.buf_len() > 0
            except Exception:
                stats["rx_parser_errors"] += 1
                self.drop_parser(addr)
                continue
            if leftover:  # UDP carries whole frames: a partial one is garbage, start clean
                stats["rx_partial"] += 1
                self.drop_parser(addr)
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    stats["rx_bad"] += 1
                    continue
                stats["rx_messages"] += 1
                self.heard(addr, time.monotonic())
                yield m
        self.expire(time.monotonic())

    def targets(self) -> list[tuple[str, int]]:
        return list(self.peers) if self.peers else [self.remote]

    def send(self, msg: Any) -> None:
        try:
            buf = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256  # pack() does not advance it; ground stations count gaps
        except Exception:  # a value out of a field's range: never let it stop the stream
            self.tx_errors += 1
            log.debug("could not pack %s", msg.get_type(), exc_info=True)
            return
        for addr in self.targets():
            try:
                self.sock.sendto(buf, addr)
                self.tx_packets += 1
            except OSError:
                self.tx_errors += 1

    def set_interval(self, msg_id: int, interval_s: float | None) -> None:
        """None: back to the default; inf: off."""
        if interval_s is None:
            if msg_id in self.default_intervals:
                self.intervals[msg_id] = self.default_intervals[msg_id]
            else:
                self.intervals.pop(msg_id, None)
        elif math.isinf(interval_s):
            self.intervals.pop(msg_id, None)
        else:
            self.intervals[msg_id] = interval_s
        self.next_due.pop(msg_id, None)
