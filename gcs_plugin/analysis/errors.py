"""Errors raised by bag analysis."""

from __future__ import annotations

from gcs_plugin.errors import PluginError


class AnalysisError(PluginError):
    """A bag cannot be analysed: the message names the bag (or topic) and what is wrong with it.

    Lower errors (rosbags, sqlite3, OS) are chained as the cause. ``uav-oa analyze`` prints the message
    as one line and exits with 2.
    """
