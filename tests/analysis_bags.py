"""Bags for the analysis tests, written with rosbags' own writers (ROS 1 Noetic, ROS 2 Humble, sqlite3, MCAP).

One known flight (:data:`FLIGHT`) is written in several dialects, so every metric can be checked against
numbers worked out by hand:

* t = 0..10 s east at 1 m/s, (0,0) -> (10,0); t = 10..14 s hover at (10,0); t = 14..19 s north at
  1 m/s -> (10,5): path length 15 m; altitude 1.2 m.
* decisions every 0.2 s: STRAIGHT, except L R L R at 2.0-2.6 s while moving (2 m: no wobble),
  alternating L/R for 10.0-13.8 s while hovering (one wobble), STRAIGHT at 14.0 s, LEFT 14.2-14.8 s:
  wobble count 1.
* battery at 1 Hz, 16 V, current -10 A for t <= 10 s and +5 A (charging) from 11 s: discharged energy
  = 10 s x 160 W + 1 s x (160 + 0) / 2 W = 1680 J = 0.46667 Wh; 0.031111 Wh/m.
* camera 30 fps, no frames in (5.0, 6.0) s: one gap; depth 10 fps with its minimum 0.8 m at t = 12 s.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from flight.actions import Action

T0 = 1_700_000_000_000_000_000
"""Bag start (ns)."""
DECISION_S = 0.2
PATH_LENGTH_M = 15.0
ENERGY_WH = 1680.0 / 3600.0
WOBBLES = 1
MIN_DEPTH_M = 0.8
MIN_DEPTH_T_S = 12.0
TURN_RAD_S = math.radians(45.0)

MAVROS_ALTITUDE = """std_msgs/Header header
float32 monotonic
float32 amsl
float32 local
float32 relative
float32 terrain
float32 bottom_clearance
"""


def ns(t_s: float) -> int:
    return T0 + round(t_s * 1e9)


def position(t: float) -> tuple[float, float, float]:
    if t <= 10.0:
        return (t, 0.0, 1.2)
    if t <= 14.0:
        return (10.0, 0.0, 1.2)
    return (10.0, min(t, 19.0) - 14.0, 1.2)


def velocity(t: float) -> tuple[float, float, float]:
    if t < 10.0:
        return (1.0, 0.0, 0.0)
    if t < 14.0:
        return (0.0, 0.0, 0.0)
    return (0.0, 1.0, 0.0) if t < 19.0 else (0.0, 0.0, 0.0)


def yaw(t: float) -> float:
    return 0.0 if t < 14.0 else math.pi / 2


def action(k: int) -> Action:
    """The action of decision ``k`` (at ``k * 0.2`` s)."""
    if 10 <= k <= 13:  # 2.0-2.6 s, moving
        return Action.LEFT if k % 2 == 0 else Action.RIGHT
    if 50 <= k <= 69:  # 10.0-13.8 s, hovering
        return Action.LEFT if k % 2 == 0 else Action.RIGHT
    if 71 <= k <= 74:  # 14.2-14.8 s
        return Action.LEFT
    return Action.STRAIGHT


DECISIONS = 95
"""Decisions 0..94 (0..18.8 s)."""


def camera_times() -> list[float]:
    return [i / 30 for i in range((19 * 30) + 1) if not 5.0 < i / 30 < 6.0]


def rgb_frame(i: int, w: int = 64, h: int = 48) -> np.ndarray:
    """A deterministic colour frame: a bright bar whose position depends on ``i``."""
    img = np.full((h, w, 3), 40, dtype=np.uint8)
    x = (i * 3) % w
    img[:, x : x + 8] = (230, 200, 30)
    img[: h // 2, : w // 3] = (i * 7) % 255
    return img


def depth_frame(t: float, w: int = 32, h: int = 24) -> np.ndarray:
    d = np.full((h, w), 5.0, dtype=np.float32)
    d[0, 0] = np.inf
    d[h // 2, w // 2] = MIN_DEPTH_M if abs(t - MIN_DEPTH_T_S) < 1e-6 else 2.0
    return d


def battery_current(t: float) -> float:
    return -10.0 if t <= 10.0 else 5.0


# ---- message builders -------------------------------------------------------------------------------
@dataclass
class Msgs:
    """Builds messages of one typestore (ROS 1 headers have ``seq``)."""

    store: Any
    ros1: bool

    def t(self, name: str, **kw: Any) -> Any:
        return self.store.types[name](**kw)

    def header(self, stamp: int, frame: str = "map") -> Any:
        time = self.t("builtin_interfaces/msg/Time", sec=stamp // 10**9, nanosec=stamp % 10**9)
        if self.ros1:
            return self.t("std_msgs/msg/Header", seq=0, stamp=time, frame_id=frame)
        return self.t("std_msgs/msg/Header", stamp=time, frame_id=frame)

    def vec(self, x: float, y: float, z: float) -> Any:
        return self.t("geometry_msgs/msg/Vector3", x=x, y=y, z=z)

    def twist(self, vx: float, wz: float) -> Any:
        return self.t("geometry_msgs/msg/Twist", linear=self.vec(vx, 0.0, 0.0), angular=self.vec(0.0, 0.0, wz))

    def pose(self, p: tuple[float, float, float], yaw_rad: float) -> Any:
        q = self.t("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=math.sin(yaw_rad / 2), w=math.cos(yaw_rad / 2))
        return self.t("geometry_msgs/msg/Pose", position=self.t("geometry_msgs/msg/Point", x=p[0], y=p[1], z=p[2]),
                      orientation=q)

    def pose_stamped(self, stamp: int, t_s: float) -> Any:
        pose = self.pose(position(t_s), yaw(t_s))
        return self.t("geometry_msgs/msg/PoseStamped", header=self.header(stamp), pose=pose)

    def odometry(self, stamp: int, t_s: float) -> Any:
        vx, vy, vz = velocity(t_s)
        c, s = math.cos(yaw(t_s)), math.sin(yaw(t_s))
        body = (c * vx + s * vy, -s * vx + c * vy, vz)  # world -> body (yaw only)
        cov = np.zeros(36, dtype=np.float64)
        return self.t(
            "nav_msgs/msg/Odometry", header=self.header(stamp, "odom"), child_frame_id="base_link",
            pose=self.t("geometry_msgs/msg/PoseWithCovariance", pose=self.pose(position(t_s), yaw(t_s)),
                        covariance=cov),
            twist=self.t("geometry_msgs/msg/TwistWithCovariance",
                         twist=self.t("geometry_msgs/msg/Twist", linear=self.vec(*body), angular=self.vec(0, 0, 0)),
                         covariance=cov),
        )

    def twist_stamped(self, stamp: int, vx: float, wz: float) -> Any:
        return self.t("geometry_msgs/msg/TwistStamped", header=self.header(stamp), twist=self.twist(vx, wz))

    def battery(self, stamp: int, voltage: float, current: float) -> Any:
        f32 = np.zeros(0, dtype=np.float32)
        kw: dict[str, Any] = dict(
            header=self.header(stamp), voltage=voltage, temperature=math.nan, current=current, charge=math.nan,
            capacity=math.nan, design_capacity=math.nan, percentage=0.5, power_supply_status=2,
            power_supply_health=0, power_supply_technology=0, present=True, cell_voltage=f32, cell_temperature=f32,
            location="", serial_number="",
        )
        return self.t("sensor_msgs/msg/BatteryState", **kw)

    def image(self, stamp: int, rgb: np.ndarray, frame: str = "camera") -> Any:
        h, w, _ = rgb.shape
        return self.t("sensor_msgs/msg/Image", header=self.header(stamp, frame), height=h, width=w, encoding="rgb8",
                      is_bigendian=0, step=3 * w, data=np.frombuffer(rgb.tobytes(), dtype=np.uint8))

    def compressed(self, stamp: int, rgb: np.ndarray) -> Any:
        ok, buf = cv2.imencode(".png", rgb[:, :, ::-1])
        assert ok
        return self.t("sensor_msgs/msg/CompressedImage", header=self.header(stamp, "camera"), format="png",
                      data=np.asarray(buf, dtype=np.uint8).reshape(-1))

    def depth_32f(self, stamp: int, depth: np.ndarray) -> Any:
        h, w = depth.shape
        return self.t("sensor_msgs/msg/Image", header=self.header(stamp, "camera"), height=h, width=w,
                      encoding="32FC1", is_bigendian=0, step=4 * w,
                      data=np.frombuffer(depth.astype("<f4").tobytes(), dtype=np.uint8))

    def depth_16u(self, stamp: int, depth: np.ndarray) -> Any:
        h, w = depth.shape
        mm = np.where(np.isfinite(depth), depth * 1000.0, 0).astype("<u2")
        return self.t("sensor_msgs/msg/Image", header=self.header(stamp, "camera"), height=h, width=w,
                      encoding="16UC1", is_bigendian=0, step=2 * w, data=np.frombuffer(mm.tobytes(), dtype=np.uint8))

    def altitude(self, stamp: int, local: float) -> Any:
        return self.t("mavros_msgs/msg/Altitude", header=self.header(stamp), monotonic=local, amsl=100.0 + local,
                      local=local, relative=local, terrain=math.nan, bottom_clearance=math.nan)


Stream = tuple[str, str, list[tuple[int, Any]]]
"""(topic, message type, [(log time ns, message)])."""


def flight_streams(m: Msgs, dialect: str) -> list[Stream]:
    """The known flight's topics in a dialect: ``mavros`` (ROS 1), ``ros2`` (Humble, generic names)."""
    cam = [(ns(t), i) for i, t in enumerate(camera_times())]
    depth_t = [k / 10 for k in range(0, 191)]
    decisions = [(k * DECISION_S, action(k)) for k in range(DECISIONS)]
    wz = {Action.STRAIGHT: 0.0, Action.LEFT: TURN_RAD_S, Action.RIGHT: -TURN_RAD_S}
    vx = {Action.STRAIGHT: 1.0, Action.LEFT: 0.5, Action.RIGHT: 0.5}
    pose_t = [k / 10 for k in range(0, 191)]
    batt_t = list(range(0, 20))
    if dialect == "mavros":
        return [
            ("/camera/image_raw", "sensor_msgs/msg/Image", [(s, m.image(s, rgb_frame(i))) for s, i in cam]),
            ("/camera/depth/image_rect", "sensor_msgs/msg/Image",
             [(ns(t), m.depth_32f(ns(t), depth_frame(t))) for t in depth_t]),
            ("/mavros/local_position/pose", "geometry_msgs/msg/PoseStamped",
             [(ns(t), m.pose_stamped(ns(t), t)) for t in pose_t]),
            ("/mavros/local_position/velocity_local", "geometry_msgs/msg/TwistStamped",
             [(ns(t), m.twist_stamped(ns(t), velocity(t)[0], 0.0)) for t in pose_t]),
            ("/mavros/altitude", "mavros_msgs/msg/Altitude", [(ns(t), m.altitude(ns(t), 1.2)) for t in pose_t[::2]]),
            ("/mavros/battery", "sensor_msgs/msg/BatteryState",
             [(ns(t), m.battery(ns(t), 16.0, battery_current(t))) for t in batt_t]),
            ("/mavros/setpoint_velocity/cmd_vel", "geometry_msgs/msg/TwistStamped",
             [(ns(t) + 1000, m.twist_stamped(ns(t), vx[a], wz[a])) for t, a in decisions]),
        ]
    return [
        ("/camera/image/compressed", "sensor_msgs/msg/CompressedImage",
         [(s, m.compressed(s, rgb_frame(i))) for s, i in cam]),
        ("/camera/depth/image_raw", "sensor_msgs/msg/Image",
         [(ns(t), m.depth_16u(ns(t), depth_frame(t))) for t in depth_t]),
        ("/odom", "nav_msgs/msg/Odometry", [(ns(t), m.odometry(ns(t), t)) for t in pose_t]),
        ("/battery_state", "sensor_msgs/msg/BatteryState",
         [(ns(t), m.battery(ns(t), 16.0, battery_current(t))) for t in batt_t]),
        ("/cmd_vel", "geometry_msgs/msg/Twist", [(ns(t) + 1000, m.twist(vx[a], wz[a])) for t, a in decisions]),
    ]


