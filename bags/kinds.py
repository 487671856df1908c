"""Topic kinds by message type: which topic of a bag is the camera, the depth, the odometry, ...

:func:`assign_kinds` is pure (tested on tables); :func:`find_kinds` only peeks at the first message of
each Image topic of an open bag.

Kinds (:data:`KINDS`) are found by message type, then by name (our topics of :mod:`bags.topics` first,
then MAVROS names such as ``/mavros/local_position/pose``, ``/mavros/altitude``, ``/mavros/battery``,
``/mavros/setpoint_velocity/cmd_vel``, ``/mavros/rangefinder/rangefinder``; a ``sensor_msgs/Range`` topic
named for another direction, such as ``/sonar_front``, is not the downward rangefinder); ``--topic KIND=NAME``
overrides (:func:`assign_kinds`). This module imports nothing heavy: a command line builds its ``--help``
from :data:`KINDS`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from bags import topics
from bags.errors import BagError

if TYPE_CHECKING:
    from bags.reader import Bag

KINDS = (
    "camera", "depth", "command", "velocity", "odometry", "pose", "altitude", "battery",
    "action", "q_values", "attention", "events", "state", "rangefinder",
)
"""What a topic can be used as (``--topic KIND=NAME``)."""

KIND_TYPES: dict[str, tuple[str, ...]] = {
    "camera": ("sensor_msgs/Image", "sensor_msgs/CompressedImage"),
    "depth": ("sensor_msgs/Image",),
    "command": ("geometry_msgs/TwistStamped", "geometry_msgs/Twist"),
    "velocity": ("geometry_msgs/TwistStamped", "geometry_msgs/Twist"),
    "odometry": ("nav_msgs/Odometry",),
    "pose": ("geometry_msgs/PoseStamped", "geometry_msgs/PoseWithCovarianceStamped"),
    "altitude": ("mavros_msgs/Altitude", "std_msgs/Float64", "std_msgs/Float32"),
    "battery": ("sensor_msgs/BatteryState",),
    "action": ("std_msgs/UInt8", "std_msgs/Int8", "std_msgs/Int32", "std_msgs/UInt32"),
    "q_values": ("std_msgs/Float32MultiArray", "std_msgs/Float64MultiArray"),
    "attention": ("std_msgs/Float32MultiArray", "std_msgs/Float64MultiArray"),
    "events": ("diagnostic_msgs/DiagnosticArray",),
    "state": ("mavros_msgs/State",),
    "rangefinder": ("sensor_msgs/Range",),
}
"""Message types (ROS 1 spelling) each kind accepts."""

OUR_TOPICS = {
    "camera": topics.CAMERA, "depth": topics.DEPTH, "command": topics.CMD_VEL, "odometry": topics.ODOMETRY,
    "battery": topics.BATTERY, "action": topics.ACTION, "q_values": topics.Q_VALUES, "attention": topics.ATTENTION,
    "events": topics.EVENTS, "rangefinder": topics.RANGEFINDER,
}
NOT_DOWNWARD = frozenset({"front", "forward", "rear", "back", "left", "right", "up", "upward", "top", "side"})
"""Name parts of a ``Range`` topic that faces elsewhere than down."""
DEPTH_ENCODINGS = frozenset({"32FC1", "16UC1", "mono16", "TYPE_32FC1", "TYPE_16UC1"})


def normalize_type(msgtype: str) -> str:
    """``sensor_msgs/msg/Image`` -> ``sensor_msgs/Image`` (ROS 1 spelling, for comparisons)."""
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return f"{parts[0]}/{parts[2]}"
    return msgtype


def _score(kind: str, name: str, msgtype: str, encoding: str | None) -> int | None:
    """How well topic ``name`` fits ``kind`` (higher is better), or None if it does not."""
    t = normalize_type(msgtype)
    lname = name.lower()
    ours = OUR_TOPICS.get(kind)
    if ours is not None and name == ours.name and normalize_type(ours.msgtype) == t:
        return 100
    if t not in KIND_TYPES[kind]:
        return None
    depthish = "depth" in lname or (encoding is not None and encoding in DEPTH_ENCODINGS)
    if kind == "state":
        return 10
    if kind == "camera":
        if depthish or "compresseddepth" in lname:
            return None
        return 10 + sum(k in lname for k in ("image", "color", "rgb", "camera"))
    if kind == "depth":
        if t != "sensor_msgs/Image" or not depthish:
            return None
        return 10 + ("depth" in lname)
    if kind == "command":
        if any(k in lname for k in ("cmd", "setpoint")):
            return 10
        if "velocity" in lname or "odom" in lname:
            return None
        return 1
    if kind == "velocity":
        if "setpoint" in lname or "cmd" in lname:
            return None
        return 10 if "velocity" in lname else None
    if kind in ("odometry", "pose"):
        if "setpoint" in lname or "target" in lname:
            return None
        return 10 + ("local_position" in lname) + ("odom" in lname) + ("pose" in lname)
    if kind == "altitude":
        if t == "mavros_msgs/Altitude":
            return 10
        return 5 if "rel_alt" in lname or "altitude" in lname else None
    if kind == "battery":
        return 10 + ("battery" in lname)
    if kind == "rangefinder":
        parts = set(re.split(r"[/_\-.]+", lname))
        if parts & NOT_DOWNWARD:
            return None
        return 10 + ("rangefinder" in lname) + ("down" in lname) + ("distance" in lname)
    return None  # action, q_values, attention, events: our topics only (or --topic)


def assign_kinds(
    types: Mapping[str, str],
    counts: Mapping[str, int],
    encodings: Mapping[str, str] | None = None,
    overrides: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """Kind -> topic name, for the kinds the bag has (pure: tested on tables).

    ``types`` maps topic -> message type, ``counts`` topic -> message count (ties go to the topic with
    more messages), ``encodings`` topic -> the first Image's encoding, ``overrides`` kind -> topic
    (``--topic``; checked against :data:`KIND_TYPES`, raising :class:`BagError`).
    """
    encodings = encodings or {}
    chosen: dict[str, str] = {}
    for kind, name in (overrides or {}).items():
        if kind not in KINDS:
            raise BagError(f"--topic {kind}={name}: unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
        if name not in types:
            raise BagError(f"--topic {kind}={name}: the bag has no topic {name!r}")
        if normalize_type(types[name]) not in KIND_TYPES[kind]:
            raise BagError(
                f"--topic {kind}={name}: the topic has type {types[name]}, which analyze cannot use as {kind} "
                f"(it takes {', '.join(KIND_TYPES[kind])})"
            )
        chosen[kind] = name
    taken = set(chosen.values())
    for kind in KINDS:
        if kind in chosen:
            continue
        best: tuple[int, int, str] | None = None
        for name, msgtype in types.items():
            if name in taken:
                continue
            score = _score(kind, name, msgtype, encodings.get(name))
            if score is None:
                continue
            key = (score, counts.get(name, 0), name)
            if best is None or key[:2] > best[:2]:
                best = key
        if best is not None:
            chosen[kind] = best[2]
            taken.add(best[2])
    return chosen


def find_kinds(bag: Bag, overrides: Mapping[str, str] | None = None) -> dict[str, str]:
    """:func:`assign_kinds` for an open bag (peeks at the first message of each Image topic)."""
    types = {name: t for name, t in bag.topic_types().items() if name not in bag.undefined_topics()}
    encodings: dict[str, str] = {}
    for name, msgtype in types.items():
        if normalize_type(msgtype) == "sensor_msgs/Image":
            msg = bag.first_message(name)
            if msg is not None:
                encodings[name] = str(msg.encoding)
    return assign_kinds(types, bag.topic_counts(), encodings, overrides)


def parse_topic_overrides(items: Sequence[str]) -> dict[str, str]:
    """``["camera=/cam/image", ...]`` -> ``{"camera": "/cam/image"}``; BagError on a malformed item."""
    out: dict[str, str] = {}
    for item in items:
        kind, sep, name = item.partition("=")
        if not sep or not kind or not name:
            raise BagError(f"--topic {item!r}: expected KIND=NAME, e.g. camera=/camera/image_raw")
        if kind not in KINDS:
            raise BagError(f"--topic {item}: unknown kind {kind!r}; choose one of {', '.join(KINDS)}")
        out[kind] = name
    return out
