"""The 4S LiPo battery model (sim/battery.py)."""

from __future__ import annotations

import itertools
import math

import pytest

from flight.errors import ConfigError
from sim.battery import LIPO_CELL_OCV, Battery, BatteryConfig


def test_defaults_are_a_4s_5ah_pack() -> None:
    cfg = BatteryConfig()
    assert cfg.cells == 4
    assert cfg.capacity_ah == 5.0
    assert cfg.internal_resistance_ohm == pytest.approx(0.02)
    assert cfg.nominal_voltage_v == pytest.approx(14.8)
    assert cfg.full_voltage_v == pytest.approx(16.8)
    assert cfg.capacity_wh == pytest.approx(74.0)


def test_open_circuit_voltage_curve() -> None:
    cfg = BatteryConfig()
    assert cfg.open_circuit_voltage(1.0) == pytest.approx(16.8)
    assert cfg.open_circuit_voltage(0.0) == pytest.approx(4 * 3.27)
    assert cfg.open_circuit_voltage(0.5) == pytest.approx(4 * 3.84)
    # linear between table points, clamped outside 0..1
    assert cfg.open_circuit_voltage(0.525) == pytest.approx(4 * (3.84 + 3.85) / 2)
    assert cfg.open_circuit_voltage(1.5) == pytest.approx(16.8)
    assert cfg.open_circuit_voltage(-0.5) == pytest.approx(4 * 3.27)
    socs = [i / 200 for i in range(201)]
    volts = [cfg.open_circuit_voltage(s) for s in socs]
    assert all(b >= a for a, b in itertools.pairwise(volts))
    # the nominal 3.7 V/cell lies inside the curve's range
    assert volts[0] < cfg.nominal_voltage_v < volts[-1]
    assert len(LIPO_CELL_OCV) > 10


def test_fresh_battery() -> None:
    b = Battery()
    assert b.remaining == 1.0
    assert b.soc == 1.0
    assert b.consumed_ah == 0.0
    assert b.energy_wh == 0.0
    assert b.current_a == 0.0
    assert b.voltage_v == pytest.approx(16.8)
    assert not b.depleted


def test_power_equals_voltage_times_current() -> None:
    b = Battery()
    for power in (0.0, 5.0, 165.0, 400.0, 1500.0):
        voc = b.open_circuit_voltage_v
        b.draw(power, 0.2)
        assert b.voltage_v * b.current_a == pytest.approx(power, rel=1e-12, abs=1e-12)
        assert b.voltage_v == pytest.approx(voc - b.current_a * 0.02, rel=1e-12)
        assert not b.power_limited
    # hover-class load: ~10 A, a few tenths of a volt of sag
    b = Battery()
    b.draw(165.0, 0.2)
    assert b.current_a == pytest.approx(165.0 / 16.8, rel=0.02)
    assert 16.5 < b.voltage_v < 16.8


def test_charge_and_energy_bookkeeping() -> None:
    b = Battery()
    total_ah = 0.0
    for _ in range(3000):  # 10 minutes of 200 W in 0.2 s steps
        b.draw(200.0, 0.2)
        total_ah += b.current_a * 0.2 / 3600.0
    assert b.energy_wh == pytest.approx(200.0 * 600.0 / 3600.0)
    assert b.consumed_ah == pytest.approx(total_ah)
    assert b.remaining == pytest.approx(1.0 - total_ah / 5.0)
    assert 0.0 < b.remaining < 1.0
    # the voltage sags as the pack empties, so the current for the same power rises
    first = Battery()
    first.draw(200.0, 0.2)
    assert b.current_a > first.current_a
    assert b.voltage_v < first.voltage_v


def test_depletion_and_reset() -> None:
    b = Battery(BatteryConfig(capacity_ah=0.1))
    while not b.depleted:
        b.draw(300.0, 1.0)
    assert b.remaining == 0.0
    assert b.open_circuit_voltage_v == pytest.approx(4 * 3.27)
    assert b.consumed_ah >= 0.1
    b.reset()
    assert b.remaining == 1.0 and b.consumed_ah == 0.0 and b.energy_wh == 0.0
    assert b.voltage_v == pytest.approx(16.8)


def _seconds_to(remaining: float, config: BatteryConfig, power_w: float) -> int:
    b = Battery(config)
    seconds = 0
    while b.remaining > remaining:
        b.draw(power_w, 1.0)
        seconds += 1
    return seconds


def test_sitl_battery_capacity_option_makes_the_pack_last_proportionally_longer() -> None:
    """``uav-oa sitl --battery-capacity-ah 12.5``: the SITL's pack is 2.5 times the default 5 Ah, so at the same
    (hover-class) power it reaches the plugin's 20 % floor 2.5 times later; the default stays the 5 Ah pack."""
    from uav_oa.cli_parser import build_parser
    from uav_oa.vehicle_commands import sitl_config

    default = sitl_config(build_parser().parse_args(["sitl"])).battery
    big = sitl_config(build_parser().parse_args(["sitl", "--battery-capacity-ah", "12.5"])).battery
    assert default == BatteryConfig() and big == BatteryConfig(capacity_ah=12.5)
    small_s, big_s = _seconds_to(0.2, default, 165.0), _seconds_to(0.2, big, 165.0)
    assert 15 * 60 < small_s < 30 * 60  # the 5 Ah pack at hover power
    assert big_s / small_s == pytest.approx(2.5, rel=0.002)


def test_partial_initial_charge() -> None:
    b = Battery(BatteryConfig(initial_soc=0.5))
    assert b.remaining == 0.5
    assert b.voltage_v == pytest.approx(4 * 3.84)


def test_overload_is_capped_at_the_pack_maximum() -> None:
    b = Battery()
    p_max = 16.8**2 / (4 * 0.02)
    b.draw(10 * p_max, 0.1)
    assert b.power_limited
    assert b.current_a == pytest.approx(16.8 / 0.04)
    assert b.voltage_v == pytest.approx(16.8 / 2)
    assert b.energy_wh == pytest.approx(p_max * 0.1 / 3600.0)


def test_zero_and_invalid_draws() -> None:
    b = Battery()
    b.draw(0.0, 1.0)
    assert b.current_a == 0.0 and b.consumed_ah == 0.0
    b.draw(100.0, 0.0)
    assert b.consumed_ah == 0.0 and b.current_a > 0.0
    for power, dt in ((math.nan, 0.1), (-1.0, 0.1), (math.inf, 0.1), (10.0, -0.1), (10.0, math.nan)):
        with pytest.raises(ValueError):
            b.draw(power, dt)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"cells": 0},
        {"cells": 2.5},
        {"capacity_ah": 0.0},
        {"internal_resistance_ohm": -0.1},
        {"initial_soc": 1.5},
        {"initial_soc": math.nan},
        {"cell_ocv": ((0.0, 3.3),)},
        {"cell_ocv": ((0.0, 3.3), (0.5, 3.2), (1.0, 4.2))},
        {"cell_ocv": ((0.0, 3.3), (0.5, 3.6), (0.5, 3.7), (1.0, 4.2))},
        {"cell_ocv": ((0.1, 3.3), (1.0, 4.2))},
    ],
)
def test_config_validation(kwargs: dict[str, object]) -> None:
    with pytest.raises(ConfigError):
        BatteryConfig(**kwargs)  # type: ignore[arg-type]
