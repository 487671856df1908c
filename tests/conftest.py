"""Shared test set-up: the layout mirrors the packages (tests/flight, bags, sim, models, gcs_plugin, uav_oa),
and tests/e2e holds the multi-process tests (real MAVSDK against a SITL or the stock PX4, CLI flights), marked
``e2e``: ``pytest tests/sim`` runs one package's unit tests in seconds, ``pytest -m "not e2e"`` all of them.

This folder is on ``sys.path`` (pytest puts a rootless conftest's folder there), so the test helpers beside
it (``processes``, ``cli_harness``, ``analysis_bags``, ...) import by name from every subfolder.
"""

from __future__ import annotations

import contextlib
import fcntl
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

E2E = Path(__file__).resolve().parent / "e2e"
CPU_LOCK = Path(tempfile.gettempdir()) / "uav-oa-tests.cpu.lock"
"""Held shared by every test module while it runs, exclusively by a module marked ``alone``."""
CPU_GATE = Path(tempfile.gettempdir()) / "uav-oa-tests.gate.lock"
"""Taken by a module marked ``alone`` while it waits, so that modules starting after it wait too."""


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Everything under tests/e2e is ``e2e``, and one pytest-xdist group (``--dist loadgroup``): those flights run
    one after another on one worker, as they would alone. The other worker takes the rest module by module (each
    module its own group, so a module fixture is made once), and with it the e2e modules marked ``own_network``
    (their flights run in a private network namespace, so nothing of another flight reaches them) or ``alone``."""
    for item in items:
        path = Path(str(item.fspath)).resolve()
        module = item.nodeid.split("::")[0]
        if E2E in path.parents:
            item.add_marker(pytest.mark.e2e)
            apart = item.get_closest_marker("own_network") or item.get_closest_marker("alone")
            item.add_marker(pytest.mark.xdist_group(module if apart else "e2e"))
        else:
            item.add_marker(pytest.mark.xdist_group(module))


@pytest.fixture(scope="module", autouse=True)
def cpu_share(request: pytest.FixtureRequest) -> Iterator[None]:
    """The suite runs on two pytest-xdist workers (``-n 2 --dist loadgroup``, groups above). A module marked
    ``pytest.mark.alone`` runs with no other module beside it: its flights count decisions or land within a
    deadline in real time, and a pip install beside them halves their rate on a 2-core machine (beside the
    torch-free install's, the stock PX4's DARQN made 11 decisions in its 8 s instead of 25 or more). Every
    other module holds the lock shared, so the rest run two at a time. The gate gives a waiting ``alone``
    module priority over modules that start after it. Without xdist one process takes the locks: no effect."""
    alone = request.node.get_closest_marker("alone") is not None
    with CPU_GATE.open("a") as gate, CPU_LOCK.open("a") as lock:
        if alone:
            fcntl.flock(gate, fcntl.LOCK_EX)
            fcntl.flock(lock, fcntl.LOCK_EX)
        else:
            fcntl.flock(gate, fcntl.LOCK_SH)
            fcntl.flock(lock, fcntl.LOCK_SH)
            fcntl.flock(gate, fcntl.LOCK_UN)
        yield  # closing the files releases both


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
