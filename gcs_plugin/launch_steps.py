"""The steps that take the vehicle from the ground into offboard, and PX4's quirks in each.

The PX4 parameters a real flight needs, arming retried until PX4 agrees, PX4's own end of a take-off, and
the wait until telemetry shows a commanded mode. Apart from :mod:`gcs_plugin.fly` so that the flight's state
machine reads as the order of these steps, and what each one waits for is told in one place.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

from flight.authority import Authority
from gcs_plugin.errors import LinkError
from gcs_plugin.link import TelemetrySnapshot, VehicleLink

REQUIRED_PARAMS: dict[str, tuple[str, Callable[[float], bool]]] = {
    "COM_RCL_EXCEPT": ("bit 2 (offboard) set, so offboard flies without RC", lambda v: int(v) & 4 != 0),
    "COM_OF_LOSS_T": ("<= 1.0 s, so a dead ground station is noticed fast", lambda v: 0 < v <= 1.0),
    "COM_OBL_RC_ACT": ("a hold or land action (5 Hold, 4 Land) on offboard loss", lambda v: int(v) in (4, 5)),
    "NAV_DLL_ACT": ("a data-link-loss action (not 0 = disabled)", lambda v: int(v) != 0),
}
"""PX4 parameters a real flight needs, what they should be, and the check."""


async def check_parameters(link: VehicleLink) -> list[str]:
    """Warnings for PX4 parameters that a real flight needs set differently (docs/px4.md lists them)."""
    warnings = []
    for name, (meaning, ok) in REQUIRED_PARAMS.items():
        try:
            value = await asyncio.wait_for(link.get_param(name), timeout=5.0)
        except Exception as err:
            warnings.append(f"could not read {name} ({err}); it should be {meaning}")
            continue
        if not ok(float(value)):
            warnings.append(f"{name} = {value}: it should be {meaning}")
    return warnings


async def arm_with_retries(link: VehicleLink, ready_timeout_s: float, retry_s: float,
                           status: Callable[[str], None]) -> None:
    """Arm, retried every ``retry_s`` while PX4 refuses; a :class:`LinkError` once ``ready_timeout_s`` is spent."""
    deadline = time.monotonic() + ready_timeout_s
    attempt = 0
    while True:
        attempt += 1
        try:
            await link.arm()
            return
        except LinkError as err:
            if time.monotonic() + retry_s > deadline:
                raise LinkError(f"arming refused {attempt} times over {ready_timeout_s:g} s: {err}") from err
            status(f"arming refused ({err}); retry {attempt} in {retry_s:g} s")
            await asyncio.sleep(retry_s)


def takeoff_done(link: VehicleLink, snap: TelemetrySnapshot) -> bool:
    """PX4 says the take-off is over: telemetry showed TAKEOFF (the authority holds the take-off) and now
    shows HOLD in the air. PX4 climbs to ``MIS_TAKEOFF_ALT`` by its own (barometric, AMSL) altitude, which
    on SIH differs from the local z by up to a metre."""
    cmd = link.authority.command
    return (cmd is not None and cmd.what == "takeoff" and link.authority.state is Authority.HELD
            and snap.flight_mode == "HOLD" and snap.landed_state == "IN_AIR")


async def wait_for_mode(link: VehicleLink) -> Authority:
    """Until telemetry shows the commanded mode (HELD), the grace period ends (REFUSED), or the pilot acts."""
    while True:
        state = link.poll_authority()
        if state is not Authority.PENDING:
            return state
        await asyncio.sleep(0.05)
