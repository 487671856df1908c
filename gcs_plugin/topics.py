"""Our flight bags' topic names, at the path the recorder and existing code import them from.

They live in :mod:`bags.topics`, below both the recorder and every bag reader (the real RGB-D sources
of :mod:`models.depth.real` read bags too); this module re-exports them unchanged.
"""

from __future__ import annotations

from bags.topics import (
    ACTION,
    ALL_TOPICS,
    ATTENTION,
    BATTERY,
    BODY_FRAME,
    CAMERA,
    CAMERA_FRAME,
    CMD_VEL,
    DEPTH,
    EVENT_KINDS,
    EVENT_NAME,
    EVENTS,
    LATENCY,
    ODOM_FRAME,
    ODOMETRY,
    Q_VALUES,
    RANGEFINDER,
    SUPERVISOR_STATE,
    Topic,
)

__all__ = [
    "ACTION", "ALL_TOPICS", "ATTENTION", "BATTERY", "BODY_FRAME", "CAMERA", "CAMERA_FRAME", "CMD_VEL", "DEPTH",
    "EVENTS", "EVENT_KINDS", "EVENT_NAME", "LATENCY", "ODOMETRY", "ODOM_FRAME", "Q_VALUES", "RANGEFINDER",
    "SUPERVISOR_STATE",
    "Topic",
]
