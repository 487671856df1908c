"""Pure flight/ logic: action contract, commands, camera, observation, history, reward, metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flight import (
    COLLISION_REWARD,
    DRONE_RADIUS_M,
    Action,
    CameraModel,
    CommandConfig,
    History,
    ObservationConfig,
    VelocityCommand,
    action_to_command,
    depth_to_observation,
    is_collision,
    step_reward,
)
from flight.camera import body_to_world
from flight.commands import altitude_hold_down_speed
from flight.errors import ConfigError
from flight.metrics import WobbleConfig, energy_per_metre, flight_metrics, flown_distance, path_length, wobble_count
from flight.policy import RandomPolicy, StraightPolicy, make_baseline


def test_action_index_contract() -> None:
    assert [int(a) for a in Action] == [0, 1, 2]
    assert Action(0) is Action.STRAIGHT and Action(1) is Action.LEFT and Action(2) is Action.RIGHT


def test_left_is_negative_yawspeed_right_positive() -> None:
    cfg = CommandConfig()
    left = action_to_command(Action.LEFT, cfg.altitude_m, cfg)
    right = action_to_command(Action.RIGHT, cfg.altitude_m, cfg)
    straight = action_to_command(Action.STRAIGHT, cfg.altitude_m, cfg)
    assert left.yawspeed_deg_s == -cfg.turn_rate_deg_s
    assert right.yawspeed_deg_s == cfg.turn_rate_deg_s
    assert straight == VelocityCommand(cfg.forward_speed_m_s, 0.0, 0.0, 0.0)
    assert left.forward_m_s == cfg.turn_forward_speed_m_s


def test_altitude_hold_sign_and_clamp() -> None:
    cfg = CommandConfig(altitude_m=1.2, altitude_gain_per_s=1.0, max_vertical_speed_m_s=0.5)
    assert altitude_hold_down_speed(1.0, cfg) == pytest.approx(-0.2)  # too low: climb (negative down)
    assert altitude_hold_down_speed(1.5, cfg) == pytest.approx(0.3)  # too high: descend
    assert altitude_hold_down_speed(10.0, cfg) == 0.5
    assert altitude_hold_down_speed(float("nan"), cfg) == 0.0


@pytest.mark.parametrize("field", ["forward_speed_m_s", "decision_period_s", "altitude_m"])
def test_command_config_rejects_bad_values(field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        CommandConfig(**{field: float("nan")})


def test_velocity_command_finite() -> None:
    assert VelocityCommand.zero().is_finite()
    assert not VelocityCommand(float("nan"), 0, 0, 0).is_finite()


def test_camera_rays_and_fov() -> None:
    cam = CameraModel()
    rays = cam.ray_directions()
    assert rays.shape == (240, 320, 3)
    assert np.all(rays[..., 0] == 1.0)
    # the left edge of the image looks left (+y), the top looks up (+z)
    assert rays[120, 0, 1] > 0 and rays[0, 160, 2] > 0
    half = math.degrees(math.atan(abs(rays[0, 0, 1]) * 320 / 319))  # pixel-centre correction
    assert half == pytest.approx(45.0, abs=0.2)
    small = cam.resized(84, 84)
    assert small.vfov_deg == pytest.approx(cam.vfov_deg)
    assert small.hfov_deg == cam.hfov_deg


def test_body_to_world_conventions() -> None:
    # yaw 90 deg (ENU) faces north (+y)
    assert np.allclose(body_to_world(0, 0, math.pi / 2) @ [1, 0, 0], [0, 1, 0])
    # pitch nose-up raises the forward axis
    assert (body_to_world(0, 0.2, 0) @ [1, 0, 0])[2] > 0
    # roll right-wing-down lowers the right side (-y in FLU)
    assert (body_to_world(0.2, 0, 0) @ [0, -1, 0])[2] < 0


def test_camera_pose_mount_offset() -> None:
    cam = CameraModel(mount_forward_m=0.1)
    origin, rot = cam.pose_in_world((1.0, 2.0, 1.2), 0.0, 0.0, math.pi / 2)
    assert np.allclose(origin, [1.0, 2.1, 1.2])
    assert np.allclose(rot @ [1, 0, 0], [0, 1, 0])


def test_observation_scaling_and_invalid() -> None:
    depth = np.full((84, 84), 5.0, dtype=np.float32)
    depth[0, 0] = np.inf
    depth[0, 1] = np.nan
    depth[0, 2] = 0.1
    depth[0, 3] = 20.0
    obs = depth_to_observation(depth)
    assert obs.dtype == np.float32 and obs.shape == (84, 84)
    assert obs[1, 1] == pytest.approx(0.5)
    assert obs[0, 0] == 1.0 and obs[0, 1] == 1.0 and obs[0, 3] == 1.0
    assert obs[0, 2] == pytest.approx(0.03)


def test_observation_resizes_any_frame() -> None:
    obs = depth_to_observation(np.full((240, 320), 2.0))
    assert obs.shape == (84, 84)
    assert np.allclose(obs, 0.2)
    with pytest.raises(ValueError, match="2-D"):
        depth_to_observation(np.zeros((2, 2, 2)))
    with pytest.raises(ConfigError):
        ObservationConfig(min_depth_m=5, max_depth_m=1)


def test_history_padding_and_order() -> None:
    h = History(length=3, shape=(2, 2))
    assert not h.mask.any() and np.all(h.frames == 0)
    h.push(np.full((2, 2), 1.0))
    assert h.mask.tolist() == [False, False, True]
    h.push(np.full((2, 2), 2.0))
    h.push(np.full((2, 2), 3.0))
    h.push(np.full((2, 2), 4.0))
    assert h.mask.tolist() == [True, True, True]
    assert [float(f[0, 0]) for f in h.frames] == [2.0, 3.0, 4.0]
    h.reset()
    assert len(h) == 0 and not h.mask.any()
    with pytest.raises(ValueError, match="shape"):
        h.push(np.zeros((3, 3)))


def test_reward_exactly_as_paper() -> None:
    r0 = DRONE_RADIUS_M
    assert step_reward(Action.LEFT, 1.5) == pytest.approx(1.0)
    assert step_reward(Action.STRAIGHT, 1.5) == pytest.approx(1.5)
    assert step_reward(Action.RIGHT, 5.0) == pytest.approx(1.0)
    d = 0.9
    assert step_reward(Action.RIGHT, d) == pytest.approx((d - 0.292) / (1.5 - 0.292))
    assert step_reward(Action.STRAIGHT, d) == pytest.approx((d - 0.292) / (1.5 - 0.292) + 0.5)
    # collision is exactly d <= r: -10 with nothing added, whatever the action
    assert step_reward(Action.STRAIGHT, r0) == COLLISION_REWARD == -10.0
    assert step_reward(Action.LEFT, 0.0) == -10.0
    assert step_reward(Action.STRAIGHT, r0 + 1e-9) > 0.5
    assert is_collision(r0) and not is_collision(r0 + 1e-9) and is_collision(float("nan"))


def test_path_length_and_energy() -> None:
    pts = np.array([[0, 0, 1], [3, 4, 1], [3, 4, 5], [6, 8, 1]], dtype=float)
    assert path_length(pts) == pytest.approx(10.0)  # vertical motion is not horizontal path
    assert energy_per_metre(2.0, 10.0) == pytest.approx(0.2)
    assert energy_per_metre(2.0, 0.0) is None
    assert energy_per_metre(None, 3.0) is None


def test_wobble_count_hand_cases() -> None:
    S, L, R = 0, 1, 2
    assert wobble_count([L, R, L, R]) == 1  # 3 switches
    assert wobble_count([L, R, L]) == 0  # 2 switches: not enough
    assert wobble_count([L, R, L, R, S, R, L, R, L, S, L, L, L]) == 2
    assert wobble_count([L, R, L, R], config=WobbleConfig(min_switches=4)) == 0
    # the same run that displaced the drone by 2 m is not a wobble
    still = np.zeros((5, 2))
    moved = np.array([[0, 0], [0.5, 0], [1, 0], [1.5, 0], [2.0, 0]])
    assert wobble_count([L, R, L, R], still) == 1
    assert wobble_count([L, R, L, R], moved) == 0


def test_flight_metrics_bundle() -> None:
    m = flight_metrics([0, 0, 1, 2, 1, 2], np.array([[0, 0], [1, 0], [2, 0], [2, 0], [2, 0], [2, 0], [2, 0]]), 0.5)
    assert m.steps == 6 and m.path_length_m == pytest.approx(2.0)
    assert m.energy_wh_per_m == pytest.approx(0.25) and m.wobble_count == 1


def test_baselines() -> None:
    assert StraightPolicy().act(None) is Action.STRAIGHT
    first = RandomPolicy(3)
    a = [int(first.act(None)) for _ in range(5)]
    p = RandomPolicy(3)
    assert a == [int(p.act(None)) for _ in range(5)]
    counts = np.bincount([int(p.act(None)) for _ in range(3000)], minlength=3)
    assert np.all(np.abs(counts / 3000 - 1 / 3) < 0.04)
    with pytest.raises(ValueError, match="unknown baseline"):
        make_baseline("dqn")


def test_a_jump_of_the_position_is_not_flown_distance() -> None:
    times = [0.0, 0.1, 0.2, 0.3, 0.4, 1.4]
    flown = [(0.0, 0.0), (0.1, 0.0), (0.2, 0.0), (2.4, 0.0), (2.5, 0.0), (3.5, 0.0)]  # a respawn 2.2 m on in 0.1 s
    assert path_length(flown) == pytest.approx(3.5)
    assert flown_distance(times, flown, max_speed_m_s=10.0) == pytest.approx(1.3)  # 1 m in the last 1 s counts
    assert flown_distance(times[:1], flown[:1], max_speed_m_s=10.0) == 0.0
