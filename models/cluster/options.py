"""The ``--ray [ADDRESS]``, ``--ray-timeout`` and ``--ray-runtime-env`` options, the same on every command that scales
out (``eval``, ``dataset depth``, ``depth evaluate``, ``train control --actors``). Imports no Ray: the parsers are
built on every run."""

from __future__ import annotations

import argparse
import json
from typing import Any

from models.cluster.errors import ClusterError
from models.cluster.session import DEFAULT_TIMEOUT_S, RayOptions

LOCAL = "local"
"""``--ray`` without an address: ``RAY_ADDRESS``, a cluster started on this machine, else a local Ray."""


SAME_RESULTS = "same results as without"
"""What --ray promises where the tasks are deterministic (evaluation, depth export and scoring)."""


def add_ray_arguments(p: argparse.ArgumentParser, what: str, promise: str = SAME_RESULTS) -> None:
    """Add the Ray options to ``p``; ``what`` says what runs as tasks and ``promise`` what comes out (help text)."""
    p.add_argument("--ray", nargs="?", const=LOCAL, default=None, metavar="ADDRESS",
                   help=f"run {what} as Ray tasks: on the cluster at ADDRESS (auto, HOST:PORT, ray://HOST:PORT), "
                        "else RAY_ADDRESS, else a cluster started here (ray start --head), else a local Ray with "
                        f"this machine's CPUs; {promise} (the ray extra; docs/scale.md)")
    p.add_argument("--ray-timeout", type=float, default=DEFAULT_TIMEOUT_S, metavar="S",
                   help="seconds to wait for the cluster at --ray ADDRESS before giving up")
    p.add_argument("--ray-runtime-env", default=None, metavar="JSON",
                   help='Ray runtime_env for the workers where the cluster has no uav-oa installed, e.g. '
                        '\'{"working_dir": ".", "pip": ["torch==2.13.0"]}\'')


def ray_options(args: argparse.Namespace) -> RayOptions | None:
    """The parsed options as :class:`RayOptions`, or None without ``--ray`` (the Ray flags alone are refused)."""
    address = getattr(args, "ray", None)
    runtime_env: Any = None
    if getattr(args, "ray_runtime_env", None) is not None:
        try:
            runtime_env = json.loads(args.ray_runtime_env)
        except ValueError as err:
            raise ClusterError(f"--ray-runtime-env is not JSON: {err}") from err
        if not isinstance(runtime_env, dict):
            raise ClusterError("--ray-runtime-env must be a JSON object, e.g. '{\"working_dir\": \".\"}'")
    if address is None:
        if runtime_env is not None:
            raise ValueError("--ray-runtime-env needs --ray")
        return None
    return RayOptions(address=None if address == LOCAL else address, timeout_s=args.ray_timeout,
                      runtime_env=runtime_env)
