"""gcs_plugin.launch_steps.climb_in_offboard on a stand-in link (the e2e test in tests/e2e/test_fly.py flies it
with real MAVSDK): straight up until the hold's height is reached, nothing sent once the pilot or the operator
has the vehicle, one error when the climb takes too long."""

from __future__ import annotations

import asyncio
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import pytest

from flight.actions import VelocityCommand
from flight.commands import CommandConfig
from flight.height import RangeReading
from gcs_plugin.errors import PluginError
from gcs_plugin.launch_steps import climb_in_offboard
from gcs_plugin.link import TelemetrySnapshot


@dataclass
class ClimbingLink:
    """Its rangefinder reads ``climb_m`` more after every setpoint (none at all when ``climb_m`` is 0)."""

    height_m: float
    climb_m: float
    pilot_has_it: bool = False
    sent: list[VelocityCommand] = field(default_factory=list)

    @property
    def snapshot(self) -> TelemetrySnapshot:
        return TelemetrySnapshot(position_ned=(0.0, 0.0, -0.6), ground_z_m=0.0, roll_deg=0.0, pitch_deg=0.0,
                                 rangefinder=RangeReading(self.height_m, 0.0, 100.0, time.monotonic()))

    def send_velocity(self, cmd: VelocityCommand) -> None:
        self.sent.append(cmd)
        self.height_m += self.climb_m


def climb(link: Any, timeout_s: float = 5.0, stop: threading.Event | None = None) -> list[str]:
    said: list[str] = []
    asyncio.run(climb_in_offboard(link, CommandConfig(), timeout_s, stop or threading.Event(), said.append))
    return said


def test_it_climbs_straight_up_by_the_rangefinder_until_the_altitude() -> None:
    link = ClimbingLink(height_m=0.01, climb_m=0.3)  # the estimate says 0.6 m: PX4's take-off ended there
    said = climb(link)
    assert len(link.sent) == 4 and link.height_m >= 0.9 * 1.2
    assert all(c.forward_m_s == 0 and c.yawspeed_deg_s == 0 and c.down_m_s < 0 for c in link.sent), link.sent
    assert "the rangefinder reads 0.01 m" in said[0] and "estimate, 0.60 m" in said[0]


def test_nothing_is_sent_when_already_there_or_the_pilot_or_operator_has_it() -> None:
    assert climb(ClimbingLink(height_m=1.15, climb_m=0.3)) == []
    pilot = ClimbingLink(height_m=0.0, climb_m=0.3, pilot_has_it=True)
    climb(pilot)
    stopped = ClimbingLink(height_m=0.0, climb_m=0.3)
    stop = threading.Event()
    stop.set()
    climb(stopped, stop=stop)
    assert pilot.sent == [] and stopped.sent == []


def test_a_climb_that_never_arrives_is_one_error() -> None:
    with pytest.raises(PluginError, match=r"did not reach 1.08 m within 0.3 s \(the rangefinder reads 0.00 m\)"):
        climb(ClimbingLink(height_m=0.0, climb_m=0.0), timeout_s=0.3)
