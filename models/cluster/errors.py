"""Errors raised by :mod:`models.cluster`."""

from __future__ import annotations


class ClusterError(Exception):
    """A Ray cluster cannot be used: unreachable, not installed, or its tasks disagree with the driver."""
