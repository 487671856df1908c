"""The height the altitude hold follows: a downward rangefinder where the vehicle has a fresh, in-range one;
the autopilot's estimated height above the take-off point otherwise.

Why: on the stock PX4 v1.15.3 SIH with its default parameters the estimated height drifted 0.9 m above the
true height within 5 s of a straight offboard flight (ULog of 2026-12-21: estimate 1.09 m, truth 0.16 m, the
downward rangefinder 0.16 m); an altitude hold on the estimate flew the vehicle into the floor while PX4
reported 1.1 m. A barometer indoors drifts the same way (doors, air conditioning, its own prop wash). PX4
streams its downward rangefinder as MAVLink ``DISTANCE_SENSOR`` (orientation ``PITCH_270``) at 10 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

RANGE_MAX_AGE_S = 0.5
"""A rangefinder reading older than this is not used (PX4 streams it at 10 Hz)."""
DISAGREE_M = 0.5
"""Rangefinder and estimate further apart than this are worth a warning: the estimate is drifting."""


class HeightSource(Enum):
    RANGEFINDER = "rangefinder"
    ESTIMATOR = "estimator"


@dataclass(frozen=True)
class RangeReading:
    """One downward rangefinder reading as the autopilot reports it; ``time`` is ``time.monotonic()`` of
    reception."""

    distance_m: float
    min_m: float
    max_m: float
    time: float


@dataclass(frozen=True)
class HoldHeight:
    """The height the altitude hold uses now, where it came from, and the other source's value for comparison."""

    height_m: float
    source: HeightSource
    estimate_m: float
    range_m: float | None

    @property
    def disagreement_m(self) -> float | None:
        """|rangefinder - estimate| where both exist."""
        if self.range_m is None or not math.isfinite(self.estimate_m):
            return None
        return abs(self.range_m - self.estimate_m)


def is_downward(roll_deg: float, pitch_deg: float) -> bool:
    """A ``DISTANCE_SENSOR`` orientation (as MAVSDK's Euler angles) that faces down: MAVLink's
    ``ROTATION_PITCH_270``, which MAVSDK reports as pitch 270 (= -90) degrees, no roll."""
    if not (math.isfinite(roll_deg) and math.isfinite(pitch_deg)):
        return False
    return abs(math.remainder(pitch_deg + 90.0, 360.0)) < 1.0 and abs(math.remainder(roll_deg, 360.0)) < 1.0


def range_distance(distance_m: float, min_m: float, max_m: float) -> float | None:
    """The distance a reading stands for, along the beam: at or below the sensor's minimum that minimum, at or
    beyond its maximum (or not finite) nothing (pure; also how ``uav-oa analyze`` reads a recorded one)."""
    if not math.isfinite(distance_m) or (math.isfinite(max_m) and distance_m >= max_m):
        return None
    return max(distance_m, min_m if math.isfinite(min_m) else 0.0, 0.0)


def range_height(reading: RangeReading | None, roll_deg: float, pitch_deg: float, now: float,
                 max_age_s: float = RANGE_MAX_AGE_S) -> float | None:
    """The vertical height from a downward rangefinder, or None where the reading is missing, stale or at the
    far end of the sensor's range. A reading at or below the sensor's minimum means "no higher than that"
    (PX4 SIH reads 0, its minimum, on the floor; it did so under a vehicle whose estimate said 0.65 m after
    PX4's take-off): the height is that minimum, so the hold climbs. The beam is along the body's down
    axis: tilted, it measures a slant, so the height is ``d cos(roll) cos(pitch)`` (flat floor)."""
    if reading is None or not (now - reading.time <= max_age_s):
        return None
    d = range_distance(reading.distance_m, reading.min_m, reading.max_m)
    if d is None:
        return None
    tilt = 1.0
    if math.isfinite(roll_deg) and math.isfinite(pitch_deg):
        tilt = math.cos(math.radians(roll_deg)) * math.cos(math.radians(pitch_deg))
    return d * tilt


def hold_height(estimate_m: float, reading: RangeReading | None, roll_deg: float, pitch_deg: float,
                now: float) -> HoldHeight:
    """The rangefinder's height where it has one (:func:`range_height`), else the estimate."""
    ranged = range_height(reading, roll_deg, pitch_deg, now)
    if ranged is not None:
        return HoldHeight(ranged, HeightSource.RANGEFINDER, estimate_m, ranged)
    return HoldHeight(estimate_m, HeightSource.ESTIMATOR, estimate_m, None)
