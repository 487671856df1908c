"""Targets, schedule, learner, curriculum, the memory task, smoke training, checkpoints, determinism."""

from __future__ import annotations

import dataclasses
import itertools
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from models.control.errors import CheckpointError
from models.control.incremental import IncrementalPolicy
from models.control.memory_task import CueMemoryTask, MemoryTaskConfig, train_memory_task
from models.control.networks import DRQNConfig, EncoderConfig, make_network
from models.control.replay import ReplayBuffer, ReplayConfig
from models.control.schedule import EpsilonSchedule, linear_schedule
from models.control.targets import double_q_target, dqn_target, dueling_aggregate, td_loss, td_target
from models.control.trainer import (
    CurriculumState,
    Learner,
    TrainConfig,
    checkpoint_dirs,
    load_checkpoint,
    load_network_state,
    load_policy,
    plot_learning_curves,
    promotion,
    read_log,
    train,
    window_q,
)
from models.control.training_log import training_cost

torch.set_num_threads(1)


# ---- targets (pure) ------------------------------------------------------------------------------
def test_dqn_target_by_hand() -> None:
    r = torch.tensor([1.0, -10.0, 0.5])
    done = torch.tensor([False, True, False])
    q_next = torch.tensor([[0.0, 2.0, 1.0], [5.0, 5.0, 5.0], [-1.0, -3.0, -2.0]])
    y = dqn_target(r, done, q_next, gamma=0.99)
    assert y.tolist() == pytest.approx([1.0 + 0.99 * 2.0, -10.0, 0.5 + 0.99 * -1.0])


def test_double_q_target_by_hand() -> None:
    r = torch.tensor([1.0, 0.0])
    done = torch.tensor([False, False])
    online = torch.tensor([[0.1, 0.9, 0.3], [2.0, 1.0, 0.0]])  # argmax: 1, 0
    target = torch.tensor([[5.0, -1.0, 7.0], [3.0, 9.0, 9.0]])
    y = double_q_target(r, done, online, target, gamma=0.9)
    assert y.tolist() == pytest.approx([1.0 + 0.9 * -1.0, 0.9 * 3.0])  # not the max of the target net (7, 9)
    assert td_target("max", r, done, online, target, 0.9).tolist() == pytest.approx([1.0 + 0.9 * 7.0, 0.9 * 9.0])
    with pytest.raises(ValueError, match="unknown target kind"):
        td_target("soft", r, done, online, target)
    # (n, K) batches of sequences work the same way
    y2 = double_q_target(r.expand(3, 2), done.expand(3, 2), online.expand(3, 2, 3), target.expand(3, 2, 3), 0.9)
    assert y2.shape == (3, 2) and torch.allclose(y2[1], y)


def test_dueling_aggregation_by_hand() -> None:
    v = torch.tensor([[1.0], [-2.0]])
    a = torch.tensor([[1.0, 2.0, 3.0], [0.0, 0.0, 3.0]])
    q = dueling_aggregate(v, a)
    assert q.tolist() == [[0.0, 1.0, 2.0], [-3.0, -3.0, 0.0]]  # V + A - mean(A)
    with pytest.raises(ValueError, match="dueling_aggregate"):
        dueling_aggregate(torch.zeros(2, 3), a)


def test_td_losses_by_hand() -> None:
    q = torch.tensor([0.0, 0.0, 5.0])
    y = torch.tensor([0.5, 3.0, 5.0])
    assert td_loss(q, y, "mse").item() == pytest.approx((0.25 + 9.0) / 3)
    assert td_loss(q, y, "huber").item() == pytest.approx((0.5 * 0.25 + 2.5) / 3)
    mask = torch.tensor([True, False, True])
    assert td_loss(q, y, "mse", mask).item() == pytest.approx(0.25 / 2)
    with pytest.raises(ValueError, match="unknown loss"):
        td_loss(q, y, "l1")


