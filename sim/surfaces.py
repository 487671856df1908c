"""What each camera pixel sees, as a small label map: floor, ceiling, wall, obstacle or person.

The depth network's error is not spread evenly over a view: a wall that fills the frame (the drone
close to it) shows no floor line and no edge, and a plain or randomly scaled texture gives no cue to
its distance. Labelling the pixels lets the depth evaluation say where its error lies
(``delta1_by_surface`` in :mod:`models.depth.metrics`). Pure: the labels come from the ray caster's
hit ids (:func:`sim.raycast.render_rgbd`'s ``hits``) and the world's primitive kinds.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sim.raycast import SRC_DYNAMIC, SRC_PLANE, SRC_STATIC
from sim.scene import World

SURFACES = ("none", "floor", "ceiling", "wall", "obstacle", "person")
"""Label names by value: ``none`` is a ray that hit nothing (no valid depth either)."""
NONE, FLOOR, CEILING, WALL, OBSTACLE, PERSON = range(len(SURFACES))

U8 = npt.NDArray[np.uint8]


def static_surfaces(world: World) -> U8:
    """Label of each static primitive row (boxes, then cylinders, then spheres, as
    :func:`sim.scene.compile_primitives` lays them out): ``WALL`` for the enclosure's walls, else
    ``OBSTACLE``."""
    return np.asarray([WALL if p.kind == "wall" else OBSTACLE for p in world.static_primitives], dtype=np.uint8)


def surface_labels(source: npt.ArrayLike, row: npt.ArrayLike, static: npt.ArrayLike) -> U8:
    """Per-pixel labels from the hit ids: ``source`` (``SRC_*``) and ``row`` (plane 0 = floor, 1 = ceiling;
    a static primitive's row into ``static``, the :func:`static_surfaces` table), both (H, W).

    Raises:
        ValueError: shapes that differ, or a static row outside the table.
    """
    src = np.asarray(source)
    idx = np.asarray(row)
    table = np.asarray(static, dtype=np.uint8)
    if src.shape != idx.shape:
        raise ValueError(f"source {src.shape} and row {idx.shape} differ in shape")
    out = np.zeros(src.shape, dtype=np.uint8)
    plane = src == SRC_PLANE
    out[plane & (idx == 0)] = FLOOR
    out[plane & (idx == 1)] = CEILING
    static_hit = src == SRC_STATIC
    rows = idx[static_hit]
    if rows.size and (rows.min() < 0 or rows.max() >= len(table)):
        raise ValueError(f"static rows {int(rows.min())}..{int(rows.max())} outside a table of {len(table)}")
    out[static_hit] = table[rows]
    out[src == SRC_DYNAMIC] = PERSON
    return out
