"""Shared test set-up: the layout mirrors the packages (tests/flight, bags, sim, models, gcs_plugin), and
tests/e2e holds the multi-process tests (real MAVSDK against a SITL or the stock PX4, CLI flights), marked
``e2e``: ``pytest tests/sim`` runs one package's unit tests in seconds, ``pytest -m "not e2e"`` all of them.

This folder is on ``sys.path`` (pytest puts a rootless conftest's folder there), so the test helpers beside
it (``processes``, ``cli_harness``, ``analysis_bags``, ...) import by name from every subfolder.
"""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

E2E = Path(__file__).resolve().parent / "e2e"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Everything under tests/e2e is ``e2e``."""
    for item in items:
        if E2E in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.e2e)


def free_udp_port() -> int:
    """A UDP port nobody on the loopback holds now (the kernel's pick), for tests that need their own."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def udp_port() -> int:
    """A free UDP port for one test."""
    return free_udp_port()