def ros1_store() -> Any:
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(MAVROS_ALTITUDE, "mavros_msgs/msg/Altitude"))
    return store


def ros2_store() -> Any:
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(MAVROS_ALTITUDE, "mavros_msgs/msg/Altitude"))
    return store


def _ordered(streams: Iterable[Stream]) -> list[tuple[int, str, Any]]:
    items = [(ts, topic, msg) for topic, _, msgs in streams for ts, msg in msgs]
    items.sort(key=lambda x: x[0])
    return items


def write_ros1(path: Path, streams: list[Stream], store: Any | None = None) -> Path:
    store = store or ros1_store()
    with Writer1(path) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=store) for topic, msgtype, _ in streams}
        types = {topic: msgtype for topic, msgtype, _ in streams}
        for ts, topic, msg in _ordered(streams):
            writer.write(conns[topic], ts, store.serialize_ros1(msg, types[topic]))
    return path


def write_ros2(path: Path, streams: list[Stream], storage: str = "sqlite3", store: Any | None = None,
               extra: Callable[[Writer2], None] | None = None) -> Path:
    store = store or ros2_store()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer2(path, version=9, storage_plugin=plugin) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=store) for topic, msgtype, _ in streams}
        types = {topic: msgtype for topic, msgtype, _ in streams}
        if extra is not None:
            extra(writer)
        for ts, topic, msg in _ordered(streams):
            writer.write(conns[topic], ts, store.serialize_cdr(msg, types[topic]))
    return path


