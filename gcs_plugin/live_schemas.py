"""The schemas the live server advertises: each topic's ROS 2 message definition as ``ros2msg`` text.

The text is what rosbags stores in an MCAP bag for the same type (the definition, then every type it
uses after a ``MSG:`` line), from the Humble definitions the recorder writes (:data:`ROS_DISTRO_TYPES`),
so a client decodes a live message exactly as it decodes the bag's. Messages go out as CDR, the bag's
serialization.
"""

from __future__ import annotations

from rosbags.typesys import get_typestore
from rosbags.typesys.store import Typestore

from gcs_plugin.ros_messages import ROS_DISTRO_TYPES

SCHEMA_ENCODING = "ros2msg"
"""Foxglove's name for ROS 2 ``.msg`` text."""
MESSAGE_ENCODING = "cdr"
"""ROS 2's serialization (and the bag's)."""


def schema_text(msgtype: str, typestore: Typestore | None = None) -> str:
    """The ``ros2msg`` definition of ``msgtype`` (e.g. ``sensor_msgs/msg/Image``) with its dependencies.

    Raises ``KeyError`` for a type the typestore does not know.
    """
    store = typestore if typestore is not None else get_typestore(ROS_DISTRO_TYPES)
    if msgtype not in store.types:
        raise KeyError(f"no message type {msgtype!r} in the {ROS_DISTRO_TYPES.value} definitions")
    text, _md5 = store.generate_msgdef(msgtype, ros_version=2)
    return text
