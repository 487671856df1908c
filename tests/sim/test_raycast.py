"""Ray caster: analytic intersections, rendered depth against independent numpy references,
grid == brute force, distances, RGB and textures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flight.camera import CameraModel
from sim.raycast import (
    SRC_DYNAMIC,
    SRC_NONE,
    SRC_PLANE,
    SRC_STATIC,
    RayHit,
    SceneGrid,
    build_grid,
    cast_ray,
    nearest_obstacle_distance,
    render_depth,
    render_depth_bruteforce,
    render_rgbd,
)
from sim.scene import (
    N_COLS,
    Box,
    Cylinder,
    Material,
    Sphere,
    Texture,
    World,
    compile_primitives,
    light_array,
    planes_array,
)
from sim.textures import texture_factor

NO_PRIMS = np.zeros((0, N_COLS))
NO_PLANES = np.zeros((0, 7))
ROOM = World("room", floor_z=0.0, ceiling_z=3.0)
PLANES = planes_array(ROOM)
LIGHT = light_array(ROOM)
CAM84 = CameraModel().resized(84, 84)
RAYS84 = CAM84.ray_directions()


def grid_of(*prims: Box | Cylinder | Sphere, cell: float = 1.0) -> SceneGrid:
    boxes = [p for p in prims if isinstance(p, Box)]
    cyls = [p for p in prims if isinstance(p, Cylinder)]
    sphs = [p for p in prims if isinstance(p, Sphere)]
    return build_grid(compile_primitives(boxes, cyls, sphs), cell)


def hit(
    grid: SceneGrid,
    origin: tuple[float, float, float],
    direction: tuple[float, float, float],
    planes: np.ndarray = NO_PLANES,
    dyn: np.ndarray = NO_PRIMS,
    max_range: float = math.inf,
) -> RayHit:
    """cast_ray, cross-checked against the one-pixel grid and brute-force renders."""
    o = np.asarray(origin, dtype=np.float64)
    d = np.asarray(direction, dtype=np.float64)
    h = cast_ray(grid, dyn, planes, o, d, max_range)
    ray = d.reshape(1, 1, 3)
    g = render_depth(grid, dyn, planes, o, np.eye(3), ray, max_range)[0, 0]
    b = render_depth_bruteforce(grid.prims, dyn, planes, o, np.eye(3), ray, max_range)[0, 0]
    assert g == b
    assert g == np.float32(h.t)
    return h


# ---- ray vs primitive, analytic -------------------------------------------------------------


def test_box_axis_aligned() -> None:
    g = grid_of(Box((5.0, 0.0, 1.0), (2.0, 2.0, 2.0)))
    h = hit(g, (0, 0, 1), (1, 0, 0))
    assert h.source == SRC_STATIC and h.row == 0 and h.face == 0
    assert h.t == pytest.approx(4.0, abs=1e-12)
    assert h.normal == pytest.approx((-1.0, 0.0, 0.0))
    # t is the parameter of the unnormalised direction (the planar depth for x = 1 camera rays)
    assert hit(g, (0, 0, 1), (2, 0, 0)).t == pytest.approx(2.0, abs=1e-12)
    # top face from above, slanted
    h = hit(g, (5.0, 0.5, 4.0), (0.1, 0.0, -1.0))
    assert h.t == pytest.approx(2.0, abs=1e-12) and h.normal == pytest.approx((0.0, 0.0, 1.0))
    assert h.face == 5
    # misses: beside, behind, parallel outside a slab
    assert hit(g, (0, 0, 1), (1, 1, 0)).t == math.inf
    assert hit(g, (0, 0, 1), (-1, 0, 0)).source == SRC_NONE
    assert hit(g, (0, 0, 1), (0, 1, 0)).t == math.inf
    assert hit(g, (0, 0, 2.5), (1, 0, 0)).t == math.inf
    # beyond the range is a miss
    assert hit(g, (0, 0, 1), (1, 0, 0), max_range=3.9).t == math.inf


def test_box_rotated() -> None:
    g = grid_of(Box((5.0, 0.0, 1.0), (2.0, 2.0, 2.0), yaw_deg=45.0))
    # Footprint |px + py| <= sqrt2, |px - py| <= sqrt2; at py = 0.3 the ray enters at px = 0.3 - sqrt2
    h = hit(g, (0, 0.3, 1), (1, 0, 0))
    assert h.t == pytest.approx(5.3 - math.sqrt(2.0), abs=1e-12)
    assert h.normal == pytest.approx((-math.sqrt(0.5), math.sqrt(0.5), 0.0))
    h = hit(g, (0, -0.3, 1), (1, 0, 0))
    assert h.t == pytest.approx(5.3 - math.sqrt(2.0), abs=1e-12)
    assert h.normal == pytest.approx((-math.sqrt(0.5), -math.sqrt(0.5), 0.0))
    # the AABB's corner region is empty for a rotated box: this ray crosses it parallel to a face
    assert hit(g, (2.7, 0.3, 1), (1, 1, 0)).t == math.inf
    assert hit(g, (2.7, -1.1, 1), (1, 1, 0)).t == pytest.approx((3.4 - math.sqrt(2.0)) / 2.0, abs=1e-12)
    # yaw 90: the long side turns to face the ray
    g = grid_of(Box((5.0, 0.0, 1.0), (4.0, 1.0, 2.0), yaw_deg=90.0))
    assert hit(g, (0, 1.5, 1), (1, 0, 0)).t == pytest.approx(4.5, abs=1e-12)


def test_box_from_inside_sees_the_exit() -> None:
    g = grid_of(Box((5.0, 0.0, 1.0), (2.0, 2.0, 2.0), yaw_deg=30.0))
    h = hit(g, (5, 0, 1), (0, 0, 1))
    assert h.t == pytest.approx(1.0, abs=1e-12) and h.normal == pytest.approx((0.0, 0.0, 1.0))
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    h = hit(g, (5, 0, 1), (c, s, 0))
    assert h.t == pytest.approx(1.0, abs=1e-12) and h.normal == pytest.approx((c, s, 0.0))


def test_cylinder_side_caps_and_misses() -> None:
    g = grid_of(Cylinder((4.0, 0.0), 0.5, 0.0, 2.0))
    h = hit(g, (0, 0, 1), (1, 0, 0))
    assert h.t == pytest.approx(3.5, abs=1e-12) and h.face == 0
    assert h.normal == pytest.approx((-1.0, 0.0, 0.0))
    h = hit(g, (0, 0.3, 1), (1, 0, 0))
    assert h.t == pytest.approx(3.6, abs=1e-12)
    assert h.normal == pytest.approx((-0.8, 0.6, 0.0))
    # top cap: vertical ray, and a slanted ray that passes above the rim
    h = hit(g, (4, 0.2, 5), (0, 0, -1))
    assert h.t == pytest.approx(3.0, abs=1e-12) and h.face == 1 and h.normal == pytest.approx((0, 0, 1))
    h = hit(g, (0, 0, 3), (1, 0, -0.25))
    assert h.t == pytest.approx(4.0, abs=1e-12) and h.normal == pytest.approx((0, 0, 1))
    # vertical rays outside the circle, and passing above
    assert hit(g, (5, 0, 5), (0, 0, -1)).t == math.inf
    assert hit(g, (0, 0, 2.5), (1, 0, 0)).t == math.inf
    assert hit(g, (0, 0.6, 1), (1, 0, 0)).t == math.inf
    # inside: the exit through the side
    assert hit(g, (4, 0, 1), (1, 0, 0)).t == pytest.approx(0.5, abs=1e-12)
    # bottom cap of a raised cylinder
    g = grid_of(Cylinder((4.0, 0.0), 0.5, 1.0, 2.0))
    h = hit(g, (4, 0, 0), (0, 0, 1))
    assert h.t == pytest.approx(1.0, abs=1e-12) and h.face == 2 and h.normal == pytest.approx((0, 0, -1))


def test_sphere() -> None:
    g = grid_of(Sphere((5.0, 0.0, 1.0), 1.0))
    assert hit(g, (0, 0, 1), (1, 0, 0)).t == pytest.approx(4.0, abs=1e-12)
    assert hit(g, (0, 0, 1), (2, 0, 0)).t == pytest.approx(2.0, abs=1e-12)
    h = hit(g, (0, 0.6, 1), (1, 0, 0))
    assert h.t == pytest.approx(4.2, abs=1e-12) and h.normal == pytest.approx((-0.8, 0.6, 0.0))
    assert hit(g, (5, 0, 1), (0, 0, 1)).t == pytest.approx(1.0, abs=1e-12)
    assert hit(g, (0, 1.1, 1), (1, 0, 0)).t == math.inf
    assert hit(g, (0, 0, 1), (-1, 0, 0)).t == math.inf


def test_planes_and_nearest_of_several() -> None:
    empty = build_grid(NO_PRIMS)
    h = hit(empty, (0, 0, 1), (1, 0, -0.5), planes=PLANES)
    assert h.source == SRC_PLANE and h.row == 0 and h.t == pytest.approx(2.0) and h.normal == (0, 0, 1)
    h = hit(empty, (0, 0, 1), (1, 0, 1), planes=PLANES)
    assert h.row == 1 and h.t == pytest.approx(2.0) and h.normal == (0, 0, -1)
    assert hit(empty, (0, 0, 1), (1, 0, 0), planes=PLANES).t == math.inf
    g = grid_of(Box((6.0, 0.0, 1.0), (1.0, 1.0, 2.0)), Box((4.0, 0.0, 1.0), (1.0, 1.0, 2.0)))
    h = hit(g, (0, 0, 1), (1, 0, 0), planes=PLANES)
    assert h.row == 1 and h.t == pytest.approx(3.5)
    # the floor in front of the box wins
    assert hit(g, (0, 0, 1), (1, 0, -0.5), planes=PLANES).source == SRC_PLANE
    # a person in front of the box wins
    dyn = compile_primitives((), [Cylinder((2.0, 0.0), 0.25, 0.0, 1.5)], [Sphere((2.0, 0.0, 1.6), 0.1)])
    h = hit(g, (0, 0, 1), (1, 0, 0), planes=PLANES, dyn=dyn)
    assert h.source == SRC_DYNAMIC and h.row == 0 and h.t == pytest.approx(1.75)
    h = hit(g, (0, 0, 1.6), (1, 0, 0), planes=PLANES, dyn=dyn)
    assert h.source == SRC_DYNAMIC and h.row == 1 and h.t == pytest.approx(1.9)


# ---- rendered images against independent numpy references ----------------------------------


def _world_rays(rot: np.ndarray, rays: np.ndarray) -> np.ndarray:
    return np.einsum("ij,hwj->hwi", rot, rays)


def _np_planes(o: np.ndarray, d: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        tf = np.where(d[..., 2] < 0, (0.0 - o[2]) / d[..., 2], np.inf)
        tc = np.where(d[..., 2] > 0, (3.0 - o[2]) / d[..., 2], np.inf)
    return np.minimum(tf, tc)


def _np_cylinder(o: np.ndarray, d: np.ndarray, cx: float, cy: float, r: float, z0: float, z1: float) -> np.ndarray:
    """Textbook side quadratic (kept only where z is within the caps) plus the two cap discs."""
    px, py = o[0] - cx, o[1] - cy
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = 2 * (px * d[..., 0] + py * d[..., 1])
    c = px * px + py * py - r * r
    disc = b * b - 4 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(disc)) / (2 * a)
        z = o[2] + t_side * d[..., 2]
        t_side = np.where((disc >= 0) & (t_side >= 0) & (z >= z0) & (z <= z1), t_side, np.inf)
        best = t_side
        for zc in (z0, z1):
            tc = (zc - o[2]) / d[..., 2]
            x = px + tc * d[..., 0]
            y = py + tc * d[..., 1]
            ok = (tc >= 0) & (x * x + y * y <= r * r)
            best = np.minimum(best, np.where(ok, tc, np.inf))
    return best


def test_depth_of_a_wall_and_a_cylinder_matches_numpy() -> None:
    wall = Box((5.0, 0.0, 1.5), (0.2, 40.0, 3.0))
    pole = Cylinder((3.0, 0.4), 0.3, 0.0, 2.0)
    g = grid_of(wall, pole)
    # level camera: the wall's planar depth is one constant wherever the wall is seen
    origin, rot = CAM84.pose_in_world((0.0, 0.0, 1.5), 0.0, 0.0, 0.0)
    depth = render_depth(grid_of(wall), NO_PRIMS, PLANES, origin, rot, RAYS84, 10.0)
    d = _world_rays(rot, RAYS84)
    wall_px = np.abs(d[..., 2]) * (4.9 - origin[0]) < 1.5
    assert wall_px.sum() > 1000
    assert np.all(depth[wall_px] == np.float32(4.9 - origin[0]))
    np.testing.assert_allclose(depth[~wall_px], _np_planes(origin, d)[~wall_px], rtol=1e-6)
    # tilted, yawed camera with a pole in front: pixel by pixel against the numpy reference
    for pose in [((0.0, 0.0, 1.5), 0.0, 0.0, 0.0), ((0.5, -0.3, 1.2), 0.08, -0.12, 0.15)]:
        origin, rot = CAM84.pose_in_world(*pose)
        d = _world_rays(rot, RAYS84)
        with np.errstate(divide="ignore"):
            t_wall = np.where(d[..., 0] > 0, (4.9 - origin[0]) / d[..., 0], np.inf)
        rest = np.minimum(t_wall, _np_planes(origin, d))
        t_pole = _np_cylinder(origin, d, 3.0, 0.4, 0.3, 0.0, 2.0)
        assert (t_pole < rest).sum() > 50  # the pole is in view
        ref = np.minimum(rest, t_pole)
        ref = np.where(ref <= 10.0, ref, np.inf)
        depth = render_depth(g, NO_PRIMS, PLANES, origin, rot, RAYS84, 10.0)
        assert depth.dtype == np.float32 and depth.shape == (84, 84)
        np.testing.assert_allclose(depth, ref.astype(np.float32), rtol=2e-6)


def _random_scene(rng: np.random.Generator, n: int) -> np.ndarray:
    boxes = [
        Box((0.0, 10.0, 1.5), (20.4, 0.2, 3.0)),
        Box((0.0, -10.0, 1.5), (20.4, 0.2, 3.0)),
        Box((10.0, 0.0, 1.5), (0.2, 20.4, 3.0)),
        Box((-10.0, 0.0, 1.5), (0.2, 20.4, 3.0)),
    ]
    cyls, sphs = [], []
    while len(boxes) + len(cyls) + len(sphs) < n:
        x, y = rng.uniform(-9.5, 9.5, 2)
        kind = rng.integers(3)
        if kind == 0:
            sx, sy, sz = rng.uniform(0.2, 2.5, 3)
            boxes.append(Box((x, y, rng.uniform(0.0, 2.0)), (sx, sy, sz), rng.uniform(-180, 180)))
        elif kind == 1:
            z0 = rng.uniform(0.0, 1.5)
            cyls.append(Cylinder((x, y), rng.uniform(0.05, 0.6), z0, z0 + rng.uniform(0.2, 2.0)))
        else:
            sphs.append(Sphere((x, y, rng.uniform(0.2, 2.8)), rng.uniform(0.1, 0.7)))
    return compile_primitives(boxes, cyls, sphs)


def test_grid_equals_bruteforce_exactly() -> None:
    rng = np.random.default_rng(7)
    static = _random_scene(rng, 80)
    dyn = compile_primitives(
        (), [Cylinder((x, y), 0.22, 0.0, 1.55) for x, y in rng.uniform(-8, 8, (4, 2))],
        [Sphere((x, y, 1.64), 0.11) for x, y in rng.uniform(-8, 8, (4, 2))],
    )  # fmt: skip
    poses = [
        ((*rng.uniform(-8, 8, 2), rng.uniform(0.3, 2.7)), *rng.normal(0, 0.2, 2), rng.uniform(-4, 4)) for _ in range(5)
    ]
    poses += [((-14.0, 3.0, 1.5), 0.0, 0.0, -0.2), ((0.0, 0.0, 1.5), 0.0, math.radians(-80), 1.0)]
    rays = CAM84.ray_directions()
    seen = 0
    for cell in (1.0, 0.6, 2.5):
        grid = build_grid(static, cell)
        for k, pose in enumerate(poses):
            origin, rot = CAM84.pose_in_world(*pose)
            dd = dyn if k % 2 else NO_PRIMS
            for max_range in (4.0, 10.0):
                a = render_depth(grid, dd, PLANES, origin, rot, rays, max_range)
                b = render_depth_bruteforce(static, dd, PLANES, origin, rot, rays, max_range)
                assert np.array_equal(a, b), (cell, pose, max_range)
            seen += len(np.unique(a))
    assert seen > 3 * 7 * 1000  # real scenes, not blank walls
    # rays with no horizontal component, and near-vertical ones, from inside the room
    grid = build_grid(static)
    odd = np.array([[[0, 0, -1], [0, 0, 1], [1e-12, 0, -1], [0, -1e-9, 1], [1, 0, 0], [0.0, 1.0, 0.0]]], float)
    for origin in rng.uniform(-8, 8, (20, 3)) * (1, 1, 0.2) + (0, 0, 1.5):
        a = render_depth(grid, dyn, PLANES, origin, np.eye(3), odd, 10.0)
        b = render_depth_bruteforce(static, dyn, PLANES, origin, np.eye(3), odd, 10.0)
        assert np.array_equal(a, b)


def test_empty_arrays_and_vertical_rays() -> None:
    empty = build_grid(NO_PRIMS)
    down = np.array([[[0.0, 0.0, -1.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]])
    d = render_depth(empty, NO_PRIMS, PLANES, np.array([1.0, 2.0, 1.25]), np.eye(3), down, 10.0)
    assert d.tolist() == [[1.25, 1.75, math.inf]]
    assert np.all(np.isinf(render_depth(empty, NO_PRIMS, NO_PLANES, np.zeros(3), np.eye(3), down, 10.0)))
    # a vertical ray onto a pole top and a sphere, found through the grid's single cell
    g = grid_of(Cylinder((1.0, 2.0), 0.3, 0.0, 1.0), Sphere((4.0, 4.0, 1.0), 0.5))
    d = render_depth(g, NO_PRIMS, PLANES, np.array([1.1, 2.0, 2.5]), np.eye(3), down, 10.0)
    assert d[0, 0] == pytest.approx(1.5) and d[0, 1] == pytest.approx(0.5)
    d = render_depth(g, NO_PRIMS, PLANES, np.array([4.0, 4.0, 2.5]), np.eye(3), down, 10.0)
    assert d[0, 0] == pytest.approx(1.0)


def test_grid_lists_every_footprint() -> None:
    rng = np.random.default_rng(3)
    static = _random_scene(rng, 40)
    grid = build_grid(static, 1.3)
    assert grid.cell_start.shape == (grid.nx * grid.ny + 1,) and grid.cell_start[-1] == grid.cell_items.size
    for k in range(static.shape[0]):
        x0, y0 = static[k, 14:16]
        x1, y1 = static[k, 17:19]
        for x in np.linspace(x0, x1, 5):
            for y in np.linspace(y0, y1, 5):
                ix = min(int((x - grid.origin[0]) // grid.cell_size), grid.nx - 1)
                iy = min(int((y - grid.origin[1]) // grid.cell_size), grid.ny - 1)
                cell = iy * grid.nx + ix
                assert k in grid.cell_items[grid.cell_start[cell] : grid.cell_start[cell + 1]]


# ---- nearest obstacle distance --------------------------------------------------------------


def test_nearest_obstacle_distance() -> None:
    box = grid_of(Box((0.0, 0.0, 1.0), (2.0, 2.0, 2.0)))
    assert nearest_obstacle_distance(box, NO_PRIMS, np.array([3.0, 0.0, 1.0])) == pytest.approx(2.0)
    assert nearest_obstacle_distance(box, NO_PRIMS, np.array([2.0, 2.0, 3.0])) == pytest.approx(math.sqrt(3.0))
    assert nearest_obstacle_distance(box, NO_PRIMS, np.array([0.5, 0.0, 1.0])) == 0.0
    rot = grid_of(Box((0.0, 0.0, 1.0), (2.0, 2.0, 2.0), yaw_deg=45.0))
    assert nearest_obstacle_distance(rot, NO_PRIMS, np.array([3.0, 0.0, 1.0])) == pytest.approx(3.0 - math.sqrt(2))
    cyl = grid_of(Cylinder((0.0, 0.0), 1.0, 0.0, 2.0))
    assert nearest_obstacle_distance(cyl, NO_PRIMS, np.array([3.0, 0.0, 1.0])) == pytest.approx(2.0)
    assert nearest_obstacle_distance(cyl, NO_PRIMS, np.array([2.0, 0.0, 3.0])) == pytest.approx(math.sqrt(2))
    assert nearest_obstacle_distance(cyl, NO_PRIMS, np.array([0.5, 0.0, 3.0])) == pytest.approx(1.0)
    assert nearest_obstacle_distance(cyl, NO_PRIMS, np.array([0.2, 0.3, 1.9])) == 0.0
    sph = grid_of(Sphere((0.0, 0.0, 1.0), 1.0))
    assert nearest_obstacle_distance(sph, NO_PRIMS, np.array([0.0, 3.0, 1.0])) == pytest.approx(2.0)
    assert nearest_obstacle_distance(sph, NO_PRIMS, np.array([0.1, 0.0, 1.2])) == 0.0
    # floor and ceiling are not obstacles; nothing at all is inf
    empty = build_grid(NO_PRIMS)
    assert nearest_obstacle_distance(empty, NO_PRIMS, np.array([0.0, 0.0, 0.01])) == math.inf
    # people count, and the nearest of static and dynamic wins
    dyn = compile_primitives((), (), [Sphere((2.0, 0.0, 1.0), 0.5)])
    assert nearest_obstacle_distance(box, dyn, np.array([3.0, 0.0, 1.0])) == pytest.approx(0.5)
    assert nearest_obstacle_distance(empty, dyn, np.array([3.0, 0.0, 1.0])) == pytest.approx(0.5)
    # against brute-force numpy on a random scene (the AABB skip must not change the answer)
    rng = np.random.default_rng(5)
    static = _random_scene(rng, 30)
    grid = build_grid(static)
    for p in rng.uniform(-10, 10, (50, 3)) * (1, 1, 0.15) + (0, 0, 1.5):
        each = [nearest_obstacle_distance(build_grid(static[k : k + 1]), NO_PRIMS, p) for k in range(30)]
        assert nearest_obstacle_distance(grid, NO_PRIMS, p) == min(each)


# ---- RGB and textures -----------------------------------------------------------------------


def _facing_wall(texture: Texture) -> tuple[np.ndarray, np.ndarray]:
    wall = Box((3.0, 0.0, 1.5), (0.2, 100.0, 100.0), material=Material((0.6, 0.5, 0.4), texture, 0.4))
    origin, rot = CAM84.pose_in_world((0.0, 0.0, 1.5), 0.0, 0.0, 0.0)
    return render_rgbd(grid_of(wall), NO_PRIMS, NO_PLANES, LIGHT, origin, rot, RAYS84, 10.0)


def test_rgb_shape_plain_uniform_textured_not() -> None:
    rgb, depth = _facing_wall(Texture.PLAIN)
    assert rgb.shape == (84, 84, 3) and rgb.dtype == np.uint8 and depth.dtype == np.float32
    assert np.all(rgb == rgb[0, 0]) and rgb[0, 0].max() > 40
    assert np.all(depth == depth[0, 0])
    for tex in (Texture.BRICK, Texture.CHECKER, Texture.NOISE, Texture.HEX):
        rgb_t, _ = _facing_wall(tex)
        assert len(np.unique(rgb_t.reshape(-1, 3), axis=0)) > 1, tex
        assert rgb_t.astype(float).std() > 3.0, tex
    # a room scene: depth identical to render_depth, misses are the dark sky
    rng = np.random.default_rng(2)
    static = _random_scene(rng, 40)
    grid = build_grid(static)
    origin, rot = CAM84.pose_in_world((0.0, 0.0, 1.5), 0.0, 0.1, 0.4)
    rgb, depth = render_rgbd(grid, NO_PRIMS, PLANES, LIGHT, origin, rot, RAYS84, 10.0)
    assert np.array_equal(depth, render_depth(grid, NO_PRIMS, PLANES, origin, rot, RAYS84, 10.0))
    sky, _ = render_rgbd(build_grid(NO_PRIMS), NO_PRIMS, NO_PLANES, LIGHT, origin, rot, RAYS84, 10.0)
    assert np.all(sky == sky[0, 0]) and sky[0, 0].max() < 70
    # a lit face is brighter than an unlit one (Lambert)
    up = Box((0.0, 0.0, 0.5), (50.0, 50.0, 1.0))
    top, _ = render_rgbd(
        grid_of(up), NO_PRIMS, NO_PLANES, LIGHT, *CAM84.pose_in_world((0, 0, 2.0), 0, -1.2, 0), RAYS84, 10.0
    )
    below = render_rgbd(
        grid_of(up), NO_PRIMS, NO_PLANES, LIGHT, *CAM84.pose_in_world((0, 0, -1.0), 0, 1.2, 0), RAYS84, 10.0
    )[0]
    assert top.astype(float).mean() > below.astype(float).mean() + 20


def test_texture_factors_in_range_and_varied() -> None:
    u, v = np.meshgrid(np.linspace(-3.1, 3.3, 41), np.linspace(-2.7, 3.9, 37))
    for tex in Texture:
        f = np.array([texture_factor(int(tex), float(a), float(b)) for a, b in zip(u.ravel(), v.ravel(), strict=True)])
        assert np.all((f >= 0.55) & (f <= 1.15)), tex
        if tex is Texture.PLAIN:
            assert np.all(f == 1.0)
        else:
            assert f.std() > 0.03, tex
    assert texture_factor(999, 0.3, 0.2) == 1.0
