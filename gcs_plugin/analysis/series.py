"""Topics of an open bag -> time series (numpy arrays, log times in ns) that the metrics and plots use.

Conventions of the result (:class:`FlightData`): positions are ENU metres in the bag's world frame
(ours and MAVROS' ``local_position`` are ENU already); velocities are world-frame where the message
allows it (Odometry twists are rotated out of the body frame with the pose's orientation); yaw is ENU
(counter-clockwise from east) in radians; commands are ROS FLU ``(vx, vy, vz, wz)``; battery current
has the ROS sign (negative while discharging). Camera frames are not kept (see :func:`iter_frames`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from bags import topics
from bags.images import stamp_ns
from bags.kinds import find_kinds
from bags.reader import Bag
from flight.actions import Action
from flight.frames import Quaternion, rotate, yaw_from_quaternion
from flight.height import range_distance

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
U8 = npt.NDArray[np.uint8]
F32 = npt.NDArray[np.float32]

TURN_THRESHOLD_RAD_S = math.radians(5.0)
"""A command turns (LEFT/RIGHT) when its yaw rate exceeds this; else it is STRAIGHT."""


@dataclass(frozen=True)
class Event:
    """One of our diagnostics events."""

    t_ns: int
    kind: str
    message: str
    level: int
    values: dict[str, str]


def _empty_i() -> I64:
    return np.zeros(0, dtype=np.int64)


def _empty_f(cols: int = 0) -> F64:
    return np.zeros((0, cols) if cols else 0, dtype=np.float64)


@dataclass
class FlightData:
    """Everything analysis reads from one recording."""

    name: str
    ros_version: int
    start_ns: int | None
    end_ns: int | None
    kinds: dict[str, str]
    """Kind -> topic used."""
    topic_types: dict[str, str]
    topic_counts: dict[str, int]
    camera_t: I64 = field(default_factory=_empty_i)
    camera_stamp: I64 = field(default_factory=_empty_i)
    depth_t: I64 = field(default_factory=_empty_i)
    depth_min_m: F64 = field(default_factory=_empty_f)
    command_t: I64 = field(default_factory=_empty_i)
    command_stamp: I64 = field(default_factory=_empty_i)
    """Header stamps of stamped commands (0 where unknown): ours are the decision frame's receive time."""
    command: F64 = field(default_factory=lambda: _empty_f(4))
    position_t: I64 = field(default_factory=_empty_i)
    position: F64 = field(default_factory=lambda: _empty_f(3))
    yaw: F64 = field(default_factory=_empty_f)
    velocity_t: I64 = field(default_factory=_empty_i)
    velocity: F64 = field(default_factory=lambda: _empty_f(3))
    velocity_world: bool = True
    angular_z: F64 = field(default_factory=_empty_f)
    """Yaw rate (rad/s) at ``velocity_t`` (NaN where unknown)."""
    altitude_t: I64 = field(default_factory=_empty_i)
    altitude: F64 = field(default_factory=_empty_f)
    rangefinder_t: I64 = field(default_factory=_empty_i)
    rangefinder_m: F64 = field(default_factory=_empty_f)
    """Downward rangefinder readings (slant metres); a reading at or below the sensor's minimum is that
    minimum (the vehicle on the floor), one at or beyond its maximum, or not finite, is left out."""
    battery_t: I64 = field(default_factory=_empty_i)
    voltage: F64 = field(default_factory=_empty_f)
    current: F64 = field(default_factory=_empty_f)
    percentage: F64 = field(default_factory=_empty_f)
    action_t: I64 = field(default_factory=_empty_i)
    actions: I64 = field(default_factory=_empty_i)
    action_source: str | None = None
    """``"topic"`` (our action topic), ``"command"`` (inferred from the yaw rate of commands) or None."""
    q_t: I64 = field(default_factory=_empty_i)
    q_values: F64 = field(default_factory=lambda: _empty_f(3))
    attention_t: I64 = field(default_factory=_empty_i)
    attention: F64 = field(default_factory=lambda: _empty_f(1))
    events: list[Event] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    armed_t: I64 = field(default_factory=_empty_i)
    armed: npt.NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    """Arming state changes: our ``armed`` events, else a MAVROS ``mavros_msgs/State`` topic."""
    armed_source: str | None = None
    ground_z_m: float | None = None
    """The take-off point's height (ENU z) in the odometry's frame, where the bag records it."""
    salvage: dict[str, Any] | None = None
    """``{read, expected, lost, source_of_expected}`` where the bag was salvaged (see the reader)."""
    warnings: list[str] = field(default_factory=list)
    """Notes on doubtful input (metadata that disagrees with the messages, unrelated bags together)."""

    def rel(self, t_ns: npt.ArrayLike) -> F64:
        """Log times as seconds since the start of the bag."""
        start = self.start_ns or 0
        return (np.asarray(t_ns, dtype=np.int64) - start).astype(np.float64) * 1e-9