# ---- epsilon schedule ----------------------------------------------------------------------------
def test_linear_epsilon_schedule() -> None:
    s = EpsilonSchedule()
    assert (s.start, s.end) == (1.0, 0.05)
    assert s(0) == 1.0
    assert s(s.decay_steps // 2) == pytest.approx(0.525)
    assert s(s.decay_steps) == 0.05
    assert s(10 * s.decay_steps) == 0.05
    assert linear_schedule(1.0, 0.05, 0, 5) == 0.05
    assert linear_schedule(1.0, 0.0, 10, -3) == 1.0
    values = [s(t) for t in range(0, s.decay_steps + 1, 1000)]
    assert all(a > b for a, b in itertools.pairwise(values))
    with pytest.raises(ValueError):
        EpsilonSchedule(start=1.5)


# ---- learner -------------------------------------------------------------------------------------
def small_drqn() -> DRQNConfig:
    return DRQNConfig(encoder=EncoderConfig(obs_size=10, conv_layers=((4, 3, 2),), feature_dim=8), lstm_hidden=6,
                      history_length=4)


def test_window_q_slides_over_features_computed_once() -> None:
    """The amortised Q of window k equals the network's forward on frames k .. k+L-1."""
    torch.manual_seed(0)
    net = make_network("drqn", small_drqn())
    frames = torch.rand(3, 7, 10, 10)
    mask = torch.ones(3, 7, dtype=torch.bool)
    mask[1, :3] = False
    q = window_q(net, net.encode(frames), mask, 4)
    assert q.shape == (3, 4, 3)
    for k in range(4):
        assert torch.allclose(q[:, k], net(frames[:, k : k + 4], mask[:, k : k + 4]).q, atol=1e-6)


def test_learner_update_syncs_target_and_lowers_the_loss() -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    replay = ReplayBuffer(ReplayConfig(capacity=500, frame_shape=(10, 10)))
    for _ in range(10):
        replay.start_episode(rng.random((10, 10), dtype=np.float32))
        for t in range(12):
            replay.add(int(rng.integers(3)), -10.0 if t == 11 else 1.0, t == 11, False,
                       rng.random((10, 10), dtype=np.float32))
    cfg = TrainConfig(algo="drqn", network=small_drqn(), batch_size=8, seq_targets=4, learning_rate=1e-2,
                      target_sync_every=5, replay_capacity=2000, max_episode_steps=20)
    learner = Learner(make_network("drqn", small_drqn()), cfg, torch.device("cpu"))
    assert learner.sequences_per_batch == 2
    batch = learner.sample(replay, rng)
    first = learner.update(batch).loss.item()
    for _ in range(3):
        learner.update(batch)
    assert learner.updates == 4
    assert not all(torch.equal(a, b) for a, b in zip(learner.online.parameters(), learner.target.parameters(),
                                                     strict=True))
    learner.update(batch)  # the 5th update syncs
    assert all(torch.equal(a, b) for a, b in zip(learner.online.parameters(), learner.target.parameters(),
                                                 strict=True))
    for _ in range(30):
        last = learner.update(batch).loss.item()
    assert last < first


# ---- curriculum (pure) ---------------------------------------------------------------------------
def test_curriculum_promotion_rule() -> None:
    cfg = TrainConfig(promote_mean_steps=100, promote_window=3, world_min_env_steps=500, world_max_env_steps=2000)
    cur = CurriculumState(stage=0, stage_start_step=0, recent_steps=[150, 150, 150])
    assert promotion(cfg, cur, 400) is None  # good, but too early
    assert promotion(cfg, cur, 600) == "threshold"
    cur.recent_steps = [150, 150]
    assert promotion(cfg, cur, 600) is None  # too few episodes yet
    cur.recent_steps = [10, 20, 30]
    assert promotion(cfg, cur, 1999) is None
    assert promotion(cfg, cur, 2000) == "max_steps"
    last = CurriculumState(stage=len(cfg.curriculum), stage_start_step=0, recent_steps=[999] * 3)
    assert promotion(cfg, last, 10**6) is None  # the final mixing stage is never left
    stay = dataclasses.replace(cfg, mix_after_last=False)
    assert promotion(stay, CurriculumState(len(cfg.curriculum) - 1, 0, [999] * 3), 10**6) is None


def test_train_config_rejects_test_worlds_and_bad_batches() -> None:
    with pytest.raises(ValueError, match="not a training world"):
        TrainConfig(eval_worlds=("Env-1",))
    with pytest.raises(ValueError, match="multiple of seq_targets"):
        TrainConfig(batch_size=30, seq_targets=4)
    with pytest.raises(ValueError, match="algo"):
        TrainConfig(algo="a3c")
    cfg = TrainConfig(algo="drqn", network=small_drqn(), curriculum=("Train-03",))
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


# ---- the memory task ------------------------------------------------------------------------------
# MEMORY TASK (the slowest tests here, ~10-25 s each on one core): a cue seen 3-6 steps before a
# junction decides the right turn. It proves the recurrent path carries information: DRQN and DARQN
# must learn it (>= 90 %), DQN, which sees only the junction frame, must stay near chance.
def test_memory_task_needs_memory() -> None:
    cfg = MemoryTaskConfig()
    env = CueMemoryTask(cfg, np.random.default_rng(0))
    for _ in range(20):
        obs = env.reset()
        cue = env.cue
        frames, done, reward = [obs], False, 0.0
        while not done:
            obs, reward, done, _ = env.step(int(cue))
            frames.append(obs)
        assert reward == 1.0
        assert 4 <= len(frames) - 1 <= cfg.corridor_max + 2


@pytest.mark.parametrize(("algo", "low", "high"), [("drqn", 0.9, 1.0), ("darqn", 0.9, 1.0), ("dqn", 0.3, 0.7)])
def test_memory_task_learned_only_with_memory(algo: str, low: float, high: float) -> None:
    result = train_memory_task(algo, MemoryTaskConfig(seed=0))
    assert low <= result.accuracy <= high, result


# ---- training on the real environment --------------------------------------------------------------
def smoke_config(algo: str, **changes: Any) -> TrainConfig:
    """300 env steps in the two first worlds, tiny learning-starts, small batches (real 84x84 networks)."""
    cfg = TrainConfig(
        algo=algo, seed=0, total_env_steps=300, learning_starts=64, train_frequency=8, batch_size=8, seq_targets=4,
        epsilon_decay_steps=200, max_episode_steps=80, replay_capacity=1000, target_sync_every=10,
        curriculum=("Train-01", "Train-02"), world_min_env_steps=50, world_max_env_steps=150,
        eval_every=150, eval_episodes=1, eval_worlds=("Train-01",), checkpoint_every=100, keep_checkpoints=5,
        progress=False, device="cpu",
    )
    return dataclasses.replace(cfg, **changes)


def strip_wall(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("wall_s", "cpu_s")} for r in rows if r["kind"] not in ("resume",)]


