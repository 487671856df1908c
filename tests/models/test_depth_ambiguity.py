"""The scale ambiguity of a wall that fills the frame: the renderer really has it, and the Bayes
ceiling of models.depth.ambiguity against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from flight.camera import CameraModel
from models.depth.ambiguity import generator_wall_ceiling, scale_ambiguity_ceiling
from models.depth.metrics import MetricAccumulator, depth_metrics
from sim.raycast import build_grid, render_rgbd
from sim.scene import N_COLS, Box, Material, Texture, World, compile_primitives, light_array
from sim.surfaces import FLOOR, WALL
from sim.worldgen.looks import WALL_PERIOD_RANGE_M

CAM = CameraModel().resized(96, 72)
RAYS = CAM.ray_directions()
LIGHT = light_array(World("lit"))
NO_PRIMS = np.zeros((0, N_COLS))
NO_PLANES = np.zeros((0, 7))


def _wall_view(distance_m: float, period_m: float, texture: Texture, k: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A wall at ``distance_m`` ahead, turned 20 degrees, seen by a camera at the origin; ``k`` scales the
    whole scene about the camera (the wall's place and size, and its texture period)."""
    origin, rot = CAM.pose_in_world((0.0, 0.0, 0.0), 0.0, 0.0, 0.0)
    centre = origin + np.array([distance_m + 0.1, 0.3, 0.2])  # the wall's centre, 0.1 m behind its face
    c = origin + k * (centre - origin)
    wall = Box(tuple(c), (0.2 * k, 40.0 * k, 40.0 * k), 20.0, Material((0.7, 0.5, 0.3), texture, period_m * k))
    grid = build_grid(compile_primitives([wall]))
    return render_rgbd(grid, NO_PRIMS, NO_PLANES, LIGHT, origin, rot, RAYS, 100.0)


@pytest.mark.parametrize("texture", [Texture.BRICK, Texture.NOISE, Texture.STRIPES, Texture.TILES])
def test_a_textured_wall_twice_as_far_with_twice_the_period_looks_the_same(texture: Texture) -> None:
    rgb1, d1 = _wall_view(0.8, 0.5, texture)
    rgb2, d2 = _wall_view(0.8, 0.5, texture, k=2.0)
    assert np.isfinite(d1).all() and rgb1.astype(float).std() > 3.0  # the frame is all wall, and textured
    np.testing.assert_allclose(d2, 2.0 * d1, rtol=1e-5)
    assert np.abs(rgb1.astype(int) - rgb2.astype(int)).max() <= 1  # the same image (rounding at most)
    # the period is what hides it: twice as far with the same period is a different image
    rgb3, _ = _wall_view(1.6, 0.5, texture)
    assert np.abs(rgb1.astype(int) - rgb3.astype(int)).mean() > 2.0


def test_a_plain_wall_looks_the_same_at_every_distance() -> None:
    near, _ = _wall_view(0.5, 0.5, Texture.PLAIN)
    far, _ = _wall_view(1.7, 0.5, Texture.PLAIN)
    assert np.array_equal(near, far)


def test_ceiling_hand_cases() -> None:
    rng = (0.3, 1.2)
    # one depth: the prior alone tells it
    assert scale_ambiguity_ceiling([1.0, 1.0, 1.0], rng, 0.2) == pytest.approx(1.0)
    # 1 m and 4 m: 4 is exactly the period range's ratio, so d / s never overlaps; a plain wall is a coin toss
    assert scale_ambiguity_ceiling([1.0, 4.0], rng, 0.0) == pytest.approx(1.0, abs=2e-3)
    assert scale_ambiguity_ceiling([1.0, 4.0], rng, 1.0) == pytest.approx(0.5)
    # 1 m and 2 m: where both fit, 2 m is twice as likely (log s has density e^y); 1 m is told apart only
    # when its period is above 0.6 m (2/3 of the range): 1/2 + 1/2 * 2/3
    assert scale_ambiguity_ceiling([1.0, 2.0], rng, 0.0) == pytest.approx(5 / 6, abs=2e-3)
    assert scale_ambiguity_ceiling([1.0, 2.0], rng, 0.5) == pytest.approx(0.5 * 5 / 6 + 0.25, abs=2e-3)
    # a flat prior over a wide range: only the period is known, best band [1.2 / 1.25^2, 1.2] m
    flat = np.exp(np.linspace(0.0, 60.0, 2000))
    assert scale_ambiguity_ceiling(flat, rng, 0.0) == pytest.approx((1.2 - 1.2 / 1.25**2) / 0.9, abs=0.012)


