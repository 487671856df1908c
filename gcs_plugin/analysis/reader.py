"""Bag reading for analysis, at the path existing code imports it from.

Opening bags (any ROS 1 / ROS 2 bag, damaged ones salvaged) lives in :mod:`bags.reader` and topic
kinds in :mod:`bags.kinds`, so that layers below this plugin (the real RGB-D sources of
:mod:`models.depth.real`) read bags too; this module re-exports them, with :class:`FlightBag` the
name analysis has always used for :class:`bags.reader.Bag`.
"""

from __future__ import annotations

from bags.kinds import KIND_TYPES, assign_kinds, find_kinds, normalize_type, parse_topic_overrides
from bags.reader import Bag, TopicSummary, read_bag

FlightBag = Bag
"""One recording, opened for reading (:class:`bags.reader.Bag`)."""

__all__ = [
    "KIND_TYPES", "Bag", "FlightBag", "TopicSummary", "assign_kinds", "find_kinds", "normalize_type",
    "parse_topic_overrides", "read_bag",
]
