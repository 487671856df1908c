"""Connecting to Ray, or starting a local one, the same way for every command that scales out.

Why one place: the address rules (``--ray ADDRESS``, else ``RAY_ADDRESS``, else a cluster already running on this
machine, else a local Ray with this machine's CPUs), the timeout on an unreachable address (``ray.init`` itself
waits minutes), usage statistics off, no dashboard and a loopback node address for a local Ray are decided once.
"""

from __future__ import annotations

import os
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from models.cluster.errors import ClusterError

DEFAULT_TIMEOUT_S = 30.0
"""How long ``--ray ADDRESS`` waits for a cluster before one error line (``--ray-timeout``)."""
LOCAL_NODE_IP = "127.0.0.1"
"""A local Ray listens on loopback only (tests run it in a private network namespace too)."""
CURRENT_CLUSTER_FILE = Path("/tmp/ray/ray_current_cluster")
"""Where ``ray start --head`` on this machine writes its address: ``address="auto"`` reads it."""
RAY_EXTRA = 'pip install torch==2.13.0 ".[ray]"'


@dataclass(frozen=True)
class RayOptions:
    """``--ray [ADDRESS]`` and ``--ray-timeout``. ``address`` None: ``RAY_ADDRESS``, else a cluster running here,
    else a local Ray with ``num_cpus`` (default: this machine's). ``runtime_env`` reaches ``ray.init`` as is
    (e.g. ``{"working_dir": "."}`` where the cluster does not have uav-oa installed)."""

    address: str | None = None
    timeout_s: float = DEFAULT_TIMEOUT_S
    num_cpus: int | None = None
    runtime_env: dict[str, Any] | None = field(default=None, hash=False)

    def __post_init__(self) -> None:
        if not (self.timeout_s > 0 and self.timeout_s < 1e6):
            raise ClusterError(f"--ray-timeout must be a number of seconds > 0, got {self.timeout_s}")
        if self.num_cpus is not None and self.num_cpus < 1:
            raise ClusterError(f"a local Ray needs at least 1 CPU, got {self.num_cpus}")


@dataclass(frozen=True)
class SessionInfo:
    """What the driver connected to (printed on stderr, kept in benchmark JSON)."""

    address: str  # "local" for a Ray this process started
    cpus: int
    ray_version: str


def import_ray() -> Any:
    """``ray``, or one error line naming the extra that installs it."""
    try:
        import ray  # deferred: the ray extra; nothing else in the project needs it
    except ImportError as err:
        raise ClusterError(f"Ray is not installed: {RAY_EXTRA}") from err
    return ray


def resolve_address(address: str | None, environ: dict[str, str] | None = None,
                    cluster_file: Path = CURRENT_CLUSTER_FILE) -> str | None:
    """The address to join, or None for a new local Ray: the option, else ``RAY_ADDRESS``, else ``"auto"`` when a
    cluster was started on this machine (``ray start --head`` left its address file)."""
    env = os.environ if environ is None else environ
    if address:
        return address
    if env.get("RAY_ADDRESS"):
        return env["RAY_ADDRESS"]
    return "auto" if cluster_file.is_file() else None


def _host_port(address: str) -> tuple[str, int] | None:
    """``host:port`` of ``[ray://]host:port``; None for ``auto`` (Ray finds it)."""
    if address in ("auto", "local"):
        return None
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ClusterError(f"--ray {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    return host, int(port)


def probe(address: str, timeout_s: float) -> None:
    """Fail fast, with the address in the message, where nothing listens at it."""
    target = _host_port(address)
    if target is None:
        return
    try:
        socket.create_connection(target, timeout=timeout_s).close()  # the connection is the probe: nothing is sent
    except OSError as err:
        raise ClusterError(f"no Ray cluster reachable at {address} within {timeout_s:g} s ({err})") from err


def package_version() -> str:
    """The installed uav-oa version: every task checks that it is the driver's."""
    try:
        return metadata.version("uav-oa")
    except metadata.PackageNotFoundError:
        return "unknown"


def _init_within(ray: Any, kwargs: dict[str, Any], timeout_s: float, address: str) -> None:
    """``ray.init`` in a thread, given up after ``timeout_s`` (a listening port that is not Ray never answers)."""
    failure: list[BaseException] = []

    def init() -> None:
        try:
            ray.init(**kwargs)
        except BaseException as err:  # handed to the caller's thread below
            failure.append(err)

    thread = threading.Thread(target=init, name="ray-init", daemon=True)
    thread.start()
    thread.join(timeout_s)
    if thread.is_alive():
        raise ClusterError(f"the Ray cluster at {address} did not answer within {timeout_s:g} s")
    if failure:
        raise ClusterError(f"cannot join the Ray cluster at {address}: {failure[0]}") from failure[0]


@contextmanager
def ray_session(options: RayOptions) -> Iterator[SessionInfo]:
    """Ray connected for the block, and disconnected (a local Ray stopped) after it, also on an error."""
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"  # before the import: Ray reads it at start-up
    # a failed task is reported once, as one error line (models.cluster.progress.task_failure): not again by Ray for
    # each of the other failed tasks' results nobody fetched
    os.environ.setdefault("RAY_IGNORE_UNHANDLED_ERRORS", "1")
    ray = import_ray()
    address = resolve_address(options.address)
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if options.runtime_env is not None:
        kwargs["runtime_env"] = options.runtime_env
    if address is None:
        kwargs.update(num_cpus=options.num_cpus or os.cpu_count() or 1, _node_ip_address=LOCAL_NODE_IP)
        shown = "local"
    else:
        probe(address, options.timeout_s)
        kwargs["address"] = address
        kwargs.pop("include_dashboard")  # a joining driver does not start one
        shown = address
    if address is None:
        ray.init(**kwargs)  # in this thread: a local Ray installs its signal handlers in the main thread
    else:
        _init_within(ray, kwargs, options.timeout_s, shown)
    try:
        cpus = int(ray.cluster_resources().get("CPU", 0))
        yield SessionInfo(address=shown, cpus=cpus, ray_version=str(ray.__version__))
    finally:
        ray.shutdown()


def one_thread_per_task() -> None:
    """Inside a task: torch and ONNX Runtime at one intra-op thread, as Ray counts one CPU per task."""
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        import torch  # deferred: tasks that fly the exports run without PyTorch
    except ImportError:
        return
    torch.set_num_threads(1)
