"""The demo's flight as configured: a long ``--duration`` is flown, not cut short by the supervisor's default limit."""

from __future__ import annotations

from pathlib import Path

from flight.safety import SupervisorConfig
from uav_oa.demo import DemoConfig, fly_config


def test_the_supervisor_limit_follows_a_long_demo_duration(tmp_path: Path) -> None:
    default = SupervisorConfig().max_flight_time_s
    assert fly_config(DemoConfig(), tmp_path).supervisor.max_flight_time_s == default  # 60 s: the default stays
    long = fly_config(DemoConfig(duration_s=default + 100.0), tmp_path)
    assert long.duration_s == default + 100.0
    assert long.supervisor.max_flight_time_s > long.duration_s  # it lands on --duration, not on the limit
