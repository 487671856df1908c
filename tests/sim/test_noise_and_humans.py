"""The paper's depth noise and the walking people (pure parts, no world needed)."""

from __future__ import annotations

import numpy as np
import pytest

from flight.errors import ConfigError
from sim.humans import Crowd, WalkConfig
from sim.noise import DepthNoiseConfig, degrade_depth, superpixel_replace
from sim.scene import C_CENTER, Human


def _scene_like() -> np.ndarray:
    yy, xx = np.mgrid[0:84, 0:84]
    obs = np.where(xx < 40, 0.2, 0.8) + 0.05 * np.sin(yy / 4.0)
    return obs.astype(np.float32)


def test_degrade_depth_is_deterministic_and_in_range() -> None:
    obs = _scene_like()
    a = degrade_depth(obs, np.random.default_rng(5))
    b = degrade_depth(obs, np.random.default_rng(5))
    c = degrade_depth(obs, np.random.default_rng(6))
    assert a.dtype == np.float32 and a.shape == obs.shape
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.min() >= 0.03 and a.max() <= 1.0
    assert not np.allclose(a, obs)
    # noise, not destruction: the near/far structure survives
    assert a[:, :30].mean() < 0.4 < 0.6 < a[:, 50:].mean()


def test_superpixel_replace_probability() -> None:
    yy, xx = np.mgrid[0:84, 0:84]
    obs = (0.5 + 0.4 * np.sin(xx / 6.0) * np.cos(yy / 7.0)).astype(np.float32)
    none = superpixel_replace(obs, np.random.default_rng(1), DepthNoiseConfig(superpixel_p=0.0))
    assert np.array_equal(none, obs)
    every = superpixel_replace(obs, np.random.default_rng(1), DepthNoiseConfig(superpixel_p=1.0))
    # every pixel replaced by its segment mean: far fewer distinct values than pixels
    assert len(np.unique(every)) <= 2 * DepthNoiseConfig().n_segments
    half = superpixel_replace(obs, np.random.default_rng(1), DepthNoiseConfig(superpixel_p=0.5))
    changed = np.mean(half != obs)
    assert 0.2 < changed < 0.8


def test_noise_config_validation() -> None:
    with pytest.raises(ConfigError, match="superpixel_p"):
        DepthNoiseConfig(superpixel_p=1.5)
    with pytest.raises(ValueError, match="H, W"):
        degrade_depth(np.zeros((2, 84, 84)), np.random.default_rng(0))


def test_people_walk_at_their_speed_and_stay_clear() -> None:
    wall_x = 2.0  # a wall along x = 2: clearance is the distance to it

    def clearance(x: float, y: float) -> float:
        return abs(wall_x - x)

    people = (Human((0.0, 0.0), speed_m_s=1.0), Human((-1.0, 1.0), speed_m_s=1.4))
    crowd = Crowd(people, clearance, (-5.0, 5.0, -5.0, 5.0), WalkConfig())
    rng = np.random.default_rng(0)
    crowd.reset(rng)
    for _ in range(300):
        before = crowd.positions.copy()
        crowd.step(0.2, rng)
        moved = np.linalg.norm(crowd.positions - before, axis=1)
        assert np.all(np.isclose(moved, [0.2, 0.28]) | (moved == 0.0))
        assert np.all(crowd.positions[:, 0] < wall_x - people[0].body_radius_m)
        assert np.all(np.abs(crowd.positions) <= 5.0)
    # primitives follow the people: body and head centred on each position
    prims = crowd.primitives
    assert np.allclose(prims[0::2, C_CENTER : C_CENTER + 2], crowd.positions)
    assert np.allclose(prims[1::2, C_CENTER : C_CENTER + 2], crowd.positions)


def test_crowd_is_deterministic() -> None:
    people = (Human((0.0, 0.0)), Human((1.0, 1.0)))
    runs = []
    for _ in range(2):
        crowd = Crowd(people, lambda x, y: 10.0, (-5, 5, -5, 5))
        rng = np.random.default_rng(42)
        crowd.reset(rng)
        for _ in range(50):
            crowd.step(0.2, rng)
        runs.append(crowd.positions.copy())
    assert np.array_equal(runs[0], runs[1])
