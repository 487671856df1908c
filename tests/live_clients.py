"""Test clients of the live Foxglove WebSocket server: decoding what a reader got with rosbags from the schema
text the server advertised (not with our own builders), and a client that subscribes and never reads."""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import threading
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gcs_plugin.live_probe import SUBPROTOCOL, Advertised, Watched, subscribe_request, watch


def decoder(channel: Advertised) -> Any:
    """A function payload -> message for ``channel``, from its advertised ``ros2msg`` text alone."""
    assert (channel.encoding, channel.schema_encoding) == ("cdr", "ros2msg"), channel
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel.schema, channel.schema_name))
    return lambda payload: store.deserialize_cdr(payload, channel.schema_name)


class Reader:
    """A full-rate WebSocket client on a thread (:func:`gcs_plugin.live_probe.watch`)."""

    def __init__(self, url: str, keep: int = 200) -> None:
        self.stop, self.ready = threading.Event(), threading.Event()
        self.seen = Watched()
        """Filled as messages arrive."""
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, args=(url, keep), daemon=True)
        self.thread.start()
        assert self.ready.wait(15.0), "the client never subscribed"

    def _run(self, url: str, keep: int) -> None:
        try:
            watch(url, self.stop, keep=keep, ready=self.ready, into=self.seen)
        except BaseException as err:
            self.error = err
            self.ready.set()

    def finish(self) -> Watched:
        self.stop.set()
        self.thread.join(15.0)
        assert self.error is None, self.error
        return self.seen


def _masked_text_frame(text: str) -> bytes:
    """A client's text frame (clients must mask, RFC 6455 5.3)."""
    data = text.encode()
    mask = os.urandom(4)
    n = len(data)
    head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
    return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data))


class StalledClient:
    """Connects over a raw socket with a small receive buffer, subscribes to ``channels`` and then never reads
    again: the server's messages pile up in the kernel until its writes to this client cannot go on."""

    def __init__(self, port: int, channels: list[Advertised]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.settimeout(10.0)
        self.sock.connect(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                           f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           f"Sec-WebSocket-Protocol: {SUBPROTOCOL}\r\n\r\n").encode())
        response = b""
        while b"\r\n\r\n" not in response:  # the handshake's answer, byte by byte: nothing after it is read
            chunk = self.sock.recv(1)
            assert chunk, f"the server closed the handshake: {response!r}"
            response += chunk
        assert response.startswith(b"HTTP/1.1 101"), response
        self.sock.sendall(_masked_text_frame(subscribe_request(channels, 1000)))

    def close(self) -> None:
        self.sock.close()


def advertised_json(channels: list[Advertised]) -> str:
    """For assertion messages."""
    return json.dumps([c.topic for c in channels])
