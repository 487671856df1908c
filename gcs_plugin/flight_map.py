"""A flight drawn over its world, top down: the obstacles of ``uav-oa sim view`` and the flown path from the bag.

The SITL's local frame has the world origin as its origin (:mod:`sim.sitl.telemetry`), so the bag's
odometry (ENU, :mod:`gcs_plugin.flight_log`) lies directly on the world's map. Drawing is
:func:`sim.view.draw_map`'s and reading is ``uav-oa analyze``'s (:mod:`gcs_plugin.analysis`), so the
picture is the one a person already knows from both.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bags.reader import read_bag
from gcs_plugin.analysis.series import FlightData, load_flight
from sim.scene import World
from sim.view import Flight, draw_map


def flight_from_data(data: FlightData, collided: bool) -> Flight | None:
    """The flown path at each decision (positions interpolated from odometry) and the actions taken;
    None when the bag holds fewer than two odometry messages."""
    if data.position_t.size < 2:
        return None
    t, pos = data.position_t, data.position
    yaw = data.yaw if data.yaw.size == t.size else np.zeros(t.size)
    if data.action_t.size:
        at = data.action_t
        points = np.stack([np.interp(at, t, pos[:, k]) for k in range(3)], axis=1)  # (N, 3)
        points = np.concatenate([points, pos[-1:]], axis=0)  # (N + 1, 3): the last leg ends at the end
        yaws = np.append(np.interp(at, t, np.unwrap(yaw)), yaw[-1])
        actions = [int(a) for a in data.actions]
    else:  # no action topic: the path alone, drawn as straight legs
        points, yaws = pos, yaw
        actions = [0] * (len(pos) - 1)
    return Flight(positions=points, yaws=yaws, actions=actions, collided=collided, frames=[])


def draw_flight_map(world: World, bag: Path, png: Path, collided: bool = False) -> Path | None:
    """Write ``png``: ``world`` with the flight recorded in ``bag``; None when the bag has no path."""
    data: FlightData = read_bag([bag], load_flight)
    flight = flight_from_data(data, collided)
    if flight is None:
        return None
    png.parent.mkdir(parents=True, exist_ok=True)
    draw_map(world, flight, png)
    return png
