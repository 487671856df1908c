"""``uav-oa depth walls``: the wall a view shows is found by re-rendering at its stored pose, and the
error summary against hand computations."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from models.depth.augment import IDENTITY, augment_pair, geometric_labels
from models.depth.dataset import SplitWriter, depth_mm_to_m, load_split
from models.depth.errors import DepthDatasetError
from models.depth.walls import WallView, main, scaled_walls, summarise, view_error, wall_views


def test_view_error_of_known_arrays() -> None:
    true = np.array([[1.0, 2.0], [4.0, np.inf]])
    d1, log_err, med = view_error(true * 1.5, true)  # 1.5 > 1.25: every valid pixel misses
    assert d1 == 0.0 and log_err == pytest.approx(math.log(1.5)) and med == 2.0
    d1, log_err, _ = view_error(np.array([[1.1, 2.0], [3.0, 9.0]]), true)
    assert d1 == pytest.approx(2 / 3) and log_err == pytest.approx(0.0)
    with pytest.raises(ValueError, match="no valid pixel"):
        view_error(true, np.full((2, 2), np.inf))


def test_summary_groups_and_recovers_a_known_fit() -> None:
    views = []
    for k, (period, depth) in enumerate([(0.35, 0.5), (0.6, 1.0), (0.8, 0.7), (1.1, 1.5), (0.45, 2.0)]):
        err = -1.0 * math.log(period) + 0.2 * math.log(depth) + 0.1  # reads the texture alone: slope -1
        views.append(WallView(k, "Env-1", "BRICK", period, 1.0 if k else 0.5, depth, 0.5, err))
    views.append(WallView(9, "Env-2", "PLAIN", 0.7, 1.0, 1.0, 1.0, 0.0))
    views = [replace(v, response=(math.log(2.0) * 0.2, -math.log(2.0) * 0.2)) for v in views]  # slope -0.2
    s = summarise(views, (0.5, 2.0))
    assert s["response"]["0.5"]["slope"] == pytest.approx(-0.2) and s["response"]["2"]["slope"] == pytest.approx(-0.2)
    assert s["response"]["2"]["textured_views"] == 5 and s["response"]["2"]["plain_views"] == 1
    assert s["fit"]["log_period"] == pytest.approx(-1.0) and s["fit"]["log_depth"] == pytest.approx(0.2)
    assert s["fit"]["intercept"] == pytest.approx(0.1)
    assert s["by_texture"]["PLAIN"] == {"views": 1, "delta1": 1.0, "median_log_error": 0.0}
    assert s["by_period"]["0.3-0.5"]["views"] == 2 and s["by_period"]["0.9-1.21"]["views"] == 1  # PLAIN not in it
    assert s["one_wall"]["views"] == 5 and s["several_walls"]["views"] == 1


def _facing_a_wall(split_dir: Path) -> tuple[float, str, float]:
    """One real view of Depth-01 from 0.6 m before an enclosure wall, written as a labelled split; returns
    the view's true median depth and the material (texture name, period) of the wall it faces."""
    from sim.raycast import SRC_STATIC, cast_ray, hit_buffers, render_rgbd
    from sim.simworld import SimulatedWorld
    from sim.surfaces import WALL, static_surfaces, surface_labels
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    world = load_world(world_path("Depth-01"))
    static = static_surfaces(world)
    x0, y0 = sum(world.spawn.x) / 2, sum(world.spawn.y) / 2
    with SimulatedWorld(world) as sw:
        for yaw_deg in range(0, 360, 15):
            yaw = math.radians(yaw_deg)
            ahead = np.array([math.cos(yaw), math.sin(yaw), 0.0])
            hit = cast_ray(sw.grid, sw.crowd.primitives[:0], sw.planes, np.array([x0, y0, 1.2]), ahead)
            if hit.source == SRC_STATIC and static[hit.row] == WALL and hit.t > 1.0:
                break
        else:
            raise AssertionError("no enclosure wall seen from the spawn")
        pose = (x0 + (hit.t - 0.6) * ahead[0], y0 + (hit.t - 0.6) * ahead[1], 1.2, 0.0, 0.0, yaw)
        cam = sw.camera
        origin, rot = cam.pose_in_world(pose[:3], 0.0, 0.0, yaw)
        ids, geo = hit_buffers(cam.height, cam.width)
        rgb, depth = render_rgbd(sw.grid, sw.crowd.primitives[:0], sw.planes, sw.light, origin, rot,
                                 sw.rays(cam.width, cam.height), cam.max_depth_m, (ids, geo))
    r, d = augment_pair(rgb, depth, 128, IDENTITY)
    labels = geometric_labels(surface_labels(ids[..., 0], ids[..., 1], static), 128, IDENTITY)
    with SplitWriter(split_dir, "test", worlds=("Depth-01",)) as w:
        w.add(r, d, 0, pose, 0, IDENTITY, labels)
    prims = [*world.boxes, *world.cylinders, *world.spheres]  # the rows of the static table
    mat = prims[hit.row].material
    return float(np.median(d[np.isfinite(d)])), mat.texture.name, mat.scale_m


