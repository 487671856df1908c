"""Obstacles in their own frame: crates, cabinets, pillars, poles, plants, tables, shelves, fans, a cafe's seats.

A template makes one :class:`~sim.worldgen.building.Obstacle` (origin at its footprint centre) from
the layout stream and the look; ``k`` scales its footprint and ``top`` is the ceiling height. The
horizontal structures (:data:`HORIZONTAL_KINDS`) have a part in the flight band
(:data:`sim.worldgen.clearance.FLIGHT_BAND`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sim.scene import Box, Cylinder, Material, Sphere, Texture
from sim.worldgen.building import Obstacle, Prim, place
from sim.worldgen.looks import Look
from sim.worldgen.rng import Rng

Template = Callable[[Rng, Look, float, float], Obstacle]
"""``(rng, look, top, k)`` -> an obstacle."""
HORIZONTAL_KINDS = frozenset({"table", "high_table", "signboard", "shelf", "fan", "counter"})
"""``kind`` of the horizontal structures (table tops, boards, fan discs)."""


def crate_stack(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """One to three crates stacked, each higher one smaller and turned a little."""
    n = rng.integer(1, 3)
    sx, sy = rng.uniform(0.5, 1.2) * k, rng.uniform(0.5, 1.2) * k
    z = 0.0
    prims: list[Prim] = []
    mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE, Texture.STRIPES))
    for i in range(n):
        h = rng.uniform(0.4, 0.9) if i < n - 1 else rng.uniform(0.5, 1.1)
        f = 1.0 if i == 0 else rng.uniform(0.6, 0.8) ** i
        yaw = 0.0 if i == 0 else rng.uniform(-15.0, 15.0)
        prims.append(Box((0.0, 0.0, z + h / 2), (sx * f, sy * f, h), yaw, mat, "crate"))
        z += h
        if rng.chance(0.35):
            mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE))
    return Obstacle(tuple(prims), sx / 2, sy / 2)


def cabinet(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A tall box, up to 0.1 m below the ceiling."""
    sx, sy, sz = rng.uniform(0.6, 1.5) * k, rng.uniform(0.4, 0.7) * k, min(top - 0.1, rng.uniform(1.4, 2.2))
    return Obstacle((Box((0.0, 0.0, sz / 2), (sx, sy, sz), 0.0, look.material(), "cabinet"),), sx / 2, sy / 2)


