"""Our flight data as the ROS 2 messages of :mod:`gcs_plugin.topics`, by the conventions written there.

:class:`FlightMessages` builds one standard message (Humble definitions, :data:`ROS_DISTRO_TYPES`) per
call, from the plugin's own values: a MAVSDK body command becomes a FLU ``TwistStamped``, ENU telemetry
a ``nav_msgs/Odometry`` with its twist in the body frame, a depth image ``32FC1`` metres or ``16UC1``
millimetres (REP 118), an event a ``DiagnosticArray``. It only builds; queueing and writing are
:class:`gcs_plugin.recorder.BagRecorder`'s. Every header stamp is given in nanoseconds of the bag clock.

The conversions (:func:`command_to_flu` and its inverse, :func:`depth_to_millimetres`) are plain functions,
so code that reads a bag back applies the same conventions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from flight.actions import Action, VelocityCommand
from flight.frames import quaternion_from_euler, world_to_body
from gcs_plugin import topics

ROS_DISTRO_TYPES = Stores.ROS2_HUMBLE
"""Message definitions the recorder writes (and stores in the bag)."""

_LEVELS = {"state": 0, "stop": 0, "warning": 1, "failsafe": 2, "collision": 2}
"""Default ``DiagnosticStatus.level`` of each event kind (OK 0, WARN 1, ERROR 2)."""
_RANGE_INFRARED = 1
"""``sensor_msgs/Range.INFRARED``: laser and infrared rangefinders (the kind PX4 vehicles fly with)."""
_STATUS_UNKNOWN, _STATUS_DISCHARGING, _STATUS_NOT_CHARGING = 0, 2, 3
"""``sensor_msgs/BatteryState.POWER_SUPPLY_STATUS_*`` values."""


# ---- pure conversions (also for reading bags back) -----------------------------------------------
def command_to_flu(cmd: VelocityCommand) -> tuple[float, float, float, float]:
    """A MAVSDK body command (FRD, yaw speed deg/s, positive right) -> ROS FLU ``(vx, vy, vz, wz rad/s)``."""
    return (
        float(cmd.forward_m_s),
        -float(cmd.right_m_s),
        -float(cmd.down_m_s),
        -math.radians(float(cmd.yawspeed_deg_s)),
    )


def flu_to_command(vx: float, vy: float, vz: float, wz: float) -> VelocityCommand:
    """Inverse of :func:`command_to_flu`."""
    return VelocityCommand(float(vx), -float(vy), -float(vz), -math.degrees(float(wz)))


def depth_to_millimetres(depth_m: npt.NDArray[np.float32]) -> npt.NDArray[np.uint16]:
    """Metres -> ``16UC1`` millimetres (little-endian): no return (inf, NaN, <= 0) and nearer than 1 mm are
    0, farther than 65.535 m is clipped there."""
    mm = np.nan_to_num(np.asarray(depth_m, dtype=np.float64) * 1000.0, nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(np.rint(mm), 0, 65535).astype("<u2")


# ---- the messages --------------------------------------------------------------------------------
class FlightMessages:
    """Builds each topic's message with the classes of one rosbags typestore (the one that serializes them).

    Methods return the message object; the caller serializes it (``typestore.serialize_cdr``) with the
    topic's ``msgtype``. Bad values raise ``ValueError`` before anything is built.
    """

    def __init__(self, typestore: Typestore | None = None) -> None:
        self.typestore = typestore if typestore is not None else get_typestore(ROS_DISTRO_TYPES)
        self._types = self.typestore.types

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        """``std_msgs/Header`` at ``stamp_ns`` (bag-clock nanoseconds) in ``frame_id``."""
        ns = int(stamp_ns)
        stamp = self._types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return self._types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def twist(self, vx: float, vy: float, vz: float, wx: float, wy: float, wz: float) -> Any:
        """``geometry_msgs/Twist`` of linear ``(vx, vy, vz)`` m/s and angular ``(wx, wy, wz)`` rad/s."""
        vec = self._types["geometry_msgs/msg/Vector3"]
        return self._types["geometry_msgs/msg/Twist"](linear=vec(x=vx, y=vy, z=vz), angular=vec(x=wx, y=wy, z=wz))

    def camera(self, image: bytes, stamp_ns: int, fmt: str = "jpeg") -> Any:
        """:data:`~gcs_plugin.topics.CAMERA`: an already compressed frame (``fmt``: ``jpeg`` or ``png``)."""
        data = np.frombuffer(bytes(image), dtype=np.uint8)
        header = self.header(stamp_ns, topics.CAMERA_FRAME)
        return self._types[topics.CAMERA.msgtype](header=header, format=fmt, data=data)

    def depth(
        self, depth_m: npt.ArrayLike, stamp_ns: int, encoding: Literal["32FC1", "16UC1"] = "32FC1"
    ) -> Any:
        """:data:`~gcs_plugin.topics.DEPTH`: a (H, W) image in metres as ``32FC1`` metres (``inf`` = no return)
        or ``16UC1`` millimetres (:func:`depth_to_millimetres`), little-endian."""
        depth = np.ascontiguousarray(depth_m, dtype="<f4")
        if depth.ndim != 2:
            raise ValueError(f"record_depth expects a (H, W) depth image, got shape {depth.shape}")
        if encoding not in ("32FC1", "16UC1"):
            raise ValueError(f"record_depth: encoding must be '32FC1' or '16UC1', got {encoding!r}")
        h, w = depth.shape
        pixels = depth if encoding == "32FC1" else depth_to_millimetres(depth)
        data = np.frombuffer(pixels.tobytes(), dtype=np.uint8)
        return self._types[topics.DEPTH.msgtype](
            header=self.header(stamp_ns, topics.CAMERA_FRAME), height=h, width=w, encoding=encoding,
            is_bigendian=0, step=pixels.itemsize * w, data=data,
        )

    def command(self, command: VelocityCommand, stamp_ns: int) -> Any:
        """:data:`~gcs_plugin.topics.CMD_VEL`: the command as FLU ``TwistStamped`` (:func:`command_to_flu`)."""
        vx, vy, vz, wz = command_to_flu(command)
        return self._types[topics.CMD_VEL.msgtype](
            header=self.header(stamp_ns, topics.BODY_FRAME), twist=self.twist(vx, vy, vz, 0.0, 0.0, wz),
        )

    def odometry(
        self,
        position_enu: Sequence[float],
        velocity_enu: Sequence[float],
        yaw_rad: float,
        roll_rad: float,
        pitch_rad: float,
        stamp_ns: int,
        angular_velocity_flu: Sequence[float] | None = None,
    ) -> Any:
        """:data:`~gcs_plugin.topics.ODOMETRY`: pose in ``odom`` (ENU), twist in ``base_link`` (FLU).

        The world-frame velocity is rotated into the body frame, as Odometry defines its twist in
        ``child_frame_id``; no covariances (zeros); angular velocity zeros unless given.
        """
        x, y, z = (float(v) for v in position_enu)
        qx, qy, qz, qw = quaternion_from_euler(roll_rad, pitch_rad, yaw_rad).xyzw()
        bvx, bvy, bvz = world_to_body(velocity_enu, roll_rad, pitch_rad, yaw_rad)
        wx, wy, wz = (float(v) for v in (angular_velocity_flu or (0.0, 0.0, 0.0)))
        ty = self._types
        pose = ty["geometry_msgs/msg/PoseWithCovariance"](
            pose=ty["geometry_msgs/msg/Pose"](
                position=ty["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                orientation=ty["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
            covariance=np.zeros(36, dtype=np.float64),
        )
        twist = ty["geometry_msgs/msg/TwistWithCovariance"](
            twist=self.twist(bvx, bvy, bvz, wx, wy, wz), covariance=np.zeros(36, dtype=np.float64)
        )
        return ty[topics.ODOMETRY.msgtype](
            header=self.header(stamp_ns, topics.ODOM_FRAME), child_frame_id=topics.BODY_FRAME, pose=pose,
            twist=twist,
        )

    def battery(self, voltage_v: float, discharge_current_a: float, remaining: float, stamp_ns: int) -> Any:
        """:data:`~gcs_plugin.topics.BATTERY`: MAVLink's discharge current (positive while discharging) gets
        the ROS sign; ``remaining`` (0..1, NaN unknown) is the percentage; NaN means "not measured"."""
        if math.isfinite(remaining) and not 0.0 <= remaining <= 1.0:
            raise ValueError(f"record_battery: remaining must be a fraction in [0, 1] (or NaN), got {remaining}")
        cls = self._types[topics.BATTERY.msgtype]
        current = -float(discharge_current_a)
        if math.isfinite(current):
            status = _STATUS_DISCHARGING if current < 0 else _STATUS_NOT_CHARGING
        else:
            status = _STATUS_UNKNOWN
        return cls(
            header=self.header(stamp_ns, topics.BODY_FRAME), voltage=float(voltage_v), temperature=math.nan,
            current=current, charge=math.nan, capacity=math.nan, design_capacity=math.nan,
            percentage=float(remaining), power_supply_status=status,
            power_supply_health=0, power_supply_technology=0, present=True,  # UNKNOWN, UNKNOWN
            cell_voltage=np.zeros(0, dtype=np.float32), cell_temperature=np.zeros(0, dtype=np.float32),
            location="", serial_number="",
        )

    def rangefinder(self, distance_m: float, min_m: float, max_m: float, stamp_ns: int) -> Any:
        """:data:`~gcs_plugin.topics.RANGEFINDER`: one downward reading as ``sensor_msgs/Range`` in ``base_link``
        (the slant distance as the sensor measured it; the field of view is unknown, 0)."""
        return self._types[topics.RANGEFINDER.msgtype](
            header=self.header(stamp_ns, topics.BODY_FRAME), radiation_type=_RANGE_INFRARED, field_of_view=0.0,
            min_range=float(min_m), max_range=float(max_m), range=float(distance_m),
        )

    def action(self, action: Action | int) -> Any:
        """:data:`~gcs_plugin.topics.ACTION`: the :class:`flight.Action` index (``UInt8``, no header)."""
        return self._types[topics.ACTION.msgtype](data=int(Action(int(action))))

    def supervisor_state(self, state: str) -> Any:
        """:data:`~gcs_plugin.topics.SUPERVISOR_STATE`: the supervisor's decision (``fly``, ``hover``, ``land``,
        ``rtl``) as ``String`` (no header: the log time is its time)."""
        return self._types[topics.SUPERVISOR_STATE.msgtype](data=str(state))

    def latency(self, latency_ms: float) -> Any:
        """:data:`~gcs_plugin.topics.LATENCY`: one decision's frame -> command latency, ms, as ``Float32``."""
        return self._types[topics.LATENCY.msgtype](data=float(latency_ms))

    def float_array(self, topic: topics.Topic, label: str, values: Sequence[float] | npt.ArrayLike) -> Any:
        """A ``Float32MultiArray`` topic (Q-values, attention): ``values`` flattened, one dimension ``label``."""
        data = np.asarray(values, dtype=np.float32).reshape(-1)
        ty = self._types
        dim = ty["std_msgs/msg/MultiArrayDimension"](label=label, size=int(data.size), stride=int(data.size))
        layout = ty["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
        return ty[topic.msgtype](layout=layout, data=data)

    def event(
        self, kind: str, message: str, values: Mapping[str, object] | None, level: int | None, stamp_ns: int
    ) -> Any:
        """:data:`~gcs_plugin.topics.EVENTS`: one ``DiagnosticStatus`` named :data:`~gcs_plugin.topics.EVENT_NAME`.

        Its ``values`` are ``kind`` then ``values`` (as ``str``); ``level`` defaults to OK for state/stop,
        WARN for warning, ERROR for failsafe/collision.
        """
        if kind not in topics.EVENT_KINDS:
            raise ValueError(f"record_event: kind must be one of {topics.EVENT_KINDS}, got {kind!r}")
        ty = self._types
        kv = ty["diagnostic_msgs/msg/KeyValue"]
        pairs = [kv(key="kind", value=kind)] + [kv(key=str(k), value=str(v)) for k, v in (values or {}).items()]
        status = ty["diagnostic_msgs/msg/DiagnosticStatus"](
            level=_LEVELS[kind] if level is None else int(level), name=topics.EVENT_NAME, message=str(message),
            hardware_id="", values=pairs,
        )
        return ty[topics.EVENTS.msgtype](header=self.header(stamp_ns, topics.BODY_FRAME), status=[status])
