"""uav-oa control pick-seed: the rule of docs/training.md, each seed's weights flown in the training worlds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from models.control.checkpoints import export_policy, load_policy
from models.control.networks import make_network
from models.control.train_config import TRAIN_WORLDS, TrainConfig
from models.evaluation.pick_seed import EPISODES_PER_WORLD, as_shipped, best_seed, pick_config, score_weights
from models.evaluation.seeds import SeedWeights
from uav_oa.cli import main


def _policy(path: Path, algo: str, seed: int, init: int) -> Path:
    """A network of random weights (``init``) saved as a policy file that records training ``seed``."""
    torch.manual_seed(init)
    export_policy(make_network(algo), path, extra={"seed": seed, "env_steps": 200_000})
    return path


def test_the_best_seed_ships_and_a_tie_goes_to_the_lower_seed() -> None:
    assert best_seed({0: 300.0, 1: 352.5, 2: 120.0}) == 1
    assert best_seed({2: 300.0, 1: 300.0, 0: 10.0}) == 1
    with pytest.raises(ValueError, match="no seed"):
        best_seed({})


def test_a_checkpoint_ships_through_control_ship_and_a_policy_file_as_it_is() -> None:
    from models.evaluation.pick_seed import SeedPick, SeedScore

    def pick(file: str, origin: str) -> SeedPick:
        w = SeedWeights("drqn", 1, Path(file), origin, 200_000)
        return SeedPick("drqn", 1, {1: SeedScore(w, 1.0, {}, 1, 0.0)})

    ckpt = "runs/control/drqn-seed1-stall50/checkpoints/step_0000200100/state.pt"
    assert pick(ckpt, "run").ship_command() == f"uav-oa control ship {ckpt} --algo drqn"
    assert pick("ship/seed1/drqn.pt", "given").ship_command() == "cp ship/seed1/drqn.pt models/weights/drqn.pt"
    assert pick("models/weights/drqn.pt", "shipped").ship_command() is None


def test_the_rule_is_the_trainers_evaluation_over_every_training_world() -> None:
    cfg, trainer = pick_config(), TrainConfig()
    assert cfg.eval_worlds == TRAIN_WORLDS and len(TRAIN_WORLDS) == 12
    assert cfg.eval_episodes == EPISODES_PER_WORLD == 10
    assert (cfg.eval_seed, cfg.depth_noise, cfg.max_episode_steps) == (trainer.eval_seed, True, 1000)
    assert pick_config(2, 30).max_episode_steps == 30


def test_weights_are_flown_as_they_ship(tmp_path: Path) -> None:
    torch.manual_seed(3)
    net = make_network("darqn")
    export_policy(net, tmp_path / "half.pt", half=True)
    shipped = load_policy(tmp_path / "half.pt").state_dict()
    rounded = as_shipped(net).state_dict()
    assert all(torch.equal(shipped[k], rounded[k]) for k in shipped)
    assert any(not torch.equal(v, v.half().float()) for v in make_network("darqn").state_dict().values())


def test_a_seed_is_scored_by_real_episodes_in_every_training_world(tmp_path: Path) -> None:
    file = _policy(tmp_path / "dqn.pt", "dqn", 1, init=0)
    weights = SeedWeights("dqn", 1, file, "given", 200_000)
    cfg = pick_config(episodes=2, max_steps=12)
    score = score_weights(weights, cfg)
    assert score.episodes == 24 and sorted(score.worlds) == sorted(TRAIN_WORLDS)
    assert 1 <= score.mean <= 12 and score.mean == pytest.approx(sum(score.worlds.values()) / 12)
    assert score_weights(weights, cfg).mean == score.mean  # fixed starts: the same episodes each time


def test_pick_seed_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    files = {s: _policy(tmp_path / f"dqn-{s}.pt", "dqn", s, init=10 + s) for s in (0, 1)}
    common = ["control", "pick-seed", "--policy", "dqn", "--seeds", "0", "1", "--episodes", "1", "--max-steps", "12",
              *(f"--seed-run=dqn:{s}={f}" for s, f in files.items())]
    assert main([*common, "--json"]) == 0
    captured = capsys.readouterr()
    picked = json.loads(captured.out.strip().splitlines()[-1])["dqn"]
    scores = {int(s): v for s, v in picked["scores"].items()}
    assert sorted(scores) == [0, 1] and picked["seed"] == best_seed(scores)
    assert picked["path"] == str(files[picked["seed"]]) and picked["origin"] == "given"
    assert picked["ship"] == f"cp {files[picked['seed']]} models/weights/dqn.pt"  # a policy file ships as it is
    assert picked["episodes_per_world"] == 1 and picked["max_episode_steps"] == 12
    assert sorted(picked["worlds"]["0"]) == sorted(TRAIN_WORLDS)
    assert captured.err.count("pick-seed: dqn seed") == 2  # progress, one line a seed
    assert main([*common, "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert f"dqn: seed {picked['seed']} ships" in captured.out and "over 12 episodes" in captured.out
    assert "is not the rule's setting (10 at 1000)" in captured.err
    # a seed without weights is refused before anything flies, in one line
    assert main(["control", "pick-seed", "--policy", "dqn", "--seeds", "0", "7", "--runs-root",
                 str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dqn seed 7" in err[0], err