# ---- message helpers ------------------------------------------------------------------------------
def decode_depth(msg: Any) -> F32:
    """A depth ``sensor_msgs/Image`` as float32 metres (H, W); no return (0 or NaN) -> ``inf``."""
    enc = str(msg.encoding).upper().removeprefix("TYPE_")
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    order = ">" if int(msg.is_bigendian) else "<"
    if enc == "32FC1":
        dtype, scale = np.dtype(f"{order}f4"), 1.0
    elif enc in ("16UC1", "MONO16"):
        dtype, scale = np.dtype(f"{order}u2"), 1e-3
    else:
        raise ValueError(f"image encoding {msg.encoding!r} is not a depth image")
    step = int(msg.step) or w * dtype.itemsize
    rows = data[: h * step].reshape(h, step)[:, : w * dtype.itemsize]
    depth = np.ascontiguousarray(rows).view(dtype).reshape(h, w).astype(np.float32) * np.float32(scale)
    depth[~(depth > 0)] = np.inf
    return depth


def range_reading(distance_m: float, min_m: float, max_m: float) -> float | None:
    """A ``sensor_msgs/Range`` reading as the altitude hold reads it (:func:`flight.height.range_distance`, before
    the tilt); a ``max_range`` of 0 or less says no maximum."""
    return range_distance(distance_m, min_m, max_m if max_m > 0 else math.inf)


def action_from_twist(wz: float, threshold: float = TURN_THRESHOLD_RAD_S) -> Action:
    """STRAIGHT/LEFT/RIGHT of a FLU yaw rate (ROS: positive ``angular.z`` turns left)."""
    if wz > threshold:
        return Action.LEFT
    if wz < -threshold:
        return Action.RIGHT
    return Action.STRAIGHT


def _twist(msg: Any) -> Any:
    return msg.twist if hasattr(msg, "twist") else msg


# ---- extraction -----------------------------------------------------------------------------------
def load_flight(bag: Bag, overrides: dict[str, str] | None = None) -> FlightData:
    """Read every series analysis uses from an open bag."""
    kinds = find_kinds(bag, overrides)
    data = FlightData(
        name=bag.name, ros_version=bag.ros_version, start_ns=bag.start_ns, end_ns=bag.end_ns, kinds=kinds,
        topic_types=bag.topic_types(), topic_counts=bag.topic_counts(),
    )
    if "camera" in kinds:
        t, s = [], []
        for ts, msg in bag.messages(kinds["camera"]):
            t.append(ts)
            s.append(stamp_ns(msg))
        data.camera_t, data.camera_stamp = np.asarray(t, np.int64), np.asarray(s, np.int64)
    if "depth" in kinds:
        t, mins = [], []
        for ts, msg in bag.messages(kinds["depth"]):
            try:
                depth = decode_depth(msg)
            except ValueError:
                continue
            finite = depth[np.isfinite(depth)]
            t.append(ts)
            mins.append(float(finite.min()) if finite.size else math.inf)
        data.depth_t, data.depth_min_m = np.asarray(t, np.int64), np.asarray(mins, np.float64)
    if "command" in kinds:
        t, s, cmd = [], [], []
        for ts, msg in bag.messages(kinds["command"]):
            tw = _twist(msg)
            t.append(ts)
            s.append(stamp_ns(msg))
            cmd.append((tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z))
        data.command_t, data.command_stamp = np.asarray(t, np.int64), np.asarray(s, np.int64)
        data.command = np.asarray(cmd, np.float64).reshape(-1, 4)
    _load_motion(bag, kinds, data)
    if "altitude" in kinds:
        t, alt = [], []
        for ts, msg in bag.messages(kinds["altitude"]):
            if hasattr(msg, "local"):
                value = float(msg.local) if math.isfinite(float(msg.local)) else float(msg.relative)
            else:
                value = float(msg.data)
            t.append(ts)
            alt.append(value)
        data.altitude_t, data.altitude = np.asarray(t, np.int64), np.asarray(alt, np.float64)
    if data.altitude_t.size == 0 and data.position_t.size:
        data.altitude_t, data.altitude = data.position_t.copy(), data.position[:, 2].copy()
    if "rangefinder" in kinds:
        t, dist = [], []
        for ts, msg in bag.messages(kinds["rangefinder"]):
            reading = range_reading(float(msg.range), float(msg.min_range), float(msg.max_range))
            if reading is not None:
                t.append(ts)
                dist.append(reading)
        data.rangefinder_t, data.rangefinder_m = np.asarray(t, np.int64), np.asarray(dist, np.float64)
    if "battery" in kinds:
        t, v, c, p = [], [], [], []
        for ts, msg in bag.messages(kinds["battery"]):
            t.append(ts)
            v.append(float(msg.voltage))
            c.append(float(msg.current))
            p.append(float(msg.percentage))
        data.battery_t = np.asarray(t, np.int64)
        data.voltage, data.current, data.percentage = (np.asarray(x, np.float64) for x in (v, c, p))
    if "action" in kinds:
        t, acts = [], []
        for ts, msg in bag.messages(kinds["action"]):
            if int(msg.data) in (0, 1, 2):
                t.append(ts)
                acts.append(int(msg.data))
        data.action_t, data.actions, data.action_source = np.asarray(t, np.int64), np.asarray(acts, np.int64), "topic"
    elif data.command_t.size:
        data.action_t = data.command_t.copy()
        data.actions = np.asarray([int(action_from_twist(wz)) for wz in data.command[:, 3]], np.int64)
        data.action_source = "command"
    for kind, attr_t, attr_v in (("q_values", "q_t", "q_values"), ("attention", "attention_t", "attention")):
        if kind in kinds:
            t, rows = [], []
            for ts, msg in bag.messages(kinds[kind]):
                t.append(ts)
                rows.append(np.asarray(msg.data, np.float64))
            width = max((r.size for r in rows), default=0)
            arr = np.full((len(rows), width), np.nan)
            for i, r in enumerate(rows):
                arr[i, : r.size] = r
            setattr(data, attr_t, np.asarray(t, np.int64))
            setattr(data, attr_v, arr)
    if "events" in kinds:
        for ts, msg in bag.messages(kinds["events"]):
            for status in msg.status:
                values = {str(kv.key): str(kv.value) for kv in status.values}
                if status.name != topics.EVENT_NAME and "kind" not in values:
                    continue
                kind = values.pop("kind", "state")
                data.events.append(Event(ts, kind, str(status.message), int(status.level), values))
    _load_arming(bag, kinds, data)
    data.skipped = bag.finish()
    data.salvage = None if bag.salvage_counts is None else dict(bag.salvage_counts)
    data.warnings = list(bag.warnings)
    return data


