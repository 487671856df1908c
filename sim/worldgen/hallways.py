"""Hallways: :func:`hallway` (straight, closed at both ends, pilasters and obstacles against its walls)
and :func:`turns_hallway` (the energy hallway: two 45-degree turns and a goal after the second)."""

from __future__ import annotations

import math

from sim.scene import Box, Cylinder, Goal, Region, World
from sim.worldgen.building import WALL_T, Builder, Obstacle, finish
from sim.worldgen.clearance import SPAWN_CLEARANCE_M
from sim.worldgen.furniture import WALL_SIDE_TEMPLATES, pick_template
from sim.worldgen.looks import Look
from sim.worldgen.params import HallwayParams, TurnsHallwayParams
from sim.worldgen.placement import Footprint
from sim.worldgen.rng import Rng, r3


def hallway(seed: int, p: HallwayParams) -> World:
    """A straight hallway along +x, closed at both ends; the spawn is near the west end facing east."""
    rng, look = Rng(seed), Look(seed, p.texture_set)
    top = p.draw_ceiling(rng)
    length_m, width_m = round(rng.span(p.length), 2), round(rng.span(p.width), 2)
    if width_m < 2 * SPAWN_CLEARANCE_M + 0.2 or length_m < 8.0:
        raise ValueError(f"hallway: width must be >= 2.2 m and length >= 8 m, got {width_m} and {length_m}")
    hw = width_m / 2
    b = Builder()
    b.enclosure(0.0, length_m, -hw, hw, top, look, p.wall_panel_m)
    sx1 = 3.0
    spawn = Region((1.2, sx1), (r3(-(hw - SPAWN_CLEARANCE_M - 0.05)), r3(hw - SPAWN_CLEARANCE_M - 0.05)))
    free_from = sx1 + SPAWN_CLEARANCE_M + 0.5
    keep_out: list[Footprint] = []
    if p.pillar_spacing > 0:
        pil_mat = look.wall()
        depth, wide = rng.uniform(0.15, 0.25), rng.uniform(0.3, 0.5)
        x = p.pillar_spacing / 2 + rng.uniform(0.0, p.pillar_spacing / 2)
        while x < length_m - 0.5:
            if x > free_from:
                for side in (-1, 1):
                    obj = Obstacle(
                        (Box((0.0, 0.0, top / 2), (wide, depth + 0.05, top), 0.0, pil_mat, "pillar"),),
                        wide / 2,
                        depth / 2,
                    )
                    y = side * (hw - depth / 2 + 0.025)
                    b.put(obj, x, y, 0.0)
                    keep_out.append(Footprint(x, y, wide / 2, depth / 2, 0.0))
            x += p.pillar_spacing
    placed = 0
    for _ in range(p.n_obstacles):
        obj = pick_template(rng, WALL_SIDE_TEMPLATES)(rng, look, top, 1.0)
        if width_m - 2 * obj.hy - 0.3 < p.min_passage:  # too deep for this hallway: leave it out
            continue
        for _try in range(100):
            side = rng.choice((-1, 1))
            x = rng.uniform(free_from + obj.hx, length_m - obj.hx - 0.05)
            y = side * (hw - obj.hy - 0.03)
            rect = Footprint(x, y, obj.hx, obj.hy, 0.0)
            if any(rect.overlaps(o, 1.0) for o in keep_out):
                continue
            keep_out.append(rect)
            b.put(obj, x, y, 0.0 if side < 0 else 180.0)
            placed += 1
            break
    spread = math.radians(p.spawn_yaw_spread_deg)
    return finish(
        b,
        look,
        p,
        generator="hallway",
        seed=seed,
        description=f"straight hallway {length_m} x {width_m} m, {placed} obstacles, ceiling {top} m",
        spawn=Region(spawn.x, spawn.y, (-spread, spread)),
        ceiling_z=top,
    )


def turns_hallway(seed: int, p: TurnsHallwayParams) -> World:
    """The energy hallway: three straight segments joined by two 45-degree turns, a goal after the second.

    The first segment starts at the origin along +x; the spawn region is 1.2-2.0 m into it, facing
    along it; the goal is ``goal_distance`` m into the third segment, on its centre line. The seed
    draws only the look: the geometry follows from the parameters."""
    rng, look = Rng(seed), Look(seed, p.texture_set)
    width, lengths, turns = p.width, p.lengths, p.turns
    signs = [1.0 if turn == "left" else -1.0 for turn in turns]
    top = p.draw_ceiling(rng)
    headings = [0.0, signs[0] * math.pi / 4, (signs[0] + signs[1]) * math.pi / 4]
    pts = [(0.0, 0.0)]
    for L, h in zip(lengths, headings, strict=True):
        pts.append((pts[-1][0] + L * math.cos(h), pts[-1][1] + L * math.sin(h)))
    b = Builder()
    mats = [look.wall(), look.wall()]
    t = WALL_T
    half = width / 2 + t / 2
    for side in (1.0, -1.0):
        normals = [(-math.sin(h) * side, math.cos(h) * side) for h in headings]
        ends = [(pts[0][0] + half * normals[0][0], pts[0][1] + half * normals[0][1])]
        for k in (1, 2):
            n1, n2 = normals[k - 1], normals[k]
            f = half / (1.0 + n1[0] * n2[0] + n1[1] * n2[1])
            ends.append((pts[k][0] + f * (n1[0] + n2[0]), pts[k][1] + f * (n1[1] + n2[1])))
        ends.append((pts[3][0] + half * normals[2][0], pts[3][1] + half * normals[2][1]))
        for k in range(3):
            b.paneled_wall(ends[k], ends[k + 1], top, mats, look, p.wall_panel_m)
        for k in (1, 2):  # fill the joint; on the inside of a turn the notch reaches a little farther
            inner = signs[k - 1] * side > 0
            r = (t / 2) / math.cos(math.pi / 8) if inner else t / 2
            b.add([Cylinder((r3(ends[k][0]), r3(ends[k][1])), r3(r + 0.002), 0.0, top, mats[0], "wall")])
    for k, h in ((0, headings[0] + math.pi), (3, headings[2])):  # end walls
        ux, uy = math.cos(h), math.sin(h)
        cx, cy = pts[k][0] + ux * t / 2, pts[k][1] + uy * t / 2
        nx, ny = -uy, ux
        e = width / 2 + t
        b.wall((cx - nx * e, cy - ny * e), (cx + nx * e, cy + ny * e), top, mats[0])
    c3, s3 = math.cos(headings[2]), math.sin(headings[2])
    goal = Goal(r3(pts[2][0] + p.goal_distance * c3), r3(pts[2][1] + p.goal_distance * s3), p.goal_radius)
    spread = math.radians(p.spawn_yaw_spread_deg)
    y_half = r3(min(0.3, width / 2 - SPAWN_CLEARANCE_M - 0.05))
    return finish(
        b,
        look,
        p,
        generator="turns_hallway",
        seed=seed,
        description=f"energy hallway {width} m wide, segments {lengths[0]}/{lengths[1]}/{lengths[2]} m, "
        f"turns {turns[0]}/{turns[1]} 45 deg, goal {p.goal_distance} m past the second turn",
        spawn=Region((1.2, 2.0), (-y_half, y_half), (-spread, spread)),
        goal=goal,
        ceiling_z=top,
    )
