"""Frames and angles: the one set of conversions between the frames the project meets.

* the world: ENU (x east, y north, z up), yaw from +x counter-clockwise, as the simulator and ROS use;
* the autopilot's local frame: NED (north, east, down), heading from north clockwise, as PX4 and MAVLink use;
* bodies: FLU (forward, left, up) in ROS messages, FRD (forward, right, down) in MAVLink and MAVSDK.

Quaternions are :class:`Quaternion` ``(w, x, y, z)`` of a ZYX (yaw, pitch, roll) rotation; ROS messages
order them ``(x, y, z, w)`` (:meth:`Quaternion.xyzw`). The same ZYX formula gives the FRD body in NED from
MAVLink's angles and the FLU body in ENU from the simulator's, so one function serves both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

Vec3 = tuple[float, float, float]


class Quaternion(NamedTuple):
    """A unit quaternion, scalar first."""

    w: float
    x: float
    y: float
    z: float

    def xyzw(self) -> tuple[float, float, float, float]:
        """The ROS order (``geometry_msgs/Quaternion``)."""
        return self.x, self.y, self.z, self.w


def wrap_pi(angle: float) -> float:
    """``angle`` wrapped into (-pi, pi] (rad)."""
    a = math.fmod(angle + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def ned_to_enu(ned: Sequence[float]) -> Vec3:
    """(north, east, down) -> (x east, y north, z up); the same map takes ENU back to NED."""
    n, e, d = (float(v) for v in ned)
    return (e, n, -d)


def ned_yaw_to_enu(yaw_ned_rad: float) -> float:
    """Heading from north clockwise -> yaw from east counter-clockwise, wrapped to (-pi, pi]; its own inverse."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> Quaternion:
    """The ZYX rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` (rad) as a quaternion."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return Quaternion(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_from_quaternion(q: Quaternion) -> Vec3:
    """(roll, pitch, yaw) in rad of a unit quaternion (ZYX, MAVLink's ATTITUDE_QUATERNION convention)."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch, yaw_from_quaternion(q)


def yaw_from_quaternion(q: Quaternion) -> float:
    """The ZYX yaw (rad) of a unit quaternion: the heading of a pose, whatever its roll and pitch."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def rotate(q: Quaternion, v: Sequence[float]) -> Vec3:
    """Vector ``v`` rotated by unit quaternion ``q`` (body -> world for an orientation)."""
    w, x, y, z = q
    vx, vy, vz = (float(c) for c in v)
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def world_to_body(vector: Sequence[float], roll: float, pitch: float, yaw: float) -> Vec3:
    """A world vector in the body frame of a ZYX attitude: ``R(roll, pitch, yaw)^T v``."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    # R = Rz(yaw) Ry(pitch) Rx(roll); rows of R^T are the columns of R.
    r = (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )
    x, y, z = (float(c) for c in vector)
    return (
        r[0][0] * x + r[1][0] * y + r[2][0] * z,
        r[0][1] * x + r[1][1] * y + r[2][1] * z,
        r[0][2] * x + r[1][2] * y + r[2][2] * z,
    )


def enu_to_level_frd(ve: float, vn: float, vu: float, yaw: float) -> Vec3:
    """An ENU vector -> (forward, right, down) of the level, heading-aligned frame of ENU yaw ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return ve * c + vn * s, ve * s - vn * c, -vu


def level_frd_to_enu(forward: float, right: float, down: float, yaw: float) -> Vec3:
    """Inverse of :func:`enu_to_level_frd`: (ve, vn, vu)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return forward * c + right * s, forward * s - right * c, -down


__all__ = [
    "Quaternion", "Vec3", "enu_to_level_frd", "euler_from_quaternion", "level_frd_to_enu", "ned_to_enu",
    "ned_yaw_to_enu", "quaternion_from_euler", "rotate", "world_to_body", "wrap_pi", "yaw_from_quaternion",
]