def _load_arming(bag: Bag, kinds: dict[str, str], data: FlightData) -> None:
    """Arming changes and the take-off point: our events first, else the MAVROS state topic."""
    t: list[int] = []
    armed: list[bool] = []
    for e in data.events:
        if "armed" in e.values:
            t.append(e.t_ns)
            armed.append(e.values["armed"].lower() == "true")
        if "ground_z_m" in e.values and data.ground_z_m is None:
            with contextlib.suppress(ValueError):
                data.ground_z_m = -float(e.values["ground_z_m"])  # recorded as NED z
    source = "events" if t else None
    if not t and "state" in kinds:
        last: bool | None = None
        for ts, msg in bag.messages(kinds["state"]):
            a = bool(msg.armed)
            if a != last:
                t.append(ts)
                armed.append(a)
                last = a
        source = kinds["state"] if t else None
    order = np.argsort(np.asarray(t, np.int64), kind="stable")
    data.armed_t = np.asarray(t, np.int64)[order]
    data.armed = np.asarray(armed, bool)[order]
    data.armed_source = source


def _load_motion(bag: Bag, kinds: dict[str, str], data: FlightData) -> None:
    t: list[int] = []
    pos: list[tuple[float, float, float]] = []
    yaw: list[float] = []
    vt: list[int] = []
    vel: list[tuple[float, float, float]] = []
    wz: list[float] = []
    if "odometry" in kinds:
        for ts, msg in bag.messages(kinds["odometry"]):
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            quat = Quaternion(float(q.w), float(q.x), float(q.y), float(q.z))
            if not any(quat):
                quat = Quaternion(1.0, 0.0, 0.0, 0.0)
            t.append(ts)
            pos.append((float(p.x), float(p.y), float(p.z)))
            yaw.append(yaw_from_quaternion(quat))
            lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
            vt.append(ts)
            vel.append(rotate(quat, (float(lin.x), float(lin.y), float(lin.z))))
            wz.append(float(ang.z))
    elif "pose" in kinds:
        for ts, msg in bag.messages(kinds["pose"]):
            pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
            p, q = pose.position, pose.orientation
            t.append(ts)
            pos.append((float(p.x), float(p.y), float(p.z)))
            yaw.append(yaw_from_quaternion(Quaternion(float(q.w), float(q.x), float(q.y), float(q.z))))
    if "velocity" in kinds and not vt:
        world = "body" not in kinds["velocity"].lower()
        for ts, msg in bag.messages(kinds["velocity"]):
            tw = _twist(msg)
            vt.append(ts)
            vel.append((float(tw.linear.x), float(tw.linear.y), float(tw.linear.z)))
            wz.append(float(tw.angular.z))
        data.velocity_world = world
    data.position_t = np.asarray(t, np.int64)
    data.position = np.asarray(pos, np.float64).reshape(-1, 3)
    data.yaw = np.asarray(yaw, np.float64)
    data.velocity_t = np.asarray(vt, np.int64)
    data.velocity = np.asarray(vel, np.float64).reshape(-1, 3)
    data.angular_z = np.asarray(wz, np.float64)


def iter_frames(bag: Bag, topic: str) -> Iterator[tuple[int, int, Any]]:
    """``(log_time_ns, header_stamp_ns, message)`` of a camera topic; decode with :func:`decode_image`."""
    for ts, msg in bag.messages(topic):
        yield ts, stamp_ns(msg), msg
