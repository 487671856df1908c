"""sim.surfaces: per-pixel labels from the ray caster's hit ids, on hand-made ids and a real render."""

from __future__ import annotations

import numpy as np
import pytest

from sim.raycast import SRC_DYNAMIC, SRC_NONE, SRC_PLANE, SRC_STATIC, hit_buffers, render_rgbd
from sim.surfaces import CEILING, FLOOR, NONE, OBSTACLE, PERSON, WALL, static_surfaces, surface_labels


def test_labels_from_hand_made_ids() -> None:
    source = np.array([[SRC_NONE, SRC_PLANE, SRC_PLANE], [SRC_STATIC, SRC_STATIC, SRC_DYNAMIC]])
    row = np.array([[-1, 0, 1], [0, 1, 4]])
    table = np.array([WALL, OBSTACLE], dtype=np.uint8)
    assert surface_labels(source, row, table).tolist() == [[NONE, FLOOR, CEILING], [WALL, OBSTACLE, PERSON]]
    with pytest.raises(ValueError, match="outside a table of 2"):
        surface_labels(source, np.array([[-1, 0, 1], [0, 2, 4]]), table)
    with pytest.raises(ValueError, match="differ in shape"):
        surface_labels(source, row[:1], table)


def test_a_real_view_of_a_hallway() -> None:
    """Looking down a hallway: floor in the bottom rows, ceiling on top, walls at the sides; the image and
    depth are render_rgbd's, bit for bit."""
    from sim.simworld import SimulatedWorld
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    world = load_world(world_path("Depth-01"))
    table = static_surfaces(world)
    assert len(table) == len(world.boxes) + len(world.cylinders) + len(world.spheres)
    assert (table == WALL).sum() == sum(b.kind == "wall" for b in world.boxes)
    with SimulatedWorld(world) as sw:
        cam = sw.camera
        rays = sw.rays(cam.width, cam.height)
        x0, y0 = (sum(world.spawn.x) / 2, sum(world.spawn.y) / 2)
        origin, rot = cam.pose_in_world((x0, y0, 1.2), 0.0, 0.0, float(sum(world.spawn.yaw) / 2))
        args = (sw.grid, sw.crowd.primitives, sw.planes, sw.light, origin, rot, rays, cam.max_depth_m)
        ids, geo = hit_buffers(cam.height, cam.width)
        rgb, depth = render_rgbd(*args, (ids, geo))
        rgb0, depth0 = render_rgbd(*args)
    assert np.array_equal(rgb, rgb0) and np.array_equal(depth, depth0)
    labels = surface_labels(ids[..., 0], ids[..., 1], table)
    h = labels.shape[0]
    assert (labels[-h // 8 :] == FLOOR).mean() > 0.5 and (labels[: h // 8] == CEILING).mean() > 0.5
    assert (labels == WALL).mean() > 0.05
