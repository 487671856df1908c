"""Replay: frames stored once, float rewards, terminals sampled, no sequence crosses an episode boundary."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from flight.observation import History
from models.control.replay import ReplayBuffer, ReplayConfig, decode_frames, encode_frames

SHAPE = (6, 6)


def code(episode: int, step: int) -> int:
    """The uint8 value a synthetic frame of (episode, step) is filled with (never 0)."""
    return 1 + (episode * 53 + step) % 254


def frame(episode: int, step: int) -> np.ndarray:
    return np.full(SHAPE, code(episode, step) / 255.0, dtype=np.float32)


def fill(replay: ReplayBuffer, lengths: list[int], *, truncate_every: int = 3) -> list[tuple[int, int, float, bool]]:
    """Episodes of the given lengths; episode e ends truncated when e % truncate_every == 0, else by a
    collision. Returns (episode, step, reward, terminated) of every transition."""
    out = []
    for e, n in enumerate(lengths):
        replay.start_episode(frame(e, 0))
        for t in range(n):
            last = t == n - 1
            terminated = last and e % truncate_every != 0
            reward = -10.0 if terminated else 0.1 * t + 0.0123
            replay.add(t % 3, reward, terminated, last and not terminated, frame(e, t + 1))
            out.append((e, t, reward, terminated))
    return out


def test_frames_are_stored_once_and_rewards_as_floats() -> None:
    replay = ReplayBuffer(ReplayConfig(capacity=1000, frame_shape=SHAPE))
    trans = fill(replay, [5, 7, 3])
    assert len(replay) == len(trans) == 15
    assert replay.written == 15 + 3  # T + 1 slots per episode, nothing else
    assert replay.reward.dtype == np.float32
    assert replay.reward[1] == pytest.approx(0.1123)
    assert replay.frames.dtype == np.uint8 and replay.frames.shape == (1000, *SHAPE)


def test_add_before_start_is_an_error() -> None:
    replay = ReplayBuffer(ReplayConfig(capacity=10, frame_shape=SHAPE))
    with pytest.raises(RuntimeError, match="start_episode"):
        replay.add(0, 0.0, False, False, frame(0, 1))
    replay.start_episode(frame(0, 0))
    replay.add(0, 0.0, True, False, frame(0, 1))
    with pytest.raises(RuntimeError):
        replay.add(0, 0.0, False, False, frame(0, 2))
    with pytest.raises(ValueError, match="shape"):
        replay.start_episode(np.zeros((3, 3)))


@pytest.mark.parametrize("capacity", [10_000, 257])
def test_sequences_stay_inside_one_episode_and_windows_match_history(capacity: int) -> None:
    """Every valid frame of a sampled sequence belongs to its episode, in order; windows equal what
    :class:`flight.observation.History` shows the policy at that step; even after the ring wraps."""
    rng = np.random.default_rng(0)
    replay = ReplayBuffer(ReplayConfig(capacity=capacity, frame_shape=SHAPE))
    lengths = [int(n) for n in rng.integers(1, 30, size=120)]
    fill(replay, lengths)
    L, K = 4, 3
    s = replay.sample(400, L, K, rng)
    assert s.frames.shape == (400, L + K, *SHAPE) and s.frame_mask.shape == (400, L + K)
    assert s.actions.shape == s.rewards.shape == s.terminated.shape == s.target_mask.shape == (400, K)
    assert s.rewards.dtype == np.float32
    assert s.target_mask[:, 0].all()  # the first target always exists
    assert (s.starts >= replay.oldest).all()
    for i in range(400):
        eps = s.frame_episodes[i][s.frame_mask[i]]
        assert len(set(eps.tolist())) == 1  # one episode per sequence
        ep = int(eps[0])
        start_slot = s.starts[i] % capacity
        step0 = int(replay.step[start_slot])
        for j in range(L + K):
            step = step0 - (L - 1) + j
            expected = 0 <= step <= lengths[ep]
            assert s.frame_mask[i, j] == expected, (i, j)
            assert s.frames[i, j, 0, 0] == (code(ep, step) if expected else 0)
        for k in range(K):  # a target exists iff the transition is inside the episode
            assert s.target_mask[i, k] == (step0 + k < lengths[ep])
        # the state window of target 0 is exactly what the policy saw through History
        hist = History(L, SHAPE)
        for t in range(step0 + 1):
            hist.push(frame(ep, t))
        window = decode_frames(torch.from_numpy(s.frames[i, :L])).numpy()
        assert np.array_equal(s.frame_mask[i, :L], hist.mask)
        assert np.allclose(window, hist.frames, atol=1e-6)


def test_terminals_are_sampled_and_truncations_bootstrap() -> None:
    rng = np.random.default_rng(1)
    replay = ReplayBuffer(ReplayConfig(capacity=10_000, frame_shape=SHAPE))
    lengths = [int(n) for n in rng.integers(8, 40, size=60)]
    trans = fill(replay, lengths)
    n_terminal = sum(t[3] for t in trans)
    s = replay.sample(4000, 1, 1, rng)  # DQN-style: uniform over transitions
    share = s.terminated.mean()
    assert share == pytest.approx(n_terminal / len(trans), rel=0.35)
    assert (s.rewards[s.terminated] == -10.0).all()
    # the next frame of every sampled transition, terminal or truncated, is stored and valid
    assert s.frame_mask[:, 1].all()
    # recurrent sampling: terminals at the end of a sequence are as likely as any late transition
    sr = replay.sample(4000, 10, 4, rng)
    assert sr.terminated.any()
    assert not (sr.terminated & ~sr.target_mask).any()
    # truncated ends are not terminal
    trunc_slots = np.flatnonzero(replay.truncated)
    assert len(trunc_slots) > 0 and not replay.terminated[trunc_slots].any()


def test_state_dict_round_trip_and_config_mismatch() -> None:
    rng = np.random.default_rng(2)
    a = ReplayBuffer(ReplayConfig(capacity=300, frame_shape=SHAPE))
    fill(a, [20, 30, 40])
    b = ReplayBuffer(ReplayConfig(capacity=300, frame_shape=SHAPE))
    b.load_state_dict(a.state_dict())
    sa = a.sample(16, 5, 2, np.random.default_rng(3))
    sb = b.sample(16, 5, 2, np.random.default_rng(3))
    for x, y in zip(sa, sb, strict=True):
        assert np.array_equal(x, y)
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(ReplayConfig(capacity=301, frame_shape=SHAPE)).load_state_dict(a.state_dict())
    del rng


def test_frame_storage_precision() -> None:
    obs = np.linspace(0.03, 1.0, 36, dtype=np.float32).reshape(SHAPE)
    u8 = decode_frames(torch.from_numpy(encode_frames(obs, "uint8"))).numpy()
    f16 = decode_frames(torch.from_numpy(encode_frames(obs, "float16"))).numpy()
    assert np.abs(u8 - obs).max() <= 0.5 / 255 + 1e-7
    assert np.abs(f16 - obs).max() <= 1e-3
    with pytest.raises(ValueError, match="frame_dtype"):
        ReplayConfig(frame_dtype="int8")


def test_empty_replay_cannot_be_sampled() -> None:
    replay = ReplayBuffer(ReplayConfig(capacity=50, frame_shape=SHAPE))
    with pytest.raises(ValueError, match="no transition"):
        replay.sample(1, 1, 1, np.random.default_rng(0))
    replay.start_episode(frame(0, 0))
    with pytest.raises(ValueError, match="no transition"):
        replay.sample(1, 1, 1, np.random.default_rng(0))
