"""Topic names and message types of our flight bags: the one contract of the recorder and every bag reader.

The recorder (``uav-oa fly``) writes a ROS 2 bag (MCAP by default) with standard message types so
Foxglove, ``ros2 bag`` and ``rosbags`` read it; :mod:`bags.kinds` finds our topics by these names
first (other bags are searched by message type). Conventions (REP 103/105):

* frames: ``odom`` (ENU world, x east, y north, z up) and ``base_link`` (FLU body);
* ``cmd_vel`` is the command actually sent, as a FLU ``TwistStamped``: ``linear.x`` forward m/s,
  ``linear.y`` = -right, ``linear.z`` = -down, ``angular.z`` = -yawspeed in rad/s (MAVSDK's positive
  yaw speed turns right, ROS's positive ``angular.z`` turns left); its ``header.stamp`` is the receive
  time of the camera frame the decision was made on, the bag's log time is when it was sent, so
  ``log_time - header.stamp`` is the frame -> command latency;
* ``battery`` follows ``sensor_msgs/BatteryState``: ``current`` is negative while discharging;
* ``action`` is the :class:`flight.Action` index (0 STRAIGHT, 1 LEFT, 2 RIGHT);
* ``q_values`` (3 values) and ``attention`` (L values, oldest first) are ``Float32MultiArray``;
* ``events``: state changes, failsafes and collisions as ``DiagnosticArray``; each status has
  ``name`` = :data:`EVENT_NAME`, ``message`` = the event, ``values`` = key/value details
  (``kind`` is one of :data:`EVENT_KINDS`);
* ``supervisor_state`` is the safety supervisor's decision as a ``String`` (``fly``, ``hover``, ``land``,
  ``rtl``: :class:`flight.safety.Decision`), at each change and once a second while it runs;
* ``latency_ms`` is each decision's frame -> command latency (frame received -> command handed to the
  gate) in milliseconds, a ``Float32`` (the unit is in the name: a plot shows it as it is);
* ``rangefinder`` is the vehicle's downward rangefinder as the autopilot reports it (MAVLink
  ``DISTANCE_SENSOR``, orientation ``PITCH_270``), each reading once, as ``sensor_msgs/Range``: ``range`` the
  slant distance along the body's down axis (metres, not corrected for tilt), ``min_range`` / ``max_range``
  the sensor's own, ``radiation_type`` INFRARED, ``field_of_view`` 0 (MAVSDK does not report it); its
  ``header.stamp`` is the reading's receive time. The altitude hold follows it (:mod:`flight.height`), so
  the bag shows what the hold saw beside PX4's estimate in ``odom``.
"""

from __future__ import annotations

from typing import NamedTuple


class Topic(NamedTuple):
    """A topic and its ROS 2 message type."""

    name: str
    msgtype: str


CAMERA = Topic("/uav_oa/camera/image/compressed", "sensor_msgs/msg/CompressedImage")
DEPTH = Topic("/uav_oa/depth/image", "sensor_msgs/msg/Image")  # 32FC1, metres, inf = no return
CMD_VEL = Topic("/uav_oa/cmd_vel", "geometry_msgs/msg/TwistStamped")
ODOMETRY = Topic("/uav_oa/odom", "nav_msgs/msg/Odometry")
BATTERY = Topic("/uav_oa/battery", "sensor_msgs/msg/BatteryState")
ACTION = Topic("/uav_oa/action", "std_msgs/msg/UInt8")
Q_VALUES = Topic("/uav_oa/q_values", "std_msgs/msg/Float32MultiArray")
ATTENTION = Topic("/uav_oa/attention", "std_msgs/msg/Float32MultiArray")
EVENTS = Topic("/uav_oa/events", "diagnostic_msgs/msg/DiagnosticArray")
SUPERVISOR_STATE = Topic("/uav_oa/supervisor_state", "std_msgs/msg/String")
LATENCY = Topic("/uav_oa/latency_ms", "std_msgs/msg/Float32")
RANGEFINDER = Topic("/uav_oa/rangefinder", "sensor_msgs/msg/Range")

ALL_TOPICS: tuple[Topic, ...] = (CAMERA, DEPTH, CMD_VEL, ODOMETRY, BATTERY, ACTION, Q_VALUES, ATTENTION, EVENTS,
                                 SUPERVISOR_STATE, LATENCY, RANGEFINDER)
"""Every topic the recorder writes."""

ODOM_FRAME = "odom"
BODY_FRAME = "base_link"
CAMERA_FRAME = "camera"

EVENT_NAME = "uav_oa"
"""``DiagnosticStatus.name`` of our events."""
EVENT_KINDS = ("state", "failsafe", "collision", "warning", "stop")
"""Values of the ``kind`` key of an event."""
