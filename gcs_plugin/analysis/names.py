"""Names the command line needs before anything heavy is imported (``uav-oa --help`` stays fast)."""

from __future__ import annotations

KINDS = (
    "camera", "depth", "command", "velocity", "odometry", "pose", "altitude", "battery",
    "action", "q_values", "attention", "events", "state",
)
"""What a topic can be used as (``--topic KIND=NAME``)."""

BASELINES = ("straight", "random")
NETWORKS = ("dqn", "d3qn", "drqn", "darqn")
POLICIES = (*NETWORKS, *BASELINES)
"""Controllers of ``--replay --policy``."""
