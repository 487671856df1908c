"""Putting a world together: obstacles placed in the world frame, walls and enclosures, the finished :class:`World`.

Every coordinate a primitive gets here is rounded (:func:`sim.worldgen.rng.r3`, angles to 0.01 deg).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from sim.scene import Box, Cylinder, Human, Material, Sphere, World
from sim.worldgen.clearance import check_spawn
from sim.worldgen.looks import CEILINGS, FLOORS, Look
from sim.worldgen.params import LayoutParams
from sim.worldgen.rng import r3

Prim = Box | Cylinder | Sphere
"""A primitive of a world."""
WALL_T = 0.2
"""Enclosure wall thickness (m)."""
OVERLAP = 0.004
"""Adjacent wall panels overlap by this much, so no ray slips between them."""


@dataclass(frozen=True)
class Obstacle:
    """An obstacle in its own frame (origin at its footprint centre) with its footprint half extents."""

    prims: tuple[Prim, ...]
    hx: float
    hy: float


def place(obj: Obstacle, x: float, y: float, yaw_deg: float) -> list[Prim]:
    """The object's primitives moved to (x, y) and turned by ``yaw_deg``, coordinates rounded."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    out: list[Prim] = []
    for p in obj.prims:
        if isinstance(p, Box):
            lx, ly, lz = p.center
            yaw = (p.yaw_deg + yaw_deg + 180.0) % 360.0 - 180.0
            out.append(
                Box(
                    (r3(x + c * lx - s * ly), r3(y + s * lx + c * ly), r3(lz)),
                    (r3(p.size[0]), r3(p.size[1]), r3(p.size[2])),
                    round(yaw, 2) + 0.0,
                    p.material,
                    p.kind,
                )
            )
        elif isinstance(p, Cylinder):
            lx, ly = p.center
            out.append(
                Cylinder(
                    (r3(x + c * lx - s * ly), r3(y + s * lx + c * ly)),
                    r3(p.radius),
                    r3(p.z_min),
                    r3(p.z_max),
                    p.material,
                    p.kind,
                )
            )
        else:
            lx, ly, lz = p.center
            out.append(
                Sphere(
                    (r3(x + c * lx - s * ly), r3(y + s * lx + c * ly), r3(lz)),
                    r3(p.radius),
                    p.material,
                    p.kind,
                )
            )
    return out


class Builder:
    """Collects primitives and people, then makes the :class:`World`."""

    def __init__(self) -> None:
        self.boxes: list[Box] = []
        self.cylinders: list[Cylinder] = []
        self.spheres: list[Sphere] = []
        self.humans: list[Human] = []

    def add(self, prims: Sequence[Prim]) -> None:
        """Primitives already in the world frame."""
        for p in prims:
            if isinstance(p, Box):
                self.boxes.append(p)
            elif isinstance(p, Cylinder):
                self.cylinders.append(p)
            else:
                self.spheres.append(p)

    def put(self, obj: Obstacle, x: float, y: float, yaw_deg: float) -> None:
        """``obj`` placed at (x, y), turned by ``yaw_deg``."""
        self.add(place(obj, x, y, yaw_deg))

    def wall(
        self, a: tuple[float, float], b: tuple[float, float], height: float, mat: Material, t: float = WALL_T
    ) -> None:
        """A wall box whose centre line runs from ``a`` to ``b``."""
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        yaw = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))
        self.put(
            Obstacle(
                (Box((0.0, 0.0, height / 2.0), (length, t, height), 0.0, mat, "wall"),), length / 2, t / 2
            ),
            (a[0] + b[0]) / 2.0,
            (a[1] + b[1]) / 2.0,
            yaw,
        )

    def paneled_wall(
        self,
        a: tuple[float, float],
        b: tuple[float, float],
        height: float,
        mats: Sequence[Material],
        look: Look,
        panel_m: float,
        t: float = WALL_T,
    ) -> None:
        """A wall from ``a`` to ``b`` made of panels about ``panel_m`` long, each with one of ``mats``."""
        length = math.hypot(b[0] - a[0], b[1] - a[1])
        n = max(1, round(length / panel_m)) if panel_m > 0 else 1
        ux, uy = (b[0] - a[0]) / length, (b[1] - a[1]) / length
        for i in range(n):
            s0 = length * i / n - (OVERLAP if i > 0 else 0.0)
            s1 = length * (i + 1) / n + (OVERLAP if i < n - 1 else 0.0)
            mat = mats[0] if len(mats) == 1 or look.rng.chance(0.7) else look.rng.choice(mats[1:])
            self.wall((a[0] + ux * s0, a[1] + uy * s0), (a[0] + ux * s1, a[1] + uy * s1), height, mat, t)

    def enclosure(
        self, x0: float, x1: float, y0: float, y1: float, height: float, look: Look, panel_m: float
    ) -> None:
        """Four walls whose inner faces are the rectangle's sides."""
        mats = [look.wall(), look.wall()]
        h = WALL_T / 2.0
        self.paneled_wall((x0 - WALL_T, y0 - h), (x1 + WALL_T, y0 - h), height, mats, look, panel_m)
        self.paneled_wall((x1 + WALL_T, y1 + h), (x0 - WALL_T, y1 + h), height, mats, look, panel_m)
        self.paneled_wall((x0 - h, y1), (x0 - h, y0), height, mats, look, panel_m)
        self.paneled_wall((x1 + h, y0), (x1 + h, y1), height, mats, look, panel_m)

    def world(self, **kwargs: object) -> World:
        """The world of everything collected so far; ``kwargs`` are the other :class:`World` fields."""
        return World(
            boxes=tuple(self.boxes),
            cylinders=tuple(self.cylinders),
            spheres=tuple(self.spheres),
            humans=tuple(self.humans),
            **kwargs,  # type: ignore[arg-type]
        )


def texture_note(texture_set: str) -> str:
    """What a world's description says of a texture set other than the default."""
    return "" if texture_set == "default" else f"; {texture_set} textures"


def finish(
    b: Builder, look: Look, params: LayoutParams, *, generator: str, seed: int, description: str, **kw: object
) -> World:
    """The world of ``b``, with its floor, ceiling and lighting drawn last, checked to keep its spawn clear.

    ``description`` gets the texture set's note appended; ``kw`` are the other :class:`World` fields."""
    world = b.world(
        name=f"{generator}-{seed}",
        generator=generator,
        seed=seed,
        description=description + texture_note(params.texture_set),
        floor=look.plane(FLOORS),
        ceiling=look.plane(CEILINGS),
        lighting=look.lighting(params.lighting),
        **kw,
    )
    return check_spawn(world)
