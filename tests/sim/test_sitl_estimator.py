"""The simulated estimator's height drifts in flight as PX4 SIH's did (sim/sitl/estimator.py): each flight up
or down at its rate, bounded, kept after landing; ``exact()`` and a zero rate keep the truth."""

from __future__ import annotations

import pytest

from flight.actions import VelocityCommand
from flight.errors import ConfigError
from sim.sitl.estimator import EstimatorConfig, EstimatorOffset, flown_command

DT = 0.01


def fly(offset: EstimatorOffset, t0: float, seconds: float, on_ground_after: float = 1.0) -> float:
    """Arm at ``t0``, stand ``on_ground_after`` s, fly the rest; returns the time at the end."""
    steps = round(seconds / DT)
    for k in range(steps):
        t = t0 + k * DT
        offset.step(t, DT, on_ground=k * DT < on_ground_after, armed=True)
    return t0 + steps * DT


def flight_drift(offset: EstimatorOffset) -> float:
    """The drift grown in flight, checked against the offset the telemetry adds (no ground drift here)."""
    assert offset.offset_enu[2] == pytest.approx(-offset.config.origin_z_m + offset.flight_drift_m)
    return offset.flight_drift_m


def test_each_flight_drifts_up_or_down_at_its_rate_and_keeps_it_after_landing() -> None:
    cfg = EstimatorConfig(ground_drift_m_s=0.0, settle_s=0.0)
    assert cfg.flight_drift_m_s == pytest.approx(0.2)  # SIH's, measured: the default is not kinder
    signs = set()
    for seed in range(12):
        offset = EstimatorOffset(cfg, seed)
        end = fly(offset, 0.0, 6.0)  # 1 s on the ground armed, 5 s airborne
        drift = flight_drift(offset)
        assert abs(drift) == pytest.approx(0.2 * 5.0, abs=0.01), (seed, drift)
        signs.add(drift > 0)
        for k in range(100):  # landed and disarmed: the estimate keeps its error
            offset.step(end + k * DT, DT, on_ground=True, armed=False)
        assert flight_drift(offset) == pytest.approx(drift)
    assert signs == {True, False}


def test_the_drift_is_bounded_and_a_direction_can_be_fixed() -> None:
    up = EstimatorOffset(EstimatorConfig(ground_drift_m_s=0.0, settle_s=0.0, flight_drift_direction="up"), 3)
    fly(up, 0.0, 3.0)
    assert up.flight_drift_rate_m_s == pytest.approx(0.2)
    assert up.observed_height(1.2, 0.0) == pytest.approx((1.2 + 0.4, 0.2), abs=1e-9)
    fly(up, 3.0, 30.0)
    assert flight_drift(up) == pytest.approx(2.6)  # max_flight_drift_m
    assert up.flight_drift_rate_m_s == 0.0  # at the bound it grows no more
    down = EstimatorOffset(EstimatorConfig(ground_drift_m_s=0.0, settle_s=0.0, flight_drift_direction="down"), 3)
    fly(down, 0.0, 6.0)
    assert flight_drift(down) == pytest.approx(-1.0, abs=0.01)


@pytest.mark.parametrize("cfg", [EstimatorConfig.exact(), EstimatorConfig(flight_drift_m_s=0.0)])
def test_without_a_rate_the_height_in_flight_is_the_truth(cfg: EstimatorConfig) -> None:
    offset = EstimatorOffset(cfg, 0)
    fly(offset, 0.0, 10.0)
    assert flight_drift(offset) == 0.0


def test_bad_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="flight_drift_direction"):
        EstimatorConfig(flight_drift_direction="sideways")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=">= 0"):
        EstimatorConfig(max_flight_drift_m=-1.0)


def test_a_setpoint_tracked_against_the_drifting_estimate_flies_off_by_the_rate() -> None:
    """PX4 tracks a vertical velocity against its estimate: reading 0.2 m/s too high, a hover setpoint sinks at
    0.2 m/s (FRD: down grows), and a reading too low climbs."""
    hover = VelocityCommand(1.0, 0.0, 0.0, 10.0)
    assert flown_command(hover, 0.2) == VelocityCommand(1.0, 0.0, 0.2, 10.0)
    assert flown_command(hover, -0.2) == VelocityCommand(1.0, 0.0, -0.2, 10.0)
    assert flown_command(hover, 0.0) is hover
