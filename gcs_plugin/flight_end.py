"""How a flight ends once avoidance stops: the plugin makes the vehicle safe, or, when the pilot has it,
only records until the disarm.

Apart from :mod:`gcs_plugin.fly` because this is the one path every exit of a flight goes through (its
``finally``): each step tolerates the one before failing, and a vehicle whose telemetry is gone is left to
PX4's own failsafe.
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
import time
from collections.abc import Callable

from flight.actions import VelocityCommand
from gcs_plugin.errors import LinkError
from gcs_plugin.link import VehicleLink

log = logging.getLogger(__name__)


async def record_until_disarm(link: VehicleLink, stop: threading.Event, status: Callable[[str], None]) -> bool:
    """The pilot has the vehicle: command nothing, keep the telemetry (and the bag) until the disarm, the
    vehicle being lost, or the operator's stop. Returns True when the disarm was seen."""
    try:
        await link.wait_until(lambda s: not s.armed or stop.is_set(), math.inf, "the pilot's landing and disarm",
                              progress=status, pilot_ok=True)
    except LinkError as err:
        log.error("%s", err)
    if link.snapshot.armed:
        status("stopped recording with the vehicle still armed: the pilot has it")
        return False
    status("disarmed by the pilot or PX4")
    return True


async def make_safe(link: VehicleLink, offboard_started: bool, status: Callable[[str], None], *,
                    land_timeout_s: float, rtl_timeout_s: float, already_landing: bool = False,
                    returning: bool = False) -> bool:
    """Zero velocity, leave offboard, land, wait for disarm; each step tolerates the previous failing.

    ``already_landing``: the vehicle accepted the supervisor's land or RTL; it is not switched to Hold
    (offboard stop) and back, which would interrupt the descent and cancel an RTL. A vehicle whose
    telemetry is gone gets no commands that would only time out (PX4 lands on its own on data-link
    loss when ``NAV_DLL_ACT`` is set). The disarm is awaited ``rtl_timeout_s`` when ``returning``,
    else ``land_timeout_s``. Returns True when the disarm was seen.
    """
    try:
        link.send_velocity(VelocityCommand.zero())
    except LinkError as err:
        log.error("could not send zero velocity: %s", err)
    seen = link.snapshot.position_time
    if seen is not None and time.monotonic() - seen > link.config.lost_after_s:
        log.error("vehicle lost: no telemetry for %.1f s; it is not commanded any more, PX4's data-link-loss "
                  "failsafe (NAV_DLL_ACT) must bring it down", time.monotonic() - seen)
        return False
    if offboard_started and not already_landing:
        try:
            await asyncio.wait_for(link.stop_offboard(), timeout=5.0)
        except Exception as err:
            log.error("could not stop offboard: %s", err)
    snap = link.snapshot
    if snap.armed and not already_landing:
        try:  # also on the ground: the landed state telemetry lags a take-off, and PX4 disarms after a land
            await asyncio.wait_for(link.land(), timeout=5.0)
        except Exception as err:
            log.error("could not command land: %s", err)
    try:
        timeout, what = (rtl_timeout_s, "return to launch and disarm") if returning else (
            land_timeout_s, "landing and disarm")
        await link.wait_until(lambda s: not s.armed, timeout, what, progress=status)
        status("landed and disarmed")
        return True
    except LinkError as err:
        log.error("%s", err)
        return False
