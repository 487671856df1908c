"""Where things go on the floor: oriented footprints that must not overlap, random scattering, spawn regions.

Placement is 2D (footprints on the floor); :mod:`sim.worldgen.clearance` checks the result in 3D.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from sim.scene import Region
from sim.worldgen.building import Builder, Obstacle
from sim.worldgen.clearance import SPAWN_CLEARANCE_M
from sim.worldgen.rng import Rng, r3


@dataclass(frozen=True)
class Footprint:
    """An oriented footprint rectangle."""

    x: float
    y: float
    hx: float
    hy: float
    yaw: float
    """rad"""

    def corners(self, grow: float = 0.0) -> list[tuple[float, float]]:
        """The four corners, the rectangle grown by ``grow`` on every side."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hx, hy = self.hx + grow, self.hy + grow
        return [
            (self.x + c * ax - s * ay, self.y + s * ax + c * ay)
            for ax, ay in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
        ]

    def overlaps(self, other: Footprint, gap: float) -> bool:
        """True when the rectangles, each grown by ``gap / 2``, intersect (separating-axis test)."""
        g = gap / 2.0
        if (
            math.hypot(self.x - other.x, self.y - other.y)
            > math.hypot(self.hx, self.hy) + math.hypot(other.hx, other.hy) + gap
        ):
            return False
        a, b = self.corners(g), other.corners(g)
        for yaw in (self.yaw, other.yaw):
            for ax, ay in ((math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))):
                pa = [px * ax + py * ay for px, py in a]
                pb = [px * ax + py * ay for px, py in b]
                if max(pa) < min(pb) or max(pb) < min(pa):
                    return False
        return True


def scatter(
    b: Builder,
    rng: Rng,
    objects: Sequence[Obstacle],
    area: tuple[float, float, float, float],
    keep_out: list[Footprint],
    gap: float,
    wall_gap: float,
    tries: int = 300,
) -> int:
    """Place objects at random (x, y, yaw) in ``area`` without overlap (``gap`` apart); returns how many."""
    x0, x1, y0, y1 = area
    placed = 0
    for obj in objects:
        for _ in range(tries):
            yaw = rng.uniform(-180.0, 180.0)
            rect = Footprint(rng.uniform(x0, x1), rng.uniform(y0, y1), obj.hx, obj.hy, math.radians(yaw))
            if any(
                not (x0 + wall_gap <= cx <= x1 - wall_gap and y0 + wall_gap <= cy <= y1 - wall_gap)
                for cx, cy in rect.corners()
            ):
                continue
            if any(rect.overlaps(o, gap) for o in keep_out):
                continue
            keep_out.append(rect)
            b.put(obj, rect.x, rect.y, yaw)
            placed += 1
            break
    return placed


def spawn_rect(
    rng: Rng, area: tuple[float, float, float, float], size: tuple[float, float], central: float
) -> Region:
    """A spawn region of ``size`` inside the middle ``central`` fraction of ``area``."""
    x0, x1, y0, y1 = area
    if min(x1 - x0 - size[0], y1 - y0 - size[1]) < 2 * SPAWN_CLEARANCE_M + 0.2:
        raise ValueError(
            f"the floor ({x1 - x0:.2f} x {y1 - y0:.2f} m) is too small for a {size[0]} x {size[1]} m "
            f"spawn region with {SPAWN_CLEARANCE_M} m clearance"
        )
    cx = (x0 + x1) / 2 + rng.uniform(-0.5, 0.5) * central * max(
        0.0, (x1 - x0) - size[0] - 2 * SPAWN_CLEARANCE_M - 0.4
    )
    cy = (y0 + y1) / 2 + rng.uniform(-0.5, 0.5) * central * max(
        0.0, (y1 - y0) - size[1] - 2 * SPAWN_CLEARANCE_M - 0.4
    )
    return Region(
        (r3(cx - size[0] / 2), r3(cx + size[0] / 2)), (r3(cy - size[1] / 2), r3(cy + size[1] / 2))
    )


def region_footprint(region: Region, margin: float) -> Footprint:
    """The footprint of ``region`` grown by ``margin`` on every side."""
    return Footprint(
        (region.x[0] + region.x[1]) / 2,
        (region.y[0] + region.y[1]) / 2,
        (region.x[1] - region.x[0]) / 2 + margin,
        (region.y[1] - region.y[0]) / 2 + margin,
        0.0,
    )
