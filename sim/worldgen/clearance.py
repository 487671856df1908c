"""Free space: distance from points to a world's obstacles, and the check that a spawn region is clear.

No primitive, and no person's start, lies within :data:`SPAWN_CLEARANCE_M` of any point of a
world's spawn region at any height of :data:`FLIGHT_BAND` (:func:`check_spawn`, run on every world
before it is returned).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from flight.commands import CommandConfig
from sim.scene import C_CENTER, C_COS, C_HALF, C_SIN, C_TYPE, PrimType, Region, World, compile_primitives

FloatArray = npt.NDArray[np.float64]

FLIGHT_Z = CommandConfig.altitude_m
"""Altitude the drone holds (m): the altitude-hold target of :class:`flight.commands.CommandConfig`."""
FLIGHT_BAND = (round(FLIGHT_Z - 0.3, 3), round(FLIGHT_Z + 0.3, 3))
"""Heights the drone's body may occupy (:data:`FLIGHT_Z` +- 0.3 m, 0.9-1.5 m)."""
SPAWN_CLEARANCE_M = 1.0
"""No obstacle within this distance of any spawn point (at any height of the flight band)."""
SPAWN_HEIGHTS = (FLIGHT_BAND[0], FLIGHT_Z, FLIGHT_BAND[1])
"""Heights at which a spawn region is checked: the band's bottom, the flight altitude, the band's top."""


def clearance_rows(rows: FloatArray, points: npt.ArrayLike) -> FloatArray:
    """Distance from each point (N, 3) to the nearest compiled primitive in ``rows`` (negative inside)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if rows.shape[0] == 0:
        return np.full(p.shape[0], np.inf)
    d = p[:, None, :] - rows[None, :, C_CENTER : C_CENTER + 3]  # (N, M, 3)
    c, s = rows[:, C_COS], rows[:, C_SIN]
    lx = c * d[..., 0] + s * d[..., 1]
    ly = -s * d[..., 0] + c * d[..., 1]
    lz = d[..., 2]
    half = rows[:, C_HALF : C_HALF + 3]
    q = np.stack([np.abs(lx), np.abs(ly), np.abs(lz)], axis=-1) - half  # (N, M, 3)
    box = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
    qr = np.hypot(lx, ly) - half[:, 0]
    qz = np.abs(lz) - half[:, 2]
    cyl = np.hypot(np.maximum(qr, 0.0), np.maximum(qz, 0.0)) + np.minimum(np.maximum(qr, qz), 0.0)
    sph = np.sqrt(lx * lx + ly * ly + lz * lz) - half[:, 0]
    kind = rows[:, C_TYPE]
    dist = np.where(kind == PrimType.BOX, box, np.where(kind == PrimType.CYLINDER, cyl, sph))
    out: FloatArray = dist.min(axis=1)
    return out


def world_rows(world: World, include_humans: bool = True) -> FloatArray:
    """Compiled static primitives, plus every person standing at their start when ``include_humans``."""
    boxes, cyls, sphs = list(world.boxes), list(world.cylinders), list(world.spheres)
    if include_humans:
        for h in world.humans:
            body, head = h.primitives_at(*h.start)
            cyls.append(body)
            sphs.append(head)
    return compile_primitives(boxes, cyls, sphs)


def clearance(world: World, points: npt.ArrayLike, include_humans: bool = True) -> FloatArray:
    """Distance from each point (N, 3) to the nearest obstacle surface (floor and ceiling excluded)."""
    return clearance_rows(world_rows(world, include_humans), points)


def spawn_points(region: Region, n: int = 7, heights: Sequence[float] = SPAWN_HEIGHTS) -> FloatArray:
    """An ``n`` x ``n`` grid over the spawn region (corners included) at each height: (n * n * H, 3)."""
    xs = np.linspace(region.x[0], region.x[1], n)
    ys = np.linspace(region.y[0], region.y[1], n)
    gx, gy, gz = np.meshgrid(xs, ys, np.asarray(heights, dtype=np.float64), indexing="ij")
    return np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)


def spawn_clearance(world: World) -> float:
    """Smallest clearance over the spawn grid (people at their starts included)."""
    return float(clearance(world, spawn_points(world.spawn)).min())


def check_spawn(world: World) -> World:
    """``world`` itself; a spawn region closer than :data:`SPAWN_CLEARANCE_M` to anything is a generator bug."""
    gap = spawn_clearance(world)
    if gap < SPAWN_CLEARANCE_M - 1e-9:
        raise RuntimeError(f"generator bug: spawn region of {world.name!r} has only {gap:.3f} m clearance")
    return world