def test_ceiling_window_is_strict_and_weighted() -> None:
    rng = (0.3, 1.2)
    # a plain wall: two depths share a band only when their ratio is under 1.25^2 = 1.5625
    assert scale_ambiguity_ceiling([1.0, 1.56], rng, 1.0) == pytest.approx(1.0)
    assert scale_ambiguity_ceiling([1.0, 1.5626], rng, 1.0) == pytest.approx(0.5)
    # weights (pixels) move both the prior and the score: the heavier depth is the guess
    assert scale_ambiguity_ceiling([1.0, 4.0], rng, 1.0, weights=[3, 1]) == pytest.approx(0.75)
    assert scale_ambiguity_ceiling([4.0, 1.0], rng, 1.0, weights=[1, 3]) == pytest.approx(0.75)  # any order
    with pytest.raises(ValueError, match="weights"):
        scale_ambiguity_ceiling([1.0, 4.0], rng, 1.0, weights=[1.0])
    with pytest.raises(ValueError, match="weights"):
        scale_ambiguity_ceiling([1.0, 4.0], rng, 1.0, weights=[0.0, 0.0])


def test_ceiling_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="at least one"):
        scale_ambiguity_ceiling([], (0.3, 1.2), 0.2)
    with pytest.raises(ValueError, match="finite and > 0"):
        scale_ambiguity_ceiling([1.0, 0.0], (0.3, 1.2), 0.2)
    with pytest.raises(ValueError, match="period range"):
        scale_ambiguity_ceiling([1.0], (1.2, 0.3), 0.2)
    with pytest.raises(ValueError, match="plain_share"):
        scale_ambiguity_ceiling([1.0], (0.3, 1.2), 1.5)


def test_generator_wall_ceiling_uses_the_generators_walls() -> None:
    d = [0.5, 0.7, 1.0, 1.4, 2.0]
    plain = 1 / 5  # PLAIN is one of the five wall textures
    assert WALL_PERIOD_RANGE_M == (0.3, 1.2)  # what the generator draws walls with (sim.worldgen.looks.Look.wall)
    assert generator_wall_ceiling(d) == pytest.approx(scale_ambiguity_ceiling(d, (0.3, 1.2), plain))
    px = [100, 200, 300, 400, 500]
    assert generator_wall_ceiling(d, px) == pytest.approx(scale_ambiguity_ceiling(d, (0.3, 1.2), plain, weights=px))
    assert np.isnan(generator_wall_ceiling([]))


def test_metrics_pool_the_all_wall_views() -> None:
    true = np.full((3, 10, 10), 2.0)
    labels = np.full((3, 10, 10), WALL, dtype=np.uint8)
    labels[1, :1] = FLOOR  # 90 % wall: wall-filled, not all wall
    labels[2] = FLOOR
    true[0, :5] = 1.0  # the all-wall view's median is 1.5 m
    pred = true.copy()
    pred[0, :2] = 5.0  # 20 of its 100 pixels wrong
    m = depth_metrics(pred, true, surface=labels)
    assert m.wall_filled is not None and m.wall_filled["views"] == 2
    assert m.all_wall == {"views": 1.0, "share": pytest.approx(1 / 3), "delta1": pytest.approx(0.8)}
    acc = MetricAccumulator()
    acc.add(pred, true, labels)
    acc.add(pred[0], true[0], labels[0])  # one (H, W) view
    true[0, 0, :3] = np.inf  # 3 invalid pixels: the median is over the 97 valid ones
    acc.add(pred[0], true[0], labels[0])
    assert acc.all_wall_depths_m == [1.5, 1.5, 2.0] and acc.all_wall_pixels == [100, 100, 97]
    assert depth_metrics(pred, true).all_wall is None