def mavros_bag(path: Path) -> Path:
    return write_ros1(path, flight_streams(Msgs(ros1_store(), True), "mavros"))


def ros2_bag(path: Path, storage: str = "sqlite3") -> Path:
    return write_ros2(path, flight_streams(Msgs(ros2_store(), False), "ros2"), storage)


# ---- a flight recorded by our BagRecorder -------------------------------------------------------------
def scene_frame(i: int, w: int = 96, h: int = 72) -> np.ndarray:
    """Frames whose bright side wanders (so a brightness controller turns both ways)."""
    rng = np.random.default_rng(i // 4)
    img = np.full((h, w, 3), 60, dtype=np.uint8)
    x = int(rng.integers(0, w - 24))
    img[:, x : x + 24] = (250, 250, 250)
    img[h // 3 : h // 2, :] = (i * 5) % 200
    return img


def decode_jpeg(jpeg: bytes) -> np.ndarray:
    """RGB of a JPEG, exactly as analysis decodes it."""
    return np.ascontiguousarray(cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1])


def our_flight(path: Path, depth_fn: Callable[[np.ndarray], np.ndarray], controller: Any, seconds: float = 6.0,
               storage: str = "mcap") -> list[int]:
    """Fly ``controller`` over :func:`scene_frame` at 30 fps with decisions every 6th frame (0.2 s), recording
    every topic with :class:`gcs_plugin.recorder.BagRecorder`; the decisions see the JPEG the bag stores.
    Returns the recorded actions."""
    from flight.commands import CommandConfig, action_to_command
    from flight.observation import History, depth_to_observation
    from gcs_plugin.recorder import BagRecorder, RecorderConfig

    history = History()
    controller.reset()
    actions: list[int] = []
    x, y, heading = 0.0, 0.0, 0.0
    cfg = CommandConfig()
    with BagRecorder(path, RecorderConfig(storage=storage)) as rec:  # type: ignore[arg-type]
        rec.record_event("state", "offboard", log_time_ns=T0)
        for i in range(int(seconds * 30)):
            t = T0 + i * 33_333_333
            _, buf = cv2.imencode(".jpg", scene_frame(i)[:, :, ::-1])
            jpeg = buf.tobytes()
            rec.record_camera(jpeg, t, log_time_ns=t + 1_000_000)
            rgb = decode_jpeg(jpeg)
            depth = depth_fn(rgb)
            rec.record_depth(depth, t, log_time_ns=t + 5_000_000)
            rec.record_odometry((x, y, 1.2), (math.cos(heading), math.sin(heading), 0.0), heading,
                                log_time_ns=t + 2_000_000)
            if i % 30 == 0:
                rec.record_battery(16.0 - i * 0.001, 12.0, 0.8, t, log_time_ns=t + 3_000_000)
            if i % 6 == 0:
                history.push(depth_to_observation(depth))
                act = controller.act(history)
                actions.append(int(act))
                sent = t + 15_000_000
                rec.record_command(action_to_command(act, 1.2, cfg), t, log_time_ns=sent)
                rec.record_action(act, log_time_ns=sent)
                rec.record_q_values([0.0, 0.1 * int(act), -0.1], log_time_ns=sent)
                rec.record_attention(np.full(10, 0.1), log_time_ns=sent)
            x += 1.0 / 30  # east at 1 m/s
            if i == 90:
                rec.record_event("collision", "hit a box", {"x": round(x, 2)}, log_time_ns=t)
            if i == 120:
                rec.record_event("failsafe", "stale frame: hover", {"age_s": 0.4}, log_time_ns=t)
    return actions


def analyze(argv: list[str], capsys: Any) -> tuple[int, str, str]:
    """``uav-oa analyze ARGV`` in process: (exit code, stdout, stderr) captured by pytest's ``capsys``."""
    import argparse

    from uav_oa.analyze_cli import add_analyze_parser, main_analyze

    parser = argparse.ArgumentParser(prog="uav-oa")
    add_analyze_parser(parser.add_subparsers(dest="command", required=True))
    rc = main_analyze(parser.parse_args(["analyze", *argv]))
    out, err = capsys.readouterr()
    return rc, out, err


def last_json(out: str) -> dict[str, Any]:
    """The JSON object on the last line of a command's stdout."""
    import json

    result: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return result
