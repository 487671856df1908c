"""The ray caster: depth and RGB-D images, and the distance to the nearest obstacle.

Inputs are the compiled arrays of :mod:`sim.scene` (primitive rows, the floor/ceiling plane rows
and the light row); frames are those of :mod:`flight.camera` (world ENU, z up; camera rays in the
camera's FLU frame with a forward component of exactly 1). This module checks its arguments and calls
the compiled kernels of :mod:`sim.raycast_kernel` (whose docstring says why they are built as they are);
:mod:`sim.raycast_bench` times them.

* The returned ``t`` is the parameter along the *unnormalised* world ray ``R @ ray``, i.e. the planar
  z-depth a Kinect-style sensor reports. The grid path and :func:`render_depth_bruteforce` find the same
  nearest hit, bit for bit.
* A camera that starts inside a primitive sees that primitive's inside (the exit hit), as a ray
  tracer would; collisions are the simulator's business, via :func:`nearest_obstacle_distance`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from sim.grid import build_cells
from sim.raycast_kernel import (
    AABB_PAD_M,
    FOG_LENGTH_M,
    FOG_START_M,
    N_SECTORS,
    SKY_RGB,
    SRC_DYNAMIC,
    SRC_NONE,
    SRC_PLANE,
    SRC_STATIC,
    SRGB_LUT,
    FloatArray,
    nearest_kernel,
    render_kernel,
    surface_point,
)
from sim.scene import N_COLS

__all__ = [
    "AABB_PAD_M",
    "FOG_LENGTH_M",
    "FOG_START_M",
    "N_SECTORS",
    "SKY_RGB",
    "SRC_DYNAMIC",
    "SRC_NONE",
    "SRC_PLANE",
    "SRC_STATIC",
    "RayHit",
    "SceneGrid",
    "build_grid",
    "cast_ray",
    "hit_buffers",
    "nearest_obstacle_distance",
    "render_depth",
    "render_depth_bruteforce",
    "render_depth_hits",
    "render_rgbd",
    "surface_point",
]


@dataclass(frozen=True, eq=False)
class SceneGrid:
    """Static primitives plus their uniform (x, y) grid in CSR form; build once per world.

    Cell ``(ix, iy)`` (index ``iy * nx + ix``) covers ``origin + [ix, ix+1) x [iy, iy+1) * cell_size``
    and lists the rows ``cell_items[cell_start[c]:cell_start[c + 1]]`` of ``prims``.
    """

    prims: FloatArray
    cell_start: npt.NDArray[np.int64]
    cell_items: npt.NDArray[np.int32]
    item_box: FloatArray
    """(len(cell_items), 6) AABB of each listed primitive (see :class:`sim.grid.GridCells`)."""
    origin: tuple[float, float]
    cell_size: float
    nx: int
    ny: int


class RayHit(NamedTuple):
    """The nearest hit of one ray (see :func:`cast_ray`)."""

    t: float
    """Ray parameter of the hit (np.inf on a miss); planar depth for an x=1 camera ray."""
    source: int
    """SRC_NONE, SRC_PLANE (index into planes), SRC_STATIC (grid.prims row) or SRC_DYNAMIC."""
    row: int
    """Row in the planes, grid.prims or dynamic_prims array (per ``source``); -1 on a miss."""
    face: int
    """Box: 2 * axis + (1 for the + side); cylinder: 0 side, 1 top, 2 bottom; else 0."""
    normal: tuple[float, float, float]
    """Outward unit normal of the surface hit (world frame); zeros on a miss."""


def _prims(a: np.ndarray, name: str) -> FloatArray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, N_COLS), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != N_COLS:
        raise ValueError(f"{name} must have shape (N, {N_COLS}), got {arr.shape}")
    return arr


def _planes(a: np.ndarray) -> FloatArray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 7), dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 7:
        raise ValueError(f"planes must have shape (K, 7), got {arr.shape}")
    return arr


def _pose(origin: np.ndarray, rotation: np.ndarray, rays: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
    o = np.ascontiguousarray(origin, dtype=np.float64).reshape(3)
    r = np.ascontiguousarray(rotation, dtype=np.float64)
    if r.shape != (3, 3):
        raise ValueError(f"rotation must be (3, 3), got {r.shape}")
    d = np.ascontiguousarray(rays, dtype=np.float64)
    if d.ndim != 3 or d.shape[2] != 3:
        raise ValueError(f"rays must be (H, W, 3), got {d.shape}")
    return o, r, d


_NO_LIGHT = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0], dtype=np.float64)
_NO_RGB = np.zeros((1, 1, 3), dtype=np.uint8)
_NO_IDS = np.zeros((1, 1, 3), dtype=np.int64)
_NO_GEO = np.zeros((1, 1, 4), dtype=np.float64)
_IDENTITY = np.eye(3, dtype=np.float64)


def build_grid(static_prims: np.ndarray, cell_size_m: float = 1.0) -> SceneGrid:
    """Bin the static primitives into a 2D grid so each ray tests only what it passes over.

    1 m cells suit indoor worlds (walls span many cells; crates and poles one or a few).
    """
    prims = _prims(static_prims, "static_prims")
    cells = build_cells(prims, cell_size_m)
    return SceneGrid(
        prims=prims,
        cell_start=cells.cell_start,
        cell_items=cells.cell_items,
        item_box=cells.item_box,
        origin=(cells.origin_x, cells.origin_y),
        cell_size=cells.cell_size,
        nx=cells.nx,
        ny=cells.ny,
    )


def _render(
    grid: SceneGrid,
    use_grid: bool,
    dynamic_prims: np.ndarray,
    planes: np.ndarray,
    light: np.ndarray | None,
    origin: np.ndarray,
    rotation: np.ndarray,
    rays: np.ndarray,
    max_range_m: float,
    hits: tuple[npt.NDArray[np.int64], FloatArray] | None = None,
) -> tuple[npt.NDArray[np.uint8] | None, npt.NDArray[np.float32]]:
    dyn = _prims(dynamic_prims, "dynamic_prims")
    pl = _planes(planes)
    o, r, d = _pose(origin, rotation, rays)
    h, w = d.shape[0], d.shape[1]
    depth = np.empty((h, w), dtype=np.float32)
    want_rgb = light is not None
    if light is not None:
        lt = np.ascontiguousarray(light, dtype=np.float64).reshape(7)
        rgb = np.empty((h, w, 3), dtype=np.uint8)
    else:
        lt = _NO_LIGHT
        rgb = _NO_RGB
    ids, geo = hits if hits is not None else (_NO_IDS, _NO_GEO)
    render_kernel(
        grid.prims, grid.cell_start, grid.cell_items, grid.item_box, float(grid.origin[0]), float(grid.origin[1]),
        float(grid.cell_size), int(grid.nx), int(grid.ny), use_grid, dyn, pl, lt, o, r, d,
        float(max_range_m), want_rgb, hits is not None, depth, rgb, SRGB_LUT, ids, geo,
    )  # fmt: skip
    return (rgb if want_rgb else None), depth


def render_depth(
    grid: SceneGrid,
    dynamic_prims: np.ndarray,
    planes: np.ndarray,
    origin: np.ndarray,
    rotation: np.ndarray,
    rays: np.ndarray,
    max_range_m: float,
) -> npt.NDArray[np.float32]:
    """(H, W) float32 planar depth (m) seen from ``origin`` with camera-to-world ``rotation``.

    ``rays`` are camera-frame directions with forward component 1 (see
    :meth:`flight.camera.CameraModel.ray_directions`), so the ray parameter is the z-depth.
    Pixels with nothing within ``max_range_m`` (as z-depth) are ``np.inf``. The floor and ceiling
    ``planes`` count as surfaces; the caller applies the sensor's minimum depth.
    """
    return _render(grid, True, dynamic_prims, planes, None, origin, rotation, rays, max_range_m)[1]


def render_depth_bruteforce(
    static_prims: np.ndarray,
    dynamic_prims: np.ndarray,
    planes: np.ndarray,
    origin: np.ndarray,
    rotation: np.ndarray,
    rays: np.ndarray,
    max_range_m: float,
) -> npt.NDArray[np.float32]:
    """:func:`render_depth` testing every static primitive per ray: the reference the grid must match."""
    prims = _prims(static_prims, "static_prims")
    flat = SceneGrid(prims, np.zeros(2, np.int64), np.zeros(0, np.int32), np.zeros((0, 6)), (0.0, 0.0), 1.0, 1, 1)
    return _render(flat, False, dynamic_prims, planes, None, origin, rotation, rays, max_range_m)[1]


def render_rgbd(
    grid: SceneGrid,
    dynamic_prims: np.ndarray,
    planes: np.ndarray,
    light: np.ndarray,
    origin: np.ndarray,
    rotation: np.ndarray,
    rays: np.ndarray,
    max_range_m: float,
    hits: tuple[npt.NDArray[np.int64], FloatArray] | None = None,
) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.float32]]:
    """(H, W, 3) uint8 sRGB image and the (H, W) float32 depth of :func:`render_depth`.

    Shading is Lambert (ambient + (1 - ambient) max(0, n.l)) x light colour x textured base
    colour, with a gentle fade to the sky colour beyond :data:`FOG_START_M`; ``light`` is
    :func:`sim.scene.light_array`. Colour shows surfaces beyond ``max_range_m`` (a camera sees
    them) while their depth is ``np.inf``; rays that hit nothing are the dark :data:`SKY_RGB`.

    ``hits`` (:func:`hit_buffers`) is filled with what each pixel's ray hit, as :class:`RayHit`:
    ``[..., 0]`` source, ``[..., 1]`` row, ``[..., 2]`` face; ``[..., 0]`` t and ``[..., 1:]`` the
    normal (the labels of :mod:`sim.surfaces`). Image and depth are the same with or without it.
    """
    rgb, depth = _render(grid, True, dynamic_prims, planes, light, origin, rotation, rays, max_range_m, hits)
    assert rgb is not None
    return rgb, depth


def render_depth_hits(
    grid: SceneGrid,
    dynamic_prims: np.ndarray,
    planes: np.ndarray,
    origin: np.ndarray,
    rotation: np.ndarray,
    rays: np.ndarray,
    max_range_m: float,
    hits: tuple[npt.NDArray[np.int64], FloatArray],
) -> npt.NDArray[np.float32]:
    """The geometry pass of a frame shaded elsewhere (:mod:`sim.appearance`): :func:`render_rgbd`'s depth,
    with ``hits`` filled as there (surfaces beyond ``max_range_m`` included) and no colour computed."""
    return _render(grid, True, dynamic_prims, planes, None, origin, rotation, rays, max_range_m, hits)[1]


def hit_buffers(height: int, width: int) -> tuple[npt.NDArray[np.int64], FloatArray]:
    """Zeroed (H, W, 3) int64 ids and (H, W, 4) float64 geometry for :func:`render_rgbd`'s ``hits``
    (a pixel that hits nothing keeps source ``SRC_NONE``)."""
    return np.zeros((height, width, 3), dtype=np.int64), np.zeros((height, width, 4), dtype=np.float64)


def cast_ray(
    grid: SceneGrid,
    dynamic_prims: np.ndarray,
    planes: np.ndarray,
    origin: np.ndarray,
    direction: np.ndarray,
    max_range_m: float = math.inf,
) -> RayHit:
    """The nearest hit of a single world-frame ray (line of sight, range finders, tests).

    ``t`` is in units of ``direction`` (pass a unit vector for metres); beyond ``max_range_m`` is
    a miss.
    """
    ray = np.ascontiguousarray(direction, dtype=np.float64).reshape(1, 1, 3)
    ids = np.zeros((1, 1, 3), dtype=np.int64)
    geo = np.zeros((1, 1, 4), dtype=np.float64)
    _render(grid, True, dynamic_prims, planes, None, origin, _IDENTITY, ray, max_range_m, (ids, geo))
    t = float(geo[0, 0, 0])
    if not t <= max_range_m:
        return RayHit(math.inf, SRC_NONE, -1, -1, (0.0, 0.0, 0.0))
    g = geo[0, 0]
    return RayHit(t, int(ids[0, 0, 0]), int(ids[0, 0, 1]), int(ids[0, 0, 2]), (float(g[1]), float(g[2]), float(g[3])))


def nearest_obstacle_distance(grid: SceneGrid, dynamic_prims: np.ndarray, point: np.ndarray) -> float:
    """Euclidean distance (m) from ``point`` to the nearest box/cylinder/sphere surface.

    0.0 inside a primitive; ``np.inf`` when there are none. The floor and the ceiling are not
    obstacles (the reward's ``d`` ignores them). Brute force with an AABB lower-bound skip: about
    a microsecond for ~100 primitives, so no grid search is needed.
    """
    dyn = _prims(dynamic_prims, "dynamic_prims")
    p = np.asarray(point, dtype=np.float64).reshape(3)
    return float(nearest_kernel(grid.prims, dyn, float(p[0]), float(p[1]), float(p[2])))
