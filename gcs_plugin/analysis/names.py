"""Names the command line needs before anything heavy is imported (``uav-oa --help`` stays fast)."""

from __future__ import annotations

from bags.kinds import KINDS

__all__ = ["BASELINES", "KINDS", "NETWORKS", "POLICIES"]

BASELINES = ("straight", "random")
NETWORKS = ("dqn", "d3qn", "drqn", "darqn")
POLICIES = (*NETWORKS, *BASELINES)
"""Controllers of ``--replay --policy``."""
