"""Errors raised by bag analysis."""

from __future__ import annotations

from bags.errors import BagError

AnalysisError = BagError
"""A bag cannot be analysed: the message names the bag (or topic, or option) and what is wrong with it.

The same class as the reader's :class:`bags.errors.BagError`, so that one ``except AnalysisError``
catches a bag that does not open as well as an analysis that fails, with the messages as they are.
Lower errors (rosbags, sqlite3, OS) are chained as the cause. ``uav-oa analyze`` prints the message as
one line and exits with 2.
"""
