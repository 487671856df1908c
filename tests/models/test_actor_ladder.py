"""The actor trainer's pure rules (epsilon ladder, weight publication, replay ratio, curriculum counting) and
one actor flown in this process (no Ray): its chunks, and its version and weights-hash refusals."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from models.cluster.actor_ladder import (
    WeightSync,
    actor_epsilon,
    counts_for_curriculum,
    epsilon_ladder,
    updates_owed,
)
from models.cluster.errors import ClusterError
from models.control.networks import DRQNConfig, EncoderConfig
from models.control.train_config import TrainConfig

torch.set_num_threads(1)


def test_apex_ladder() -> None:
    """Horgan et al. 2018: eps_i = 0.4 ** (1 + 7 i / (N - 1))."""
    assert epsilon_ladder(1) == [0.4]
    assert epsilon_ladder(2) == pytest.approx([0.4, 0.4**8])
    eight = epsilon_ladder(8)
    assert eight == pytest.approx([0.4 ** (1 + i) for i in range(8)])
    assert all(a > b for a, b in itertools.pairwise(eight))
    assert actor_epsilon(3, 5, eps=0.5, alpha=2) == pytest.approx(0.5 ** (1 + 2 * 3 / 4))
    for bad in ((0, 0), (2, 2), (-1, 3)):
        with pytest.raises(ValueError):
            actor_epsilon(*bad)
    with pytest.raises(ValueError):
        epsilon_ladder(3, eps=0.0)


@pytest.mark.parametrize("learning_from", [0, 1, 5, 64, 65])
@pytest.mark.parametrize("ratio", [1, 3, 4, 8])
def test_updates_owed_counts_as_the_single_process_trainer(learning_from: int, ratio: int) -> None:
    """The trainer updates after env step s when s >= learning_starts and s % ratio == 0."""
    done = 0
    for s in range(1, 300):
        done += s >= learning_from and s % ratio == 0
        assert updates_owed(s, learning_from, ratio) == done, s
    assert updates_owed(0, learning_from, ratio) == 0
    with pytest.raises(ValueError, match="replay ratio"):
        updates_owed(10, 0, 0)


def test_weight_sync_every_k_updates() -> None:
    sync = WeightSync(sync_every=10)
    assert sync.due(0)
    assert sync.publish(0) == 1
    assert not any(sync.due(u) for u in range(1, 10))
    assert sync.due(10) and sync.publish(12) == 2 and not sync.due(21) and sync.due(22)
    with pytest.raises(ValueError, match="sync-every"):
        WeightSync(0)


def test_curriculum_counts_only_the_current_world() -> None:
    cur = ("Train-01", "Train-02")
    assert counts_for_curriculum("Train-01", 0, cur)
    assert not counts_for_curriculum("Train-01", 1, cur)  # dispatched before the promotion
    assert counts_for_curriculum("Train-02", 1, cur)
    assert not counts_for_curriculum("Train-02", 2, cur)  # the mixing stage promotes nothing


# ---- one actor, in this process ------------------------------------------------------------------------
def _tiny() -> TrainConfig:
    net = DRQNConfig(encoder=EncoderConfig(conv_layers=((4, 8, 4),), feature_dim=8), lstm_hidden=4, history_length=3)
    return TrainConfig(algo="drqn", network=net, seq_targets=4, batch_size=8, max_episode_steps=30,
                       replay_capacity=500, curriculum=("Train-01",), progress=False, device="cpu")


def test_actor_chunks_and_refusals() -> None:
    from models.cluster.actor_training import ActorOptions, RolloutActor, _decode, weights_hash
    from models.cluster.session import package_version
    from models.control.networks import make_network
    from models.control.replay import encode_frames

    cfg = _tiny()
    actor = RolloutActor(cfg.to_dict(), slot=0, epsilon=0.4, seed=1, chunk_steps=7,
                         learner_version=package_version())
    net = make_network("drqn", cfg.network_config())
    state = net.state_dict()
    sha = weights_hash(state)
    chunk = actor.collect({"world": "Train-01", "seed": 3}, 1, sha, state)
    assert chunk["first"] is not None and chunk["weights_version"] == 1
    assert len(chunk["actions"]) == chunk["frames"].shape[0] and 1 <= len(chunk["actions"]) <= 7
    steps = len(chunk["actions"])
    while not chunk["done"]:
        chunk = actor.collect(None, 1, sha, None)
        assert chunk["first"] is None
        steps += len(chunk["actions"])
    assert chunk["info"]["steps"] == steps <= 30
    # frames travel in the replay's storage dtype and decode to what the replay stores, exactly
    obs = np.random.default_rng(0).random((84, 84), dtype=np.float32)
    assert np.array_equal(encode_frames(_decode(encode_frames(obs, "uint8")), "uint8"), encode_frames(obs, "uint8"))
    with pytest.raises(ClusterError, match="the learner sent"):
        actor.collect(None, 2, "0" * 16, state)
    other = RolloutActor(cfg.to_dict(), 1, 0.1, 1, 7, learner_version="0.0.0+other")
    with pytest.raises(ClusterError, match=r"runs uav-oa .*, the learner 0\.0\.0\+other"):
        other.collect({"world": "Train-01", "seed": 3}, 1, sha, state)
    actor.close()
    with pytest.raises(ClusterError, match="--actors must be >= 1, got 0"):
        ActorOptions(actors=0)
