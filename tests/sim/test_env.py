"""The gymnasium environment: contract, reward and d on an analytic scene, determinism, vectors."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim
from flight import COLLISION_REWARD, DRONE_RADIUS_M, Action, step_reward
from sim.env import EnvConfig, UavOAEnv
from sim.errors import SimError
from sim.scene import Box, Material, Region, Texture, World
from sim.wrappers import DepthNoise, FrameHistory


def wall_world() -> World:
    """One 0.2 m thick wall whose near face is the plane x = 5, in an otherwise empty world."""
    wall = Box((5.1, 0.0, 1.5), (0.2, 20.0, 3.0), 0.0, Material((0.8, 0.3, 0.3), Texture.BRICK, 0.5), "wall")
    return World("wall", boxes=(wall,), spawn=Region((-1.0, 1.0), (-1.0, 1.0), (0.0, 0.0)))


@pytest.mark.parametrize("env_id", sim.ENV_IDS)
def test_check_env_every_id(env_id: str) -> None:
    env = gymnasium.make(env_id)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(env.unwrapped, skip_render_check=False)
    finally:
        env.close()


def test_registered_ids_cover_the_split() -> None:
    names = {i.removeprefix("UavOA/").removesuffix("-v0") for i in sim.ENV_IDS}
    assert {f"Train-{i:02d}" for i in range(1, 13)} <= names
    assert {f"Env-{i}" for i in range(1, 7)} <= names
    assert "Hallway" in names
    assert len([n for n in names if n.startswith("Depth-")]) >= 22
    assert len([n for n in names if n.startswith("Shift-")]) >= 4


def test_world_v0_opens_a_file(tmp_path: object) -> None:
    from pathlib import Path

    from sim.world_io import save_world

    path = Path(str(tmp_path)) / "wall.toml"
    save_world(wall_world(), path)
    env = gymnasium.make("UavOA/World-v0", world=str(path))
    try:
        _obs, info = env.reset(seed=0)
        assert env.unwrapped.world.name == "wall"  # type: ignore[attr-defined]
        assert info["distance_to_obstacle"] > 3.0
    finally:
        env.close()


def test_d_reward_and_collision_on_an_analytic_scene() -> None:
    env = UavOAEnv(wall_world())
    try:
        _obs, info = env.reset(seed=0, options={"pose": (2.0, 0.0, 0.0)})
        x = info["position"][0]
        assert x == pytest.approx(2.0, abs=1e-6)
        assert info["distance_to_obstacle"] == pytest.approx(5.0 - x, abs=1e-9)
        steps = 0
        while True:
            _obs, reward, terminated, truncated, info = env.step(Action.STRAIGHT)
            steps += 1
            d = info["distance_to_obstacle"]
            # d is the analytic distance to the wall face from the drone's centre
            assert d == pytest.approx(5.0 - info["position"][0], abs=1e-9)
            if terminated:
                break
            assert not truncated
            assert reward == pytest.approx(step_reward(Action.STRAIGHT, d))
            assert steps < 100
        assert info["collision"] and d <= DRONE_RADIUS_M
        assert reward == COLLISION_REWARD
        # flying 1 m/s from 3 m away: the collision comes after ~2.7 m, i.e. ~14-20 steps with the speed-up
        assert 12 <= steps <= 22
        assert info["distance_travelled_m"] == pytest.approx(5.0 - DRONE_RADIUS_M - 2.0, abs=0.25)
        assert info["energy_wh"] > 0
    finally:
        env.close()


def test_depth_observation_sees_the_wall() -> None:
    env = UavOAEnv(wall_world())
    try:
        obs, _ = env.reset(seed=0, options={"pose": (1.9, 0.0, 0.0)})
        assert obs.shape == (84, 84) and obs.dtype == np.float32
        cam_x = 1.9 + env.config.camera.mount_forward_m
        centre = obs[36:48, 36:48] * env.config.observation.max_depth_m
        assert np.allclose(centre, 5.0 - cam_x, atol=0.05)
        # turning left (positive ENU yaw) for a while moves the yaw the right way
        for _ in range(5):
            _o, _r, _t, _tr, info = env.step(Action.LEFT)
        assert info["yaw"] > 0.5
    finally:
        env.close()


def test_truncation_and_bad_action() -> None:
    env = UavOAEnv(wall_world(), EnvConfig(max_episode_steps=3))
    try:
        with pytest.raises(SimError, match="reset"):
            env.step(0)
        env.reset(seed=1, options={"pose": (-5.0, 0.0, math.pi)})
        results = [env.step(Action.STRAIGHT) for _ in range(3)]
        assert [r[3] for r in results] == [False, False, True]
        assert not any(r[2] for r in results)
        with pytest.raises(ValueError, match="action"):
            env.step(3)
        with pytest.raises(ValueError, match="pose"):
            env.reset(options={"pose": (1.0, float("nan"), 0.0)})
    finally:
        env.close()


def _rollout(env_id: str, seed: int, steps: int) -> list[tuple[float, bool, np.ndarray, np.ndarray]]:
    env = gymnasium.make(env_id)
    out = []
    try:
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(int(rng.integers(3)))
            out.append((float(reward), bool(terminated), obs.copy(), info["position"].copy()))
            if terminated or truncated:
                obs, info = env.reset()
    finally:
        env.close()
    return out


def test_same_seed_same_episode() -> None:
    a = _rollout("UavOA/Env-6-v0", 7, 60)
    b = _rollout("UavOA/Env-6-v0", 7, 60)
    c = _rollout("UavOA/Env-6-v0", 8, 60)
    for (ra, ta, oa, pa), (rb, tb, ob, pb) in zip(a, b, strict=True):
        assert ra == rb and ta == tb
        assert np.array_equal(oa, ob) and np.array_equal(pa, pb)
    assert not all(np.array_equal(x[3], y[3]) for x, y in zip(a, c, strict=True))


def test_people_move_in_the_cafe() -> None:
    env = UavOAEnv("Env-6")
    try:
        env.reset(seed=3)
        start = env.crowd.positions.copy()
        assert len(env.crowd) == 7
        for _ in range(10):
            env.step(Action.LEFT)
        moved = np.linalg.norm(env.crowd.positions - start, axis=1)
        assert np.all(moved > 0.3)
    finally:
        env.close()


def test_rgb_option_and_render() -> None:
    env = UavOAEnv("Env-1", EnvConfig(rgb_size=(128, 96)), render_mode="rgb_array")
    try:
        obs, _ = env.reset(seed=0)
        assert set(obs) == {"depth", "rgb"}
        assert obs["rgb"].shape == (96, 128, 3) and obs["rgb"].dtype == np.uint8
        assert env.observation_space.contains(obs)
        frame = env.render()
        assert frame is not None and frame.shape == (120, 160, 3)
    finally:
        env.close()


def test_wrappers_noise_and_history() -> None:
    env = FrameHistory(DepthNoise(UavOAEnv("Env-1")), length=10)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["frames"].shape == (10, 84, 84)
        assert obs["mask"].tolist() == [0] * 9 + [1]
        assert np.all(obs["frames"][:9] == 0)
        for _ in range(3):
            obs, *_ = env.step(0)
        assert obs["mask"].tolist() == [0] * 6 + [1] * 4
        assert env.observation_space.contains(obs)
    finally:
        env.close()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_vector_envs(mode: str) -> None:
    envs = gymnasium.make_vec("UavOA/Env-1-v0", num_envs=2, vectorization_mode=mode)
    try:
        obs, _infos = envs.reset(seed=[0, 1])
        assert obs.shape == (2, 84, 84)
        for _ in range(5):
            obs, rewards, _terminated, _truncated, _infos = envs.step(np.array([0, 1]))
        assert rewards.shape == (2,) and obs.shape == (2, 84, 84)
        assert not np.array_equal(obs[0], obs[1])
    finally:
        envs.close()


def test_goal_ends_the_hallway() -> None:
    env = UavOAEnv("Hallway")
    try:
        env.reset(seed=0)
        goal = env.world.goal
        assert goal is not None
        _o, _r, terminated, _t, info = env.step(0)
        assert not info["goal_reached"]
        env.reset(seed=0, options={"pose": (goal.x - 0.3, goal.y, 0.0)})
        _o, _r, terminated, _t, info = env.step(0)
        assert info["goal_reached"] and terminated
    finally:
        env.close()


def test_fly_episodes_counts_steps_until_the_wall() -> None:
    from flight.policy import StraightPolicy
    from sim.episodes import fly_episodes

    env = UavOAEnv(wall_world())
    try:
        results = fly_episodes(env, StraightPolicy(), episodes=2, seed=0, progress=False)
    finally:
        env.close()
    assert len(results) == 2 and all(r.collided for r in results)
    # spawned 4-6 m before the wall face at 1 m/s: a few tens of steps, never truncated
    assert all(10 <= r.steps <= 60 for r in results)
    assert all(r.straight_fraction == 1.0 for r in results)
    # flown straight: the path is the reach (to rounding), and 1 m/s for 0.2 s a step
    assert all(r.reach_m == pytest.approx(r.distance_m, rel=0.05) for r in results)
    assert all(r.distance_m == pytest.approx(0.2 * r.steps, rel=0.25) for r in results)


def test_fly_episodes_tells_circling_from_flying() -> None:
    from sim.episodes import fly_episodes

    class AlwaysRight:
        def reset(self) -> None: ...

        def act(self, observation: object) -> int:
            return 2

    env = UavOAEnv(wall_world(), EnvConfig(max_episode_steps=100))
    try:
        (r,) = fly_episodes(env, AlwaysRight(), episodes=1, seed=0, progress=False)
    finally:
        env.close()
    assert not r.collided and r.steps == 100 and r.straight_fraction == 0.0
    assert r.distance_m > 5.0  # 0.5 m/s for 20 s of turning ...
    assert r.reach_m < 1.5  # ... on a 0.64 m circle
