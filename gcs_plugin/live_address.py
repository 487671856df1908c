"""``--live [HOST:]PORT``: where the live Foxglove WebSocket server listens, parsed and judged.

Pure and light (no socket, no Foxglove import), so the command line checks the value before anything
starts. The Foxglove WebSocket protocol has no authentication: anyone who reaches the port sees the
flight, so a host other than loopback is allowed but said out loud (:func:`exposure_warning`).
"""

from __future__ import annotations

import ipaddress
from typing import NamedTuple

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
"""Foxglove's own default port for a WebSocket data source."""
DEFAULT_LIVE = f"{DEFAULT_HOST}:{DEFAULT_PORT}"
"""What ``--live`` without a value means."""


class LiveAddress(NamedTuple):
    """A TCP address to listen on."""

    host: str
    port: int

    @property
    def url(self) -> str:
        """The ``ws://`` URL a client opens (a wildcard host is shown as this machine's loopback)."""
        host = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(self.host, self.host)
        return f"ws://[{host}]:{self.port}" if ":" in host else f"ws://{host}:{self.port}"

    def __str__(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"


def parse_live_address(text: str) -> LiveAddress:
    """``PORT``, ``HOST:PORT`` or ``[IPv6]:PORT`` -> :class:`LiveAddress` (a bare port listens on loopback).

    Raises ``ValueError`` with the option's name on anything else: an empty host, a port outside 1..65535,
    an unbracketed IPv6 address.
    """
    value = text.strip()
    if value.startswith("["):
        host, sep, port_text = value[1:].partition("]:")
        if not sep or not host:
            raise ValueError(f"--live {text!r}: an IPv6 address is written [ADDRESS]:PORT, e.g. [::1]:8765")
    elif ":" in value:
        host, _, port_text = value.rpartition(":")
        if ":" in host:
            raise ValueError(f"--live {text!r}: put an IPv6 address in brackets, e.g. [::1]:8765")
        if not host:
            raise ValueError(f"--live {text!r}: no host before the ':' (give HOST:PORT, or just PORT)")
    else:
        host, port_text = DEFAULT_HOST, value
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"--live {text!r}: the port must be a number 1..65535, got {port_text!r}") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"--live {text!r}: the port must be 1..65535, got {port}")
    return LiveAddress(host, port)


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (127.0.0.0/8, ::1): only this machine can connect."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name: it may resolve to any interface
        return False


def exposure_warning(address: LiveAddress) -> str | None:
    """The warning for a server other machines can reach (None on loopback)."""
    if is_loopback(address.host):
        return None
    return (f"--live {address}: the Foxglove WebSocket protocol has no authentication; anyone who can reach "
            f"this address sees the flight (camera, position). Use 127.0.0.1 with an SSH tunnel to watch from "
            f"another machine")
