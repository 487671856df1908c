"""The cafe: a counter, table groups with seats, pillars, plants, fans and walking people."""

from __future__ import annotations

import math

from sim.scene import Box, Cylinder, Human, Region, Texture, World
from sim.worldgen.building import Builder, Obstacle, finish
from sim.worldgen.clearance import SPAWN_CLEARANCE_M, clearance_rows, world_rows
from sim.worldgen.furniture import fan, plant, shelf, table_group
from sim.worldgen.looks import Look
from sim.worldgen.params import CafeParams
from sim.worldgen.placement import Footprint, region_footprint, scatter, spawn_rect
from sim.worldgen.rng import Rng, r3


def cafe(seed: int, p: CafeParams) -> World:
    """A cafe: a counter with a back shelf along one wall, tables with chair-like boxes, high tables with
    stools, plants, ceiling fans, pillars, a hanging menu board, and ``n_humans`` walking people."""
    rng, look = Rng(seed), Look(seed, p.texture_set)
    top = p.draw_ceiling(rng)
    w, d = p.draw_size(rng)
    area = (-w / 2, w / 2, -d / 2, d / 2)
    b = Builder()
    b.enclosure(*area, top, look, p.wall_panel_m)
    keep_out: list[Footprint] = []
    # counter along the north wall, a back shelf against the wall behind it
    cl = round(w * rng.uniform(0.35, 0.55), 2)
    cx = rng.uniform(-w / 2 + cl / 2 + 1.2, w / 2 - cl / 2 - 1.2)
    cy = d / 2 - 1.0 - 0.3
    body = look.material(textures=(Texture.WOOD, Texture.BRICK, Texture.TILES, Texture.PLAIN))
    top_mat = look.material(textures=(Texture.PLAIN, Texture.NOISE, Texture.WOOD))
    counter = Obstacle(
        (
            Box((0.0, 0.0, 0.525), (cl, 0.6, 1.05), 0.0, body, "counter"),
            Box((0.0, -0.05, 1.07), (cl + 0.1, 0.75, 0.04), 0.0, top_mat, "counter"),
        ),
        cl / 2 + 0.05,
        0.375,
    )
    b.put(counter, cx, cy, 0.0)
    keep_out.append(Footprint(cx, d / 2 - 0.7, cl / 2 + 0.05, 0.7, 0.0))  # counter and the staff aisle behind it
    back = shelf(rng, look, top, 1.0)
    b.put(back, cx, d / 2 - back.hy - 0.02, 180.0)
    menu_w = min(2.0, cl * 0.6)
    menu = Obstacle(
        (
            Box(
                (0.0, 0.0, 1.7),
                (menu_w, 0.04, 0.6),
                0.0,
                look.material(textures=(Texture.STRIPES, Texture.CHECKER)),
                "signboard",
            ),
            Cylinder((-menu_w / 2 + 0.1, 0.0), 0.01, 2.0, top, look.material(), "sign_post"),
            Cylinder((menu_w / 2 - 0.1, 0.0), 0.01, 2.0, top, look.material(), "sign_post"),
        ),
        menu_w / 2,
        0.02,
    )
    b.put(menu, cx, cy - 0.9, 0.0)
    spawn = spawn_rect(rng, (area[0], area[1], area[2], area[3] - 2.5), p.spawn_size, 0.8)
    keep_out.append(region_footprint(spawn, max(0.0, SPAWN_CLEARANCE_M + 0.05 - p.min_gap)))
    objects = [table_group(rng, look, p.high_table_fraction) for _ in range(p.n_tables)]
    pil_mat = look.wall()
    for _ in range(p.n_pillars):
        s = rng.uniform(0.4, 0.6)
        objects.append(
            Obstacle((Box((0.0, 0.0, top / 2), (s, s, top), 0.0, pil_mat, "pillar"),), s / 2, s / 2)
        )
    objects += [plant(rng, look, top, 1.0) for _ in range(p.n_plants)]
    placed = scatter(b, rng, objects, area, keep_out, p.min_gap, p.min_gap * 0.6)
    fans = [fan(rng, look, top, 0.9) for _ in range(p.n_fans)]
    scatter(b, rng, fans, area, [region_footprint(spawn, SPAWN_CLEARANCE_M + 0.05)], 0.5, 0.5)
    # people start on free floor, apart, away from the spawn region
    rows = world_rows(b.world(name="partial"), include_humans=False)
    spawn_zone = region_footprint(spawn, 1.5)
    starts: list[tuple[float, float]] = []
    for _ in range(p.n_humans):
        for _try in range(500):
            x, y = rng.uniform(area[0] + 0.4, area[1] - 0.4), rng.uniform(area[2] + 0.4, area[3] - 0.4)
            if spawn_zone.overlaps(Footprint(x, y, 0.3, 0.3, 0.0), 0.0):
                continue
            if any(math.hypot(x - a, y - c) < 1.2 for a, c in starts):
                continue
            if clearance_rows(rows, [(x, y, 1.0), (x, y, 0.4)]).min() < 0.55:
                continue
            starts.append((r3(x), r3(y)))
            break
        else:
            raise RuntimeError(f"cafe: no free floor for person {len(starts)} (seed {seed}); lower n_tables")
    for x, y in starts:
        clothes, skin = look.human()
        b.humans.append(
            Human(
                start=(x, y),
                speed_m_s=round(rng.uniform(*p.human_speed), 2),
                height_m=round(rng.uniform(1.6, 1.9), 2),
                body_radius_m=round(rng.uniform(0.18, 0.24), 2),
                head_radius_m=round(rng.uniform(0.1, 0.12), 2),
                material=clothes,
                skin=skin,
            )
        )
    return finish(
        b,
        look,
        p,
        generator="cafe",
        seed=seed,
        description=f"cafe {w} x {d} m, counter, {placed} table groups, pillars and plants, "
        f"{p.n_humans} walking people, ceiling {top} m",
        spawn=Region(spawn.x, spawn.y),
        ceiling_z=top,
    )
