"""Software in the loop: the simulated world as a PX4-like MAVLink vehicle (and, later, its camera).

* :mod:`sim.sitl.px4` -- PX4's modes and commander rules (pure logic);
* :mod:`sim.sitl.params` -- PX4's parameter table and its byte-wise encoding (pure logic);
* :mod:`sim.sitl.clock` -- the simulated clock (``speedup``) and which timers stay wall-clock;
* :mod:`sim.sitl.estimator` -- how the reported local frame differs from the world, as PX4's does;
* :mod:`sim.sitl.config` -- :class:`SitlConfig`, everything that defines one vehicle (checked when made);
* :mod:`sim.sitl.snapshot` -- :class:`VehicleSnapshot`, the vehicle after one physics step;
* :mod:`sim.sitl.streams` -- the telemetry streams by name: MAVLink ids, default rates, rate limits;
* :mod:`sim.sitl.vehicle` -- :class:`SitlVehicle`, the MAVLink 2 endpoint flying the world (its thread and physics);
* :mod:`sim.sitl.links` -- the vehicle's UDP links: ports, peers, received frames;
* :mod:`sim.sitl.telemetry` -- what the vehicle sends: streams, rates, message encoding;
* :mod:`sim.sitl.inbound` -- how the vehicle answers commands, setpoints, mode changes and parameters;
* :mod:`sim.sitl.runner` -- :func:`run_sitl`, start it, print where to connect, run until stopped.
"""

from sim.sitl.clock import FakeClock, SimClock
from sim.sitl.px4 import COLLISION_TEXT, PARAMS, Commander, CommanderConfig, FlightMode, ParamStore
from sim.sitl.vehicle import SitlConfig, SitlVehicle, VehicleSnapshot

__all__ = [
    "COLLISION_TEXT",
    "PARAMS",
    "Commander",
    "CommanderConfig",
    "FakeClock",
    "FlightMode",
    "ParamStore",
    "SimClock",
    "SitlConfig",
    "SitlVehicle",
    "VehicleSnapshot",
]
