"""A uniform 2D (x, y) grid over primitive bounding boxes, in CSR form.

The ray caster walks this grid along a ray's horizontal projection, so it tests only the few
primitives whose footprint the ray crosses. Indoor scenes are essentially 2.5D (everything sits
between the floor and the ceiling), which is why a 2D grid is enough.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from sim.scene import C_AABB_MAX, C_AABB_MIN

REGISTER_PAD_M = 1e-6
"""Footprints are grown by this much when binned, so a hit exactly on a cell border (or one that
round-off puts in the neighbouring cell) is still found by the traversal."""

MAX_CELLS = 1 << 20
"""Upper bound on nx * ny; the cell size grows to respect it (huge outdoor worlds)."""

MAX_ITEMS = 1 << 21
"""Upper bound on the listed (cell, primitive) pairs; the cell size grows to respect it, so the grid's
memory does not depend on how large the primitives are. Each pair keeps 52 bytes (an int32 row and its
6-float AABB) and needs ~90 more while binning: 2**21 pairs bin in 0.9 s and ~290 MB on this 2-core
machine. The largest shipped world lists 392 pairs (125 primitives), 20,000 crates ~60,000; 2,000 boxes
of 400 m would list 3.2e8 over 1 m cells (tens of GB) and list 1.4e6 over the 16 m cells this picks."""


class GridCells(NamedTuple):
    """The binned footprints: cell (ix, iy) is ``iy * nx + ix`` and holds
    ``items[start[cell]:start[cell + 1]]`` (row indices into the primitive array)."""

    origin_x: float
    origin_y: float
    cell_size: float
    nx: int
    ny: int
    cell_start: npt.NDArray[np.int64]
    cell_items: npt.NDArray[np.int32]
    item_box: npt.NDArray[np.float64]
    """(len(cell_items), 6): the listed primitive's AABB (min xyz, max xyz), stored next to the
    list so the ray pre-test reads memory in order."""


def _spans(
    lo: npt.NDArray[np.float64], hi: npt.NDArray[np.float64], x0: float, y0: float, cs: float, nx: int, ny: int
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """First column, first row, width and height (in cells) of every footprint."""
    ix0 = np.clip(np.floor((lo[:, 0] - x0) / cs).astype(np.int64), 0, nx - 1)
    ix1 = np.clip(np.floor((hi[:, 0] - x0) / cs).astype(np.int64), 0, nx - 1)
    iy0 = np.clip(np.floor((lo[:, 1] - y0) / cs).astype(np.int64), 0, ny - 1)
    iy1 = np.clip(np.floor((hi[:, 1] - y0) / cs).astype(np.int64), 0, ny - 1)
    return ix0, iy0, ix1 - ix0 + 1, iy1 - iy0 + 1


def build_cells(prims: npt.NDArray[np.float64], cell_size_m: float = 1.0) -> GridCells:
    """Bin every primitive's x-y bounding box into a grid that just covers them all.

    The cell size starts at ``cell_size_m`` and doubles until the grid respects :data:`MAX_CELLS` and
    :data:`MAX_ITEMS`, so the grid's memory is bounded whatever the primitives' sizes.
    """
    if not cell_size_m > 0.0 or not math.isfinite(cell_size_m):
        raise ValueError(f"cell_size_m must be a positive finite number, got {cell_size_m}")
    n = prims.shape[0]
    if n == 0:
        return GridCells(
            0.0, 0.0, float(cell_size_m), 1, 1, np.zeros(2, np.int64), np.zeros(0, np.int32), np.zeros((0, 6))
        )
    lo = prims[:, C_AABB_MIN : C_AABB_MIN + 2] - REGISTER_PAD_M
    hi = prims[:, C_AABB_MAX : C_AABB_MAX + 2] + REGISTER_PAD_M
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("primitive bounds must be finite")
    x0, y0 = float(lo[:, 0].min()), float(lo[:, 1].min())
    x1, y1 = float(hi[:, 0].max()), float(hi[:, 1].max())
    cs = float(cell_size_m)
    while True:
        nx = max(1, math.ceil((x1 - x0) / cs))
        ny = max(1, math.ceil((y1 - y0) / cs))
        if nx * ny <= MAX_CELLS:
            ix0, iy0, w, h = _spans(lo, hi, x0, y0, cs, nx, ny)
            per_prim = w * h
            if int(per_prim.sum()) <= MAX_ITEMS or nx * ny == 1:
                break
        cs *= 2.0
    # Every (primitive, covered cell) pair, primitives in ascending order; a stable sort by cell then lists
    # each cell's primitives in row order.
    rows = np.repeat(np.arange(n, dtype=np.int64), per_prim)
    first = np.cumsum(per_prim) - per_prim
    local = np.arange(rows.size, dtype=np.int64) - first[rows]
    cell = (iy0[rows] + local // w[rows]) * nx + ix0[rows] + local % w[rows]
    order = np.argsort(cell, kind="stable")
    items = rows[order].astype(np.int32)
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(np.bincount(cell, minlength=nx * ny), out=start[1:])
    box = np.ascontiguousarray(
        np.concatenate([prims[items, C_AABB_MIN : C_AABB_MIN + 3], prims[items, C_AABB_MAX : C_AABB_MAX + 3]], axis=1)
    )
    return GridCells(x0, y0, cs, nx, ny, start, items, box)