def pillar(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A square-ish pillar, floor to ceiling, in a wall material."""
    s = rng.uniform(0.3, 0.7) * k
    sy = s * rng.uniform(0.7, 1.3)
    return Obstacle((Box((0.0, 0.0, top / 2), (s, sy, top), 0.0, look.wall(), "pillar"),), s / 2, sy / 2)


def pole(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A thin round pole, floor to ceiling."""
    r = rng.uniform(0.05, 0.15) * k
    return Obstacle((Cylinder((0.0, 0.0), r, 0.0, top, look.material(), "pole"),), r, r)


def column(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A thick round column, floor to ceiling or 1-1.8 m high."""
    r = rng.uniform(0.25, 0.5) * k
    h = top if rng.chance(0.4) else rng.uniform(1.0, 1.8)
    return Obstacle((Cylinder((0.0, 0.0), r, 0.0, h, look.material(), "column"),), r, r)


def plant(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A pot with a round bush on top."""
    r = rng.uniform(0.18, 0.3) * k
    h = rng.uniform(0.35, 0.6)
    leaves = rng.uniform(0.3, 0.5) * k
    pot = Cylinder((0.0, 0.0), r, 0.0, h, look.material(), "pot")
    green = Material(look.color(((0.15, 0.4, 0.12), (0.25, 0.5, 0.2))), look.texture((Texture.NOISE,)), 0.1)
    bush = Sphere((0.0, 0.0, h + leaves * 0.8), leaves, green, "plant")
    return Obstacle((pot, bush), max(r, leaves), max(r, leaves))


def table(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A table whose top (0.95-1.1 m) lies in the flight band, on four legs."""
    sx, sy = rng.uniform(1.0, 1.8) * k, rng.uniform(0.6, 1.0) * k
    z = rng.uniform(0.95, 1.1)
    th = 0.05
    mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE))
    leg = look.material()
    prims: list[Prim] = [Box((0.0, 0.0, z - th / 2), (sx, sy, th), 0.0, mat, "table")]
    for ax in (-1, 1):
        for ay in (-1, 1):
            prims.append(
                Box(
                    (ax * (sx / 2 - 0.06), ay * (sy / 2 - 0.06), (z - th) / 2),
                    (0.05, 0.05, z - th),
                    0.0,
                    leg,
                    "table_leg",
                )
            )
    return Obstacle(tuple(prims), sx / 2, sy / 2)


def high_table(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A round high table (top at 1.05-1.15 m) on one leg and a foot disc."""
    r = rng.uniform(0.35, 0.55) * k
    z = rng.uniform(1.05, 1.15)
    mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.TILES))
    metal = look.material()
    return Obstacle(
        (
            Cylinder((0.0, 0.0), r, z - 0.04, z, mat, "high_table"),
            Cylinder((0.0, 0.0), 0.04, 0.03, z - 0.04, metal, "table_leg"),
            Cylinder((0.0, 0.0), 0.25, 0.0, 0.03, metal, "table_leg"),
        ),
        r,
        r,
    )


def signboard(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A board in the flight band, standing on two posts or hanging from the ceiling."""
    w = rng.uniform(1.0, 2.0) * k
    h = rng.uniform(0.5, 0.8)
    board = look.material(textures=(Texture.PLAIN, Texture.STRIPES, Texture.CHECKER, Texture.NOISE))
    post = look.material()
    if rng.chance(0.5):  # standing, on two posts
        z0 = rng.uniform(1.0, 1.35)
        z1 = z0 + h
        parts: list[Prim] = [Box((0.0, 0.0, (z0 + z1) / 2), (w, 0.04, h), 0.0, board, "signboard")]
        parts += [Cylinder((ax * (w / 2 - 0.05), 0.0), 0.03, 0.0, z1, post, "sign_post") for ax in (-1, 1)]
    else:  # hanging from the ceiling
        z0 = rng.uniform(1.3, 1.45)
        z1 = min(z0 + h, top - 0.3)
        parts = [Box((0.0, 0.0, (z0 + z1) / 2), (w, 0.04, z1 - z0), 0.0, board, "signboard")]
        parts += [Cylinder((ax * (w / 2 - 0.1), 0.0), 0.01, z1, top, post, "sign_post") for ax in (-1, 1)]
    return Obstacle(tuple(parts), w / 2, 0.1)


def shelf(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """An open shelf of four levels, sometimes with a back panel."""
    w = rng.uniform(1.2, 2.4) * k
    d = rng.uniform(0.35, 0.5)
    h = min(top - 0.2, rng.uniform(1.8, 2.2))
    mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE))
    levels = [0.1, rng.uniform(0.5, 0.75), rng.uniform(1.1, 1.35), h - 0.015]
    prims: list[Prim] = [
        Box((ax * (w / 2 - 0.02), 0.0, h / 2), (0.04, d, h), 0.0, mat, "shelf_side") for ax in (-1, 1)
    ]
    prims += [Box((0.0, 0.0, z), (w - 0.08, d, 0.03), 0.0, mat, "shelf") for z in levels]
    if rng.chance(0.4):
        prims.append(
            Box((0.0, -d / 2 + 0.01, h / 2), (w - 0.08, 0.02, h), 0.0, look.material(), "shelf_side")
        )
    return Obstacle(tuple(prims), w / 2, d / 2)


def fan(rng: Rng, look: Look, top: float, k: float) -> Obstacle:
    """A ceiling fan: its disc (1.35-1.45 m) in the flight band, a motor and a rod to the ceiling."""
    r = rng.uniform(0.5, 0.8) * k
    z0 = rng.uniform(1.35, 1.45)
    blade = look.material(textures=(Texture.PLAIN, Texture.WOOD, Texture.STRIPES))
    metal = look.material()
    return Obstacle(
        (
            Cylinder((0.0, 0.0), r, z0, z0 + 0.06, blade, "fan"),
            Cylinder((0.0, 0.0), 0.12, z0 + 0.06, z0 + 0.2, metal, "fan_motor"),
            Cylinder((0.0, 0.0), 0.025, z0 + 0.2, top, metal, "fan_rod"),
        ),
        r,
        r,
    )


VERTICAL_TEMPLATES: dict[str, tuple[Template, float]] = {
    "crate": (crate_stack, 3.0),
    "cabinet": (cabinet, 2.0),
    "pillar": (pillar, 1.5),
    "pole": (pole, 1.0),
    "column": (column, 1.5),
    "plant": (plant, 1.0),
}
"""Vertical obstacles of :func:`~sim.worldgen.rooms.room` and their weights."""
HORIZONTAL_TEMPLATES: dict[str, tuple[Template, float]] = {
    "table": (table, 2.0),
    "high_table": (high_table, 1.5),
    "signboard": (signboard, 1.5),
    "shelf": (shelf, 1.5),
    "fan": (fan, 1.0),
}
"""Horizontal structures of :func:`~sim.worldgen.rooms.room` and their weights."""

WALL_SIDE_TEMPLATES: dict[str, tuple[Template, float]] = {
    "crate": (crate_stack, 2.0),
    "cabinet": (cabinet, 2.0),
    "shelf": (shelf, 1.5),
    "table": (table, 1.0),
    "signboard": (signboard, 1.0),
    "plant": (plant, 1.0),
}
"""Obstacles set against a hallway's walls and their weights."""


def pick_template(rng: Rng, templates: dict[str, tuple[Template, float]]) -> Template:
    """One template of ``templates``, by weight."""
    return rng.weighted([(tpl, w) for tpl, w in templates.values()])


def chair(mat: Material) -> Obstacle:
    """A chair-like box with a back, its back towards +y."""
    seat = Box((0.0, 0.0, 0.23), (0.42, 0.42, 0.46), 0.0, mat, "chair")
    back = Box((0.0, 0.19, 0.72), (0.42, 0.05, 0.52), 0.0, mat, "chair")
    return Obstacle((seat, back), 0.21, 0.21)


def stool(mat: Material) -> Obstacle:
    """A round bar stool."""
    return Obstacle(
        (
            Cylinder((0.0, 0.0), 0.18, 0.7, 0.75, mat, "stool"),
            Cylinder((0.0, 0.0), 0.03, 0.0, 0.7, mat, "stool"),
        ),
        0.18,
        0.18,
    )


def table_group(rng: Rng, look: Look, high_fraction: float) -> Obstacle:
    """A cafe table with its seats, as one object."""
    chair_mat = look.material(textures=(Texture.WOOD, Texture.PLAIN, Texture.NOISE))
    top_mat = look.material(textures=(Texture.WOOD, Texture.PLAIN))
    metal = look.material()
    prims: list[Prim] = []
    if rng.chance(high_fraction):  # round high table with stools
        r = rng.uniform(0.35, 0.5)
        z = rng.uniform(1.05, 1.12)
        prims += [
            Cylinder((0.0, 0.0), r, z - 0.04, z, top_mat, "high_table"),
            Cylinder((0.0, 0.0), 0.04, 0.03, z - 0.04, metal, "table_leg"),
            Cylinder((0.0, 0.0), 0.25, 0.0, 0.03, metal, "table_leg"),
        ]
        n = rng.integer(2, 3)
        for s in range(n):
            a = 2 * math.pi * s / n + rng.uniform(-0.3, 0.3)
            prims += place(stool(chair_mat), (r + 0.25) * math.cos(a), (r + 0.25) * math.sin(a), 0.0)
        ext = r + 0.45
        return Obstacle(tuple(prims), ext, ext)
    long = rng.chance(0.3)
    sx = rng.uniform(1.4, 1.8) if long else rng.uniform(0.7, 0.85)
    sy = rng.uniform(0.75, 0.9) if long else sx
    z = 0.75
    prims += [
        Box((0.0, 0.0, z - 0.02), (sx, sy, 0.04), 0.0, top_mat, "cafe_table"),
        Box((0.0, 0.0, (z - 0.04) / 2), (0.08, 0.08, z - 0.04), 0.0, metal, "table_leg"),
    ]
    seats: list[tuple[float, float, float]] = []  # (x, y, yaw of the chair's back direction)
    per_side = 2 if long else 1
    for side in (-1, 1):
        for c in range(per_side):
            x = (c - (per_side - 1) / 2) * sx / per_side if per_side > 1 else 0.0
            if rng.chance(0.8):
                seats.append((x, side * (sy / 2 + 0.18), 0.0 if side > 0 else 180.0))
    if not long:
        for side in (-1, 1):
            if rng.chance(0.5):
                seats.append((side * (sx / 2 + 0.18), 0.0, -90.0 if side > 0 else 90.0))
    for x, y, yaw in seats:
        prims += place(chair(chair_mat), x, y, yaw + rng.uniform(-12.0, 12.0))
    return Obstacle(tuple(prims), sx / 2 + 0.45, sy / 2 + 0.45)
