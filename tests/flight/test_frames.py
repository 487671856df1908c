"""flight.frames: the one set of frame and angle conversions, checked against independent rotation matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flight.frames import (
    Quaternion,
    enu_to_level_frd,
    euler_from_quaternion,
    level_frd_to_enu,
    ned_to_enu,
    ned_yaw_to_enu,
    quaternion_from_euler,
    rotate,
    world_to_body,
    wrap_pi,
    yaw_from_quaternion,
)

ANGLES = [(0.0, 0.0, 0.0), (0.1, -0.2, 0.3), (-0.5, 0.4, 2.9), (0.3, 1.2, -3.0), (1.0, -0.7, -1.6)]


def _zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


@pytest.mark.parametrize("angle", [0.0, 1.0, -1.0, math.pi, -math.pi, 3 * math.pi, -7.5, 100.0, 2 * math.pi])
def test_wrap_pi_lands_in_the_half_open_interval_and_keeps_the_direction(angle: float) -> None:
    w = wrap_pi(angle)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(angle), abs_tol=1e-9)


def test_wrap_pi_of_minus_pi_is_pi() -> None:
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)


@pytest.mark.parametrize(("roll", "pitch", "yaw"), ANGLES)
def test_quaternion_rotates_as_the_zyx_matrix(roll: float, pitch: float, yaw: float) -> None:
    q = quaternion_from_euler(roll, pitch, yaw)
    assert math.isclose(sum(c * c for c in q), 1.0, abs_tol=1e-12)
    v = (0.3, -1.2, 2.0)
    assert np.allclose(rotate(q, v), _zyx(roll, pitch, yaw) @ np.array(v))
    assert np.allclose(world_to_body(v, roll, pitch, yaw), _zyx(roll, pitch, yaw).T @ np.array(v))
    assert np.allclose(rotate(q, world_to_body(v, roll, pitch, yaw)), v)


@pytest.mark.parametrize(("roll", "pitch", "yaw"), ANGLES)
def test_euler_round_trip(roll: float, pitch: float, yaw: float) -> None:
    q = quaternion_from_euler(roll, pitch, yaw)
    assert np.allclose(euler_from_quaternion(q), (roll, pitch, yaw))
    assert yaw_from_quaternion(q) == pytest.approx(yaw)


def test_ros_order_puts_the_scalar_last() -> None:
    q = quaternion_from_euler(0.0, 0.0, math.pi / 2)
    assert q == pytest.approx(Quaternion(math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)))
    assert q.xyzw() == pytest.approx((0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)))


def test_ned_and_enu() -> None:
    assert ned_to_enu((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)
    assert ned_to_enu(ned_to_enu((1.0, 2.0, 3.0))) == (1.0, 2.0, 3.0)
    assert ned_yaw_to_enu(0.0) == pytest.approx(math.pi / 2)  # north is +y
    assert ned_yaw_to_enu(math.pi / 2) == pytest.approx(0.0)  # east is +x
    for yaw in (0.3, -2.0, 3.1):
        assert ned_yaw_to_enu(ned_yaw_to_enu(yaw)) == pytest.approx(yaw)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5, math.pi])
def test_level_frd_round_trip_and_axes(yaw: float) -> None:
    v = (0.4, -1.1, 0.25)
    assert np.allclose(level_frd_to_enu(*enu_to_level_frd(*v, yaw), yaw), v)
    forward = level_frd_to_enu(1.0, 0.0, 0.0, yaw)
    assert np.allclose(forward, (math.cos(yaw), math.sin(yaw), 0.0))
    right = level_frd_to_enu(0.0, 1.0, 0.0, yaw)
    assert np.allclose(right, (math.sin(yaw), -math.cos(yaw), 0.0))  # right of the heading, seen from above
    assert level_frd_to_enu(0.0, 0.0, 1.0, yaw)[2] == -1.0
