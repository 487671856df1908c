"""The steps that take the vehicle from the ground into offboard, and PX4's quirks in each.

The PX4 parameters a real flight needs, arming retried until PX4 agrees, PX4's own end of a take-off, and
the wait until telemetry shows a commanded mode. Apart from :mod:`gcs_plugin.fly` so that the flight's state
machine reads as the order of these steps, and what each one waits for is told in one place.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable

from flight.actions import VelocityCommand
from flight.authority import Authority
from flight.commands import CommandConfig, altitude_hold_down_speed
from gcs_plugin.errors import LinkError, PluginError
from gcs_plugin.link import TelemetrySnapshot, VehicleLink

CLIMB_REACHED = 0.9
"""The take-off and the climb in offboard end at this share of the avoidance altitude."""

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


def reached_altitude(snap: TelemetrySnapshot, target_m: float) -> bool:
    """The hold's height (the rangefinder's where the vehicle has one, :mod:`flight.height`) is at
    :data:`CLIMB_REACHED` of ``target_m``."""
    return snap.hold_height().height_m >= CLIMB_REACHED * target_m


async def climb_in_offboard(link: VehicleLink, commands: CommandConfig, timeout_s: float, stop: threading.Event,
                            status: Callable[[str], None]) -> None:
    """Straight up in offboard until :func:`reached_altitude`, before avoiding: PX4 ends its own take-off by its
    estimated height, and on SIH it did so with the vehicle still on the floor (2026-12-21: rangefinder 0.01 m,
    estimate 0.52 m). Returns at once where the vehicle is already there, when the pilot takes it or the
    operator stops (the flight's end takes over); a :class:`PluginError` after ``timeout_s``."""
    target = commands.altitude_m
    held = link.snapshot.hold_height()
    if held.height_m >= CLIMB_REACHED * target:
        return
    status(f"climbing in offboard to {target:g} m before avoiding: the {held.source.value} reads "
           f"{held.height_m:.2f} m (PX4 ended its take-off by its estimate, {held.estimate_m:.2f} m)")
    deadline = time.monotonic() + timeout_s
    while not (link.pilot_has_it or stop.is_set()):
        held = link.snapshot.hold_height()
        if held.height_m >= CLIMB_REACHED * target:
            status(f"at {held.height_m:.2f} m by the {held.source.value}")
            return
        if time.monotonic() > deadline:
            raise PluginError(f"the climb in offboard did not reach {CLIMB_REACHED * target:.2f} m within "
                              f"{timeout_s:g} s (the {held.source.value} reads {held.height_m:.2f} m)")
        link.send_velocity(VelocityCommand(0.0, 0.0, altitude_hold_down_speed(held.height_m, commands), 0.0))
        await asyncio.sleep(0.1)


async def wait_for_mode(link: VehicleLink) -> Authority:
    """Until telemetry shows the commanded mode (HELD), the grace period ends (REFUSED), or the pilot acts."""
    while True:
        state = link.poll_authority()
        if state is not Authority.PENDING:
            return state
        await asyncio.sleep(0.05)
