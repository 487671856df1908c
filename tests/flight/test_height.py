"""flight.height: which height the altitude hold follows."""

from __future__ import annotations

import math

import pytest

from flight.height import HeightSource, RangeReading, hold_height, is_downward, range_height


def reading(d: float, t: float = 10.0, lo: float = 0.0, hi: float = 100.0) -> RangeReading:
    return RangeReading(d, lo, hi, t)


def test_a_fresh_level_reading_is_the_height() -> None:
    assert range_height(reading(1.2), 0.0, 0.0, now=10.2) == pytest.approx(1.2)


def test_a_tilted_beam_measures_a_slant() -> None:
    h = range_height(reading(1.2), 10.0, 20.0, now=10.0)
    assert h == pytest.approx(1.2 * math.cos(math.radians(10)) * math.cos(math.radians(20)))
    assert range_height(reading(1.2), math.nan, 0.0, now=10.0) == pytest.approx(1.2)  # no attitude: as measured


def test_a_reading_below_the_minimum_is_the_minimum_so_the_hold_climbs() -> None:
    assert range_height(reading(0.0), 0.0, 0.0, now=10.0) == 0.0  # PX4 SIH on the floor
    assert range_height(reading(0.05, lo=0.1), 0.0, 0.0, now=10.0) == pytest.approx(0.1)


@pytest.mark.parametrize("r,now", [(reading(1.2), 10.6), (reading(100.0), 10.0), (reading(120.0), 10.0),
                                   (reading(math.nan), 10.0), (None, 10.0)])
def test_stale_missing_or_out_of_range_readings_are_not_used(r: RangeReading | None, now: float) -> None:
    assert range_height(r, 0.0, 0.0, now) is None
    held = hold_height(1.4, r, 0.0, 0.0, now)
    assert held.source is HeightSource.ESTIMATOR and held.height_m == 1.4 and held.disagreement_m is None


def test_the_rangefinder_wins_and_the_disagreement_is_measured() -> None:
    held = hold_height(2.1, reading(1.2), 0.0, 0.0, now=10.0)
    assert held.source is HeightSource.RANGEFINDER and held.height_m == pytest.approx(1.2)
    assert held.disagreement_m == pytest.approx(0.9)


def test_only_a_downward_sensor_is_a_height() -> None:
    assert is_downward(0.0, 270.0) and is_downward(0.0, -90.0)  # MAVSDK's PITCH_270, either way round
    assert not is_downward(0.0, 0.0) and not is_downward(0.0, 90.0) and not is_downward(180.0, 270.0)
    assert not is_downward(math.nan, 270.0)