def test_the_wall_a_view_shows_is_found_at_its_pose(tmp_path: Path) -> None:
    med, texture, period = _facing_a_wall(tmp_path / "data" / "test")
    split = load_split(tmp_path / "data" / "test")
    true = depth_mm_to_m(split.depth_mm[0])
    views = wall_views(split, tmp_path / "data" / "test", lambda rgb: true * 1.5, progress=False)
    assert len(views) == 1
    v = views[0]
    assert (v.world, v.texture, v.period_m) == ("Depth-01", texture, period)
    assert v.median_depth_m == pytest.approx(med, abs=2e-3) and 0.4 < v.median_depth_m < 1.2
    assert v.delta1 == 0.0 and v.log_error == pytest.approx(math.log(1.5), abs=1e-3)
    assert v.wall_share > 0.9  # 0.6 m before one long enclosure wall
    # rendered again with other periods: a predictor that ignores the image does not move
    still = wall_views(split, tmp_path / "data" / "test", lambda rgb: np.full((128, 128), 2.0), progress=False,
                       period_factors=(0.5, 2.0))
    assert still[0].response == (0.0, 0.0)
    with pytest.raises(ValueError, match="period factors"):
        wall_views(split, tmp_path / "data" / "test", lambda rgb: true, progress=False, period_factors=(0.0,))
    # with the shipped network: the files, and a plot one can open
    assert main(None, str(tmp_path / "data"), "test", str(tmp_path / "out")) == 0
    result = json.loads((tmp_path / "out" / "walls.json").read_text())
    assert len(result["views"]) == 1 and result["views"][0]["texture"] == texture
    assert len(result["views"][0]["response"]) == 2 and all(math.isfinite(r) for r in result["views"][0]["response"])
    assert "| texture |" in (tmp_path / "out" / "walls.md").read_text()
    png = cv2.imread(str(tmp_path / "out" / "walls.png"))
    assert png is not None and png.shape[0] > 100


def test_scaled_walls_changes_only_the_walls_periods() -> None:
    from sim.world_io import load_world
    from sim.worlds.catalog import world_path

    world = load_world(world_path("Env-1"))
    twice = scaled_walls(world, 2.0)
    assert any(b.kind == "wall" for b in world.boxes) and any(b.kind != "wall" for b in world.boxes)
    for a, b in zip(world.boxes, twice.boxes, strict=True):
        factor = 2.0 if a.kind == "wall" else 1.0
        assert b.material.scale_m == pytest.approx(a.material.scale_m * factor)
        assert (b.center, b.size, b.material.color, b.material.texture) == (a.center, a.size, a.material.color,
                                                                            a.material.texture)
    assert twice.cylinders == world.cylinders and twice.floor == world.floor


def test_splits_it_cannot_read_are_refused(tmp_path: Path) -> None:
    with SplitWriter(tmp_path / "s", "test", worlds=("Env-1",)) as w:
        w.add(np.zeros((8, 8, 3), np.uint8), np.ones((8, 8)))
    with pytest.raises(DepthDatasetError, match="no surface labels"):
        wall_views(load_split(tmp_path / "s"), tmp_path / "s", lambda rgb: rgb, progress=False)
    labels = np.full((8, 8), 3, np.uint8)
    with SplitWriter(tmp_path / "a", "train", worlds=("Env-1",), augmented=True) as w:
        w.add(np.zeros((8, 8, 3), np.uint8), np.ones((8, 8)), surface=labels)
    with pytest.raises(DepthDatasetError, match="augmented"):
        wall_views(load_split(tmp_path / "a"), tmp_path / "a", lambda rgb: rgb, progress=False)
    with SplitWriter(tmp_path / "c", "test", worlds=("Env-1",), camera={"lens": 3}) as w:
        w.add(np.zeros((8, 8, 3), np.uint8), np.ones((8, 8)), surface=labels)
    with pytest.raises(DepthDatasetError, match="not a camera model"):
        wall_views(load_split(tmp_path / "c"), tmp_path / "c", lambda rgb: rgb, progress=False)
