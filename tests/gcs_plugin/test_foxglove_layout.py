"""``docs/foxglove-layout.json`` fits our topics: every panel names a topic we publish (live and in the bag),
with a type that panel can show, and every message path resolves to a field of that type (by the ROS 2
definitions the recorder writes and the live server advertises)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

from gcs_plugin import topics

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove-layout.json"
TYPES = {t.name: t.msgtype for t in topics.ALL_TOPICS}
STORE = get_typestore(Stores.ROS2_HUMBLE)

IMAGE_TYPES = {"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"}
"""What Foxglove's Image panel decodes (of the ROS 2 types)."""
THREE_D_TYPES = {"nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseArray",
                 "nav_msgs/msg/Path", "tf2_msgs/msg/TFMessage", "visualization_msgs/msg/MarkerArray"}
"""ROS 2 types the 3D panel draws (those we might publish)."""
NUMERIC = {"bool", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "float32", "float64",
           "byte", "char"}
STATE_VALUES = NUMERIC | {"string"}
PANELS_WE_NEED = {topics.CAMERA, topics.DEPTH, topics.Q_VALUES, topics.ATTENTION, topics.ACTION, topics.CMD_VEL,
                  topics.ODOMETRY, topics.SUPERVISOR_STATE, topics.BATTERY, topics.LATENCY, topics.RANGEFINDER}


def resolve(path: str) -> tuple[str, str]:
    """``/topic.a.b[0]`` -> ("base" or "array", the primitive type); AssertionError when it does not resolve."""
    topic, _, fields = path.partition(".")
    assert topic in TYPES, f"{path}: no topic {topic!r} (ours: {sorted(TYPES)})"
    msgtype = TYPES[topic]
    assert re.fullmatch(r"[A-Za-z_]\w*(\[\d+\])?(\.[A-Za-z_]\w*(\[\d+\])?)*", fields), f"{path}: not a message path"
    tokens = re.findall(r"([A-Za-z_]\w*)(\[\d+\])?", fields)
    kind, spec = Nodetype.NAME, msgtype
    for i, (name, index) in enumerate(tokens):
        assert kind == Nodetype.NAME, f"{path}: {name!r} is below a primitive"
        field = dict(STORE.fielddefs[spec][1]).get(name)
        assert field is not None, f"{path}: {spec} has no field {name!r}"
        kind, spec = field
        if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            (kind, spec), _n = spec
            if not index:
                assert i == len(tokens) - 1, f"{path}: {name} is an array: index it before going on"
                assert kind == Nodetype.BASE, path
                return "array", spec[0]
        else:
            assert not index, f"{path}: {name} is not an array"
    assert kind == Nodetype.BASE, f"{path}: ends on a message ({spec}), not a value"
    return "base", spec[0]


def leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert node["direction"] in ("row", "column")
    return leaves(node["first"]) + leaves(node["second"])


@pytest.fixture(scope="module")
def layout() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(LAYOUT.read_text(encoding="utf8"))
    return data


def test_the_layout_is_a_foxglove_layout_whose_tree_holds_every_panel_once(layout: dict[str, Any]) -> None:
    assert {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"} <= set(layout)
    panels = leaves(layout["layout"])
    assert len(panels) == len(set(panels)) and set(panels) == set(layout["configById"])


def test_every_panel_shows_a_topic_we_publish_with_a_type_it_accepts(layout: dict[str, Any]) -> None:
    shown: set[str] = set()
    for panel_id, config in layout["configById"].items():
        kind = panel_id.split("!", 1)[0]
        if kind == "Image":
            topic = config["imageMode"]["imageTopic"]
            assert TYPES.get(topic) in IMAGE_TYPES, (panel_id, topic, TYPES.get(topic))
            shown.add(topic)
        elif kind == "Plot":
            assert config["paths"], panel_id
            for series in config["paths"]:
                shape, primitive = resolve(series["value"])
                wanted = "array" if config.get("xAxisVal") == "index" else "base"
                assert (shape, primitive in NUMERIC) == (wanted, True), (panel_id, series["value"], shape, primitive)
                shown.add(series["value"].split(".", 1)[0])
        elif kind == "StateTransitions":
            for series in config["paths"]:
                shape, primitive = resolve(series["value"])
                assert shape == "base" and primitive in STATE_VALUES, (panel_id, series["value"])
                shown.add(series["value"].split(".", 1)[0])
        elif kind == "RawMessages":
            assert config["topicPath"] in TYPES, panel_id
            shown.add(config["topicPath"])
        elif kind == "3D":
            for topic, settings in config["topics"].items():
                assert TYPES.get(topic) in THREE_D_TYPES, (panel_id, topic, TYPES.get(topic))
                if settings.get("visible"):
                    shown.add(topic)
        else:
            pytest.fail(f"{panel_id}: a panel kind this test does not check")
    assert {t.name for t in PANELS_WE_NEED} <= shown, sorted({t.name for t in PANELS_WE_NEED} - shown)


def test_the_path_check_refuses_what_foxglove_would_not_show() -> None:
    assert resolve("/uav_oa/q_values.data[2]") == ("base", "float32")
    assert resolve("/uav_oa/attention.data") == ("array", "float32")
    assert resolve("/uav_oa/odom.pose.pose.position.x") == ("base", "float64")
    for bad in ("/uav_oa/q_values.values[0]", "/uav_oa/qvalues.data[0]", "/uav_oa/odom.pose", "/uav_oa/odom.pose[0]",
                "/uav_oa/latency_ms.data.x"):
        with pytest.raises(AssertionError):
            resolve(bad)
