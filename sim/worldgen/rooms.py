"""Enclosed floors with obstacles scattered over them: :func:`room` (varied obstacles and horizontal
structures) and :func:`poles` (poles and a few square pillars)."""

from __future__ import annotations

from sim.scene import Box, Cylinder, Region, World
from sim.worldgen.building import Builder, Obstacle, finish
from sim.worldgen.clearance import SPAWN_CLEARANCE_M
from sim.worldgen.furniture import HORIZONTAL_TEMPLATES, VERTICAL_TEMPLATES, pick_template
from sim.worldgen.looks import Look
from sim.worldgen.params import PolesParams, RoomParams
from sim.worldgen.placement import region_footprint, scatter, spawn_rect
from sim.worldgen.rng import Rng


def room(seed: int, p: RoomParams) -> World:
    """An enclosed area with scattered static obstacles of varied size and shape (crates, cabinets,
    pillars, poles, columns, plants) and horizontal structures (tables, high tables, signboards,
    shelves, ceiling-fan discs) that cut through the flight band; the spawn region near the middle."""
    rng, look = Rng(seed), Look(seed, p.texture_set)
    top = p.draw_ceiling(rng)
    w, d = p.draw_size(rng)
    area = (-w / 2, w / 2, -d / 2, d / 2)
    b = Builder()
    b.enclosure(*area, top, look, p.wall_panel_m)
    spawn = spawn_rect(rng, area, p.spawn_size, 0.5)
    n = round(p.density * w * d / 100.0)
    n_h = min(n, max(p.min_horizontal, round(n * p.horizontal_fraction)))
    kinds = [True] * n_h + [False] * (n - n_h)
    rng.shuffle(kinds)
    objects = [
        pick_template(rng, HORIZONTAL_TEMPLATES if h else VERTICAL_TEMPLATES)(rng, look, top, p.obstacle_scale)
        for h in kinds
    ]
    keep_out = [region_footprint(spawn, max(0.0, SPAWN_CLEARANCE_M + 0.05 - p.min_gap))]
    placed = scatter(b, rng, objects, area, keep_out, p.min_gap, p.min_gap)
    return finish(
        b,
        look,
        p,
        generator="room",
        seed=seed,
        description=f"room {w} x {d} m, {placed} obstacles, ceiling {top} m",
        spawn=Region(spawn.x, spawn.y),
        ceiling_z=top,
    )


def poles(seed: int, p: PolesParams) -> World:
    """A small enclosed area with poles (floor to ceiling, with a base collar) and a few square pillars."""
    rng, look = Rng(seed), Look(seed, p.texture_set)
    top = p.draw_ceiling(rng)
    w, d = p.draw_size(rng)
    area = (-w / 2, w / 2, -d / 2, d / 2)
    b = Builder()
    b.enclosure(*area, top, look, p.wall_panel_m)
    spawn = spawn_rect(rng, area, p.spawn_size, 0.6)
    pole_mat = look.material()
    objects = []
    for _ in range(round(p.density * w * d / 100.0)):
        r = rng.uniform(*p.radius)
        mat = pole_mat if rng.chance(0.6) else look.material()
        if rng.chance(p.square_fraction):
            s = 2 * r + 0.1
            objects.append(
                Obstacle((Box((0.0, 0.0, top / 2), (s, s, top), 0.0, mat, "pillar"),), s / 2, s / 2)
            )
        else:
            collar = Cylinder((0.0, 0.0), r + 0.06, 0.0, 0.12, look.material(), "pole_base")
            objects.append(
                Obstacle((Cylinder((0.0, 0.0), r, 0.0, top, mat, "pole"), collar), r + 0.06, r + 0.06)
            )
    keep_out = [region_footprint(spawn, max(0.0, SPAWN_CLEARANCE_M + 0.05 - p.min_gap))]
    placed = scatter(b, rng, objects, area, keep_out, p.min_gap, p.min_gap)
    return finish(
        b,
        look,
        p,
        generator="poles",
        seed=seed,
        description=f"enclosed area {w} x {d} m with {placed} poles, ceiling {top} m",
        spawn=Region(spawn.x, spawn.y),
        ceiling_z=top,
    )
