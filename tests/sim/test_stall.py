"""The stall rule: pure detector, the gymnasium wrapper on the real env, and a training stage started from
another run's checkpoint (``init_from``)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import torch

from flight.actions import Action
from models.control.errors import CheckpointError
from models.control.trainer import TrainConfig, checkpoint_dirs, load_checkpoint, read_log, train
from sim.env import EnvConfig, UavOAEnv
from sim.stall import StallConfig, StallDetector
from sim.wrappers import StallTermination

torch.set_num_threads(1)


def circle(n: int, radius: float = 0.64, step_rad: float = 0.157) -> list[tuple[float, float]]:
    return [(5.0 + radius * math.cos(i * step_rad), 3.0 + radius * math.sin(i * step_rad)) for i in range(n)]


def test_circling_stalls_once_the_window_is_full() -> None:
    det = StallDetector(StallConfig(window_steps=10, radius_m=2.0))
    pts = circle(30)
    det.reset(pts[0])
    flags = [det.update(p) for p in pts[1:]]
    assert flags[:9] == [False] * 9  # the window (10 steps after the start) is not full yet
    assert all(flags[9:])


def test_flying_away_is_not_a_stall_and_reset_forgets() -> None:
    det = StallDetector(StallConfig(window_steps=10, radius_m=2.0))
    det.reset((0.0, 0.0, 1.5))
    # 0.2 m per step: 10 steps reach 2.0 m, the edge of the disc, which counts as having left it
    assert not any(det.update((0.2 * i, 0.0, 1.5)) for i in range(1, 40))
    # hovering (a hand-made case): stalled exactly when 10 steps have passed
    det.reset((0.0, 0.0))
    flags = [det.update((0.01 * (i % 2), 0.0)) for i in range(1, 12)]
    assert flags == [False] * 9 + [True, True]
    # a drone that leaves the disc late in the window is not stalled
    det.reset((0.0, 0.0))
    for _ in range(9):
        det.update((0.0, 0.0))
    assert not det.update((2.5, 0.0))


@pytest.mark.parametrize("bad", [{"window_steps": 0}, {"radius_m": 0.0}, {"radius_m": float("nan")}])
def test_bad_stall_config_is_a_clear_error(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="StallConfig"):
        StallConfig(**bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="stall_steps"):
        TrainConfig(stall_steps=-1)


def test_wrapper_ends_a_circling_episode_but_not_a_straight_one() -> None:
    env = StallTermination(UavOAEnv("Train-01", EnvConfig(max_episode_steps=200)), StallConfig(30, 2.0))
    try:
        _, info = env.reset(seed=3)
        assert info["stall"] is False
        steps = 0
        terminated = truncated = False
        while not (terminated or truncated) and steps < 200:
            _, reward, terminated, truncated, info = env.step(int(Action.LEFT))
            steps += 1
        assert terminated and info["stall"] and not info["collision"] and not truncated
        assert steps == 30  # exactly when 30 steps stayed in the disc
        assert 0.0 < float(reward) <= 1.0  # the paper's reward of a turn, untouched
        # going straight down the wide hallway: no stall (it flies until the hallway ends or the limit)
        env.reset(seed=3)
        for _ in range(60):
            _, _, terminated, truncated, info = env.step(int(Action.STRAIGHT))
            assert not info["stall"]
            if terminated or truncated:
                break
    finally:
        env.close()


def stage_config(**changes: object) -> TrainConfig:
    cfg = TrainConfig(
        algo="dqn", seed=0, total_env_steps=200, learning_starts=64, train_frequency=8, batch_size=8,
        seq_targets=4, epsilon_decay_steps=150, max_episode_steps=80, replay_capacity=1000, target_sync_every=10,
        curriculum=("Train-01", "Train-02"), world_min_env_steps=50, world_max_env_steps=150, eval_every=0,
        checkpoint_every=100, keep_checkpoints=5, progress=False, device="cpu",
    )
    return dataclasses.replace(cfg, **changes)  # type: ignore[arg-type]


def test_a_stall_stage_starts_from_another_runs_checkpoint(tmp_path: Path) -> None:
    base = tmp_path / "base"
    train(stage_config(), base)
    base_ckpts = [p.name for p in checkpoint_dirs(base)]
    stage = tmp_path / "stage"
    res = train(stage_config(total_env_steps=400, stall_steps=20), stage, init_from=base)
    assert res.env_steps >= 400
    assert [p.name for p in checkpoint_dirs(base)] == base_ckpts  # the source run is left as it was
    rows = read_log(stage / "log.jsonl")
    init = next(r for r in rows if r["kind"] == "init")
    assert init["changes"]["stall_steps"] == [0, 20] and init["changes"]["total_env_steps"] == [200, 400]
    assert init["from"].endswith(checkpoint_dirs(base)[-1].name)
    before = [r for r in rows[: rows.index(init)] if r["kind"] == "episode"]
    assert before and before == [r for r in read_log(base / "log.jsonl") if r["kind"] == "episode"]
    after = [r for r in rows[rows.index(init) + 1 :] if r["kind"] == "episode"]
    assert after and all("stall" in r for r in after)
    assert after[0]["episode"] == before[-1]["episode"] + 1
    saved = load_checkpoint(checkpoint_dirs(stage)[-1])["train_config"]
    assert saved["stall_steps"] == 20
    # the stage resumes as any run; a change outside the allowed ones is refused, naming it
    with pytest.raises(CheckpointError, match="learning_rate"):
        train(stage_config(learning_rate=3e-4), tmp_path / "other", init_from=base)
    with pytest.raises(CheckpointError, match="neither a checkpoint folder"):
        train(stage_config(), tmp_path / "x", init_from=tmp_path / "nothing")
