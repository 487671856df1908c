"""Shared test set-up: the layout mirrors the packages (tests/flight, bags, sim, models, gcs_plugin, uav_oa),
and tests/e2e holds the multi-process tests (real MAVSDK against a SITL or the stock PX4, CLI flights), marked
``e2e``: ``pytest tests/sim`` runs one package's unit tests in seconds, ``pytest -m "not e2e"`` all of them.

This folder is on ``sys.path`` (pytest puts a rootless conftest's folder there), so the test helpers beside
it (``processes``, ``cli_harness``, ``analysis_bags``, ...) import by name from every subfolder.
"""

from __future__ import annotations

import contextlib
import socket
from pathlib import Path

import pytest

E2E = Path(__file__).resolve().parent / "e2e"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Everything under tests/e2e is ``e2e``."""
    for item in items:
        if E2E in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.e2e)


def free_udp_ports(count: int, pair: bool = False) -> tuple[int, ...]:
    """``count`` distinct UDP ports nobody holds now, on any address (the kernel's picks, all held at once so no
    two are the same), for tests that need their own; with ``pair`` each is even and port + 1 is free too
    (an RTP stream sends its RTCP there).

    Closed again on return: pick them right before use (on the loopback of a private namespace nobody else takes
    them; the tests' own ephemeral sockets could, rarely)."""
    ports: list[int] = []
    with contextlib.ExitStack() as held:  # every socket stays bound until the end: no port is picked twice
        for _ in range(200 * count):
            if len(ports) == count:
                return tuple(ports)
            s = held.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            s.bind(("", 0))
            port = int(s.getsockname()[1])
            if not pair:
                ports.append(port)
                continue
            if port % 2 or port >= 65534:
                continue
            rtcp = held.enter_context(socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
            try:
                rtcp.bind(("", port + 1))
            except OSError:
                continue
            ports.append(port)
        if len(ports) == count:
            return tuple(ports)
    raise RuntimeError(f"no {count} free UDP port(s){' pairs' if pair else ''}")


def free_udp_port(pair: bool = False) -> int:
    """A UDP port nobody holds now (the kernel's pick), for tests that need their own; ``pair``: see
    :func:`free_udp_ports`."""
    return free_udp_ports(1, pair)[0]


@pytest.fixture
def udp_port() -> int:
    """A free UDP port for one test."""
    return free_udp_port()
