"""What the SITL vehicle is after one physics step: :class:`VehicleSnapshot`, immutable, read from any thread.

:class:`sim.sitl.vehicle.SitlVehicle` makes one per step (and re-exports this class); telemetry encodes it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sim.dynamics import VehicleState
from sim.sitl.px4 import FlightMode, LandedState

__all__ = ["VehicleSnapshot"]


@dataclass(frozen=True)
class VehicleSnapshot:
    """The vehicle after one physics step (immutable; safe to keep and read from any thread)."""

    time_s: float
    """Simulated time since start (s)."""
    state: VehicleState
    """JSBSim state."""
    mode: FlightMode
    armed: bool
    landed_state: LandedState
    crashed: bool
    collisions: int
    respawns: int
    """Collisions the vehicle was put back in the air after (``on_collision = "respawn"``)."""
    battery_voltage_v: float
    battery_current_a: float
    battery_remaining: float
    """0..1."""
    battery_energy_wh: float
    """Energy drawn since start (Wh)."""
    people: npt.NDArray[np.float64]
    """Compiled primitives of the people at this step (a private copy)."""