@pytest.fixture(scope="module")
def darqn_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("runs") / "darqn"
    train(smoke_config("darqn"), run)
    return run


@pytest.mark.parametrize("algo", ["dqn", "d3qn", "drqn"])
def test_smoke_training_each_algorithm(algo: str, tmp_path: Path) -> None:
    run = tmp_path / algo
    res = train(smoke_config(algo), run)
    check_run(run, res.env_steps, res.updates)


def test_smoke_training_darqn(darqn_run: Path) -> None:
    rows = read_log(darqn_run / "log.jsonl")
    last = [r for r in rows if r["kind"] == "checkpoint"][-1]
    check_run(darqn_run, last["env_step"], last["updates"])


def check_run(run: Path, env_steps: int, updates: int) -> None:
    assert env_steps >= 300
    assert updates == env_steps // 8 - 64 // 8 + 1
    rows = read_log(run / "log.jsonl")
    kinds = {r["kind"] for r in rows}
    assert {"config", "episode", "eval", "checkpoint", "promote"} <= kinds
    episodes = [r for r in rows if r["kind"] == "episode"]
    assert sum(r["steps"] for r in episodes) == env_steps
    assert {r["world"] for r in episodes} <= {"Train-01", "Train-02"}
    assert any(r["loss"] is not None and np.isfinite(r["loss"]) for r in episodes)
    ev = next(r for r in rows if r["kind"] == "eval")
    assert set(ev["worlds"]) == {"Train-01"} and 1 <= ev["mean_steps"] <= 80
    assert (run / "policy.pt").exists() and (run / "learning_curve.png").stat().st_size > 1000
    assert checkpoint_dirs(run)


def test_checkpoint_round_trip(darqn_run: Path) -> None:
    ckpt = load_checkpoint(checkpoint_dirs(darqn_run)[-1])
    assert ckpt["algo"] == "darqn" and ckpt["format"] == "uav-oa/control-checkpoint"
    assert {"online", "target", "optimizer", "progress", "rng", "train_config", "network_config"} <= set(ckpt)
    assert (checkpoint_dirs(darqn_run)[-1] / "replay.pt").exists()
    net = load_policy(darqn_run, algo="darqn")
    same = load_policy(checkpoint_dirs(darqn_run)[-1])
    for (k, a), b in zip(net.state_dict().items(), same.state_dict().values(), strict=True):
        assert torch.equal(a, b), k
    raw = torch.load(darqn_run / "policy.pt", weights_only=True)
    assert raw["algo"] == "darqn" and raw["env_steps"] == ckpt["progress"]["env_step"]
    # a loaded policy flies
    assert int(IncrementalPolicy(net).act(np.full((84, 84), 0.5, dtype=np.float32))) in (0, 1, 2)


def test_mismatched_checkpoint_errors_are_clear(darqn_run: Path, tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="holds a 'darqn' network, but a 'drqn'"):
        load_policy(darqn_run / "policy.pt", algo="drqn")
    state = torch.load(darqn_run / "policy.pt", weights_only=True)["state_dict"]
    with pytest.raises(CheckpointError, match="holds a 'darqn' network"):
        load_network_state(make_network("drqn"), state, "policy.pt", "darqn")
    from models.control.networks import DARQNConfig

    with pytest.raises(CheckpointError, match=r"shape mismatch lstm\.weight_ih: checkpoint \(512, 512\)"):
        load_network_state(make_network("darqn", DARQNConfig(lstm_hidden=64)), state, "policy.pt", "darqn")
    bogus = tmp_path / "bogus.pt"
    torch.save({"weights": torch.zeros(3)}, bogus)
    with pytest.raises(CheckpointError, match="not a uav-oa control checkpoint"):
        load_policy(bogus)
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
    # resuming a run with another config is refused, naming the difference
    other = tmp_path / "resume"
    shutil.copytree(darqn_run, other)
    with pytest.raises(CheckpointError, match="learning_rate"):
        train(smoke_config("darqn", learning_rate=3e-4), other)


