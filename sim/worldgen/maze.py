"""The maze: narrow pathways (1.5-2.5 m) carved through a grid of cells, and no scattered obstacles."""

from __future__ import annotations

import math

from sim.scene import Region, World
from sim.worldgen.building import WALL_T, Builder, finish
from sim.worldgen.clearance import SPAWN_CLEARANCE_M
from sim.worldgen.looks import Look
from sim.worldgen.params import MazeParams
from sim.worldgen.rng import Rng, r3


def maze(seed: int, p: MazeParams) -> World:
    """A maze of narrow pathways and no scattered obstacles.

    A grid of ``cells`` whose columns and rows have free widths drawn from ``width``; a random
    depth-first maze with a bias to go straight, plus ``loops`` x (number of cells) extra openings.
    The spawn is at the start of the longest straight pathway, facing along it (the row and column
    of the spawn cell are widened to 2.2 m so it keeps 1 m clearance)."""
    rng, look = Rng(seed), Look(seed, p.texture_set)
    nx, ny = p.cells
    top = p.draw_ceiling(rng)
    # open_e[i][j]: passage between cell (i, j) and (i + 1, j); open_n[i][j]: between (i, j) and (i, j + 1)
    open_e = [[False] * ny for _ in range(nx - 1)]
    open_n = [[False] * (ny - 1) for _ in range(nx)]
    steps = ((1, 0), (0, 1), (-1, 0), (0, -1))

    def carve(i: int, j: int, di: int, dj: int) -> None:
        if di:
            open_e[min(i, i + di)][j] = True
        else:
            open_n[i][min(j, j + dj)] = True

    seen = [[False] * ny for _ in range(nx)]
    start = (rng.integer(0, nx - 1), rng.integer(0, ny - 1))
    stack: list[tuple[int, int, int]] = [(start[0], start[1], rng.integer(0, 3))]
    seen[start[0]][start[1]] = True
    while stack:
        i, j, last = stack[-1]
        options = [
            k
            for k, (di, dj) in enumerate(steps)
            if 0 <= i + di < nx and 0 <= j + dj < ny and not seen[i + di][j + dj]
        ]
        if not options:
            stack.pop()
            continue
        k = last if last in options and rng.chance(p.straightness) else rng.choice(options)
        di, dj = steps[k]
        carve(i, j, di, dj)
        seen[i + di][j + dj] = True
        stack.append((i + di, j + dj, k))
    closed = [(i, j, 1, 0) for i in range(nx - 1) for j in range(ny) if not open_e[i][j]]
    closed += [(i, j, 0, 1) for i in range(nx) for j in range(ny - 1) if not open_n[i][j]]
    rng.shuffle(closed)
    for i, j, di, dj in closed[: round(p.loops * nx * ny)]:
        carve(i, j, di, dj)

    def is_open(i: int, j: int, di: int, dj: int) -> bool:
        ii, jj = i + di, j + dj
        if not (0 <= ii < nx and 0 <= jj < ny):
            return False
        return open_e[min(i, ii)][j] if di else open_n[i][min(j, jj)]

    wt = p.wall_thickness
    col_w = [round(rng.uniform(*p.width), 2) for _ in range(nx)]
    row_w = [round(rng.uniform(*p.width), 2) for _ in range(ny)]
    # the longest straight run (by cells) that starts against a wall
    best = (0, 0, 0, 0)  # (length, i, j, k)
    for i in range(nx):
        for j in range(ny):
            for k, (di, dj) in enumerate(steps):
                if is_open(i, j, -di, -dj):
                    continue
                n, ci, cj = 1, i, j
                while is_open(ci, cj, di, dj):
                    ci, cj, n = ci + di, cj + dj, n + 1
                if n > best[0]:
                    best = (n, i, j, k)
    _, si, sj, sk = best
    if p.plaza >= 2:
        m = min(p.plaza, nx, ny)
        i0, j0 = min(max(si - m // 2, 0), nx - m), min(max(sj - m // 2, 0), ny - m)
        for i in range(i0, i0 + m):
            for j in range(j0, j0 + m):
                if i + 1 < i0 + m:
                    open_e[i][j] = True
                if j + 1 < j0 + m:
                    open_n[i][j] = True
    wide = 2 * (SPAWN_CLEARANCE_M + 0.05) + 0.01
    col_w[si] = max(col_w[si], wide)
    row_w[sj] = max(row_w[sj], wide)
    xs = [0.0]
    for cw in col_w:
        xs.append(round(xs[-1] + cw + wt, 3))
    ys = [0.0]
    for rw in row_w:
        ys.append(round(ys[-1] + rw + wt, 3))
    b = Builder()
    mats = [look.wall() for _ in range(3)]

    def wall_run(segments: list[tuple[float, float]], fixed: float, horizontal: bool, t: float) -> None:
        # segments of grid lines, merged into runs of at most max_wall_cells
        run: list[tuple[float, float]] = []
        for seg in [*segments, None]:
            if seg is not None and run and abs(run[-1][1] - seg[0]) < 1e-9 and len(run) < p.max_wall_cells:
                run.append(seg)
                continue
            if run:
                a, c = run[0][0] - t / 2, run[-1][1] + t / 2
                mat = mats[0] if look.rng.chance(0.6) else look.rng.choice(mats[1:])
                if horizontal:
                    b.wall((a, fixed), (c, fixed), top, mat, t)
                else:
                    b.wall((fixed, a), (fixed, c), top, mat, t)
            run = [seg] if seg is not None else []

    for j in range(ny + 1):  # horizontal grid lines y = ys[j]
        segs = [(xs[i], xs[i + 1]) for i in range(nx) if j in (0, ny) or not open_n[i][j - 1]]
        t = WALL_T if j in (0, ny) else wt
        wall_run(segs, ys[j] - (t - wt) / 2 * (1 if j == 0 else -1) if j in (0, ny) else ys[j], True, t)
    for i in range(nx + 1):  # vertical grid lines x = xs[i]
        segs = [(ys[j], ys[j + 1]) for j in range(ny) if i in (0, nx) or not open_e[i - 1][j]]
        t = WALL_T if i in (0, nx) else wt
        wall_run(segs, xs[i] - (t - wt) / 2 * (1 if i == 0 else -1) if i in (0, nx) else xs[i], False, t)
    cx, cy = (xs[si] + xs[si + 1]) / 2, (ys[sj] + ys[sj + 1]) / 2
    yaw0 = (0.0, math.pi / 2, math.pi, -math.pi / 2)[sk]
    spread = math.radians(p.spawn_yaw_spread_deg)
    spawn = Region(
        (r3(cx - 0.05), r3(cx + 0.05)), (r3(cy - 0.05), r3(cy + 0.05)), (yaw0 - spread, yaw0 + spread)
    )
    hall = f", a {p.plaza} x {p.plaza}-cell hall at the spawn" if p.plaza >= 2 else ""
    return finish(
        b,
        look,
        p,
        generator="maze",
        seed=seed,
        description=f"maze {nx} x {ny} cells ({xs[-1]} x {ys[-1]} m), pathways {min(col_w + row_w)}-"
        f"{max(col_w + row_w)} m, longest straight run {best[0]} cells{hall}",
        spawn=spawn,
        ceiling_z=top,
    )