def test_resume_is_bit_identical(darqn_run: Path, tmp_path: Path) -> None:
    """Cut the run back to an earlier checkpoint and resume: same weights, same log as uninterrupted."""
    resumed = tmp_path / "resumed"
    shutil.copytree(darqn_run, resumed)
    ckpts = checkpoint_dirs(resumed)
    assert len(ckpts) >= 2
    for later in ckpts[1:]:
        shutil.rmtree(later)
    (resumed / "policy.pt").unlink()
    train(smoke_config("darqn"), resumed)
    a = torch.load(darqn_run / "policy.pt", weights_only=True)["state_dict"]
    b = torch.load(resumed / "policy.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    rows_a = strip_wall(read_log(darqn_run / "log.jsonl"))
    rows_b = strip_wall(read_log(resumed / "log.jsonl"))
    assert rows_a == rows_b
    assert any(r["kind"] == "resume" for r in read_log(resumed / "log.jsonl"))
    # the cost counts both processes: the first up to the checkpoint it resumed from, then the resumed one
    whole, two = training_cost(read_log(darqn_run / "log.jsonl")), training_cost(read_log(resumed / "log.jsonl"))
    assert whole["cpu_h"] is not None and whole["cpu_h"] > 0 and whole["wall_h"] > 0
    assert two["cpu_h"] is not None and two["cpu_h"] > 0


def test_training_cost_sums_each_process_to_its_last_kept_episode() -> None:
    def episode(wall: float, cpu: float | None) -> dict[str, Any]:
        return {"kind": "episode", "wall_s": wall, **({} if cpu is None else {"cpu_s": cpu})}

    rows = [{"kind": "config"}, episode(100, 90), episode(3600, 3000), {"kind": "checkpoint"},
            {"kind": "resume"}, episode(10, 9), episode(1800, 1700), {"kind": "init"}, episode(3600, 3500)]
    assert training_cost(rows) == {"wall_h": pytest.approx(2.5), "cpu_h": pytest.approx(8200 / 3600)}
    older = [{"kind": "config"}, episode(3600, None), {"kind": "resume"}, episode(1800, 1700)]
    assert training_cost(older) == {"wall_h": pytest.approx(1.5), "cpu_h": None}  # a process logged no CPU time
    assert training_cost([{"kind": "config"}]) == {"wall_h": 0.0, "cpu_h": 0.0}


def test_same_seed_same_run(darqn_run: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    train(smoke_config("darqn"), again)
    a = torch.load(darqn_run / "policy.pt", weights_only=True)["state_dict"]
    b = torch.load(again / "policy.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert strip_wall(read_log(darqn_run / "log.jsonl")) == strip_wall(read_log(again / "log.jsonl"))


def test_learning_curves_of_several_runs(darqn_run: Path, tmp_path: Path) -> None:
    runs = tmp_path / "runs"
    shutil.copytree(darqn_run, runs / "darqn")
    shutil.copytree(darqn_run, runs / "darqn-copy")
    out = plot_learning_curves(runs, tmp_path / "curves.png")
    assert out.exists() and out.stat().st_size > 1000


def test_control_ship_exports_the_newest_checkpoint_in_fp16(darqn_run: Path, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    from uav_oa.cli import main

    out = tmp_path / "darqn.pt"
    assert main(["control", "ship", str(darqn_run), "--algo", "darqn", "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["shipped"] == str(out)
    raw = torch.load(out, weights_only=True)
    newest = load_checkpoint(checkpoint_dirs(darqn_run)[-1])
    assert raw["env_steps"] == newest["progress"]["env_step"] and raw["seed"] == 0
    assert all(v.dtype == torch.float16 for v in raw["state_dict"].values() if v.is_floating_point())
    shipped, trained = load_policy(out, algo="darqn"), load_policy(checkpoint_dirs(darqn_run)[-1])
    for (k, a), b in zip(shipped.state_dict().items(), trained.state_dict().values(), strict=True):
        assert torch.allclose(a, b, atol=1e-2, rtol=1e-2), k  # fp16 rounding only
    # another network, or no checkpoint at all: one clear error line, exit 2
    assert main(["control", "ship", str(darqn_run), "--algo", "drqn", "--out", str(out)]) == 2
    assert "holds a 'darqn' network" in capsys.readouterr().err
    assert main(["control", "ship", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
