"""uav-oa eval --seeds: the aggregation by hand, where each seed's weights come from, and a real small run."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path
from typing import Any

import pytest
import torch

from models.control.checkpoints import checkpoint_dirs
from models.control.networks import DQNConfig, EncoderConfig
from models.control.trainer import TrainConfig, train
from models.evaluation.across_seeds import across_seeds, flies, standard_error, with_flies
from models.evaluation.results import EvalSummary, Flies, StepsCell, StepsShard
from models.evaluation.seeds import (
    check_seeds,
    parse_seed_runs,
    resolve_weights,
    run_folder,
    seeds_stem,
    weights_problem,
)
from uav_oa.cli import main

torch.set_num_threads(1)


# ---- the aggregation (pure) ------------------------------------------------------------------------------
def test_standard_error_by_hand() -> None:
    assert standard_error([]) is None and standard_error([5.0]) is None  # one seed says nothing of the spread
    assert standard_error([2.0, 4.0, 9.0]) == pytest.approx(math.sqrt(26 / 2 / 3))  # mean 5: 9 + 1 + 16
    assert standard_error([3.0, 3.0]) == 0.0
    assert standard_error([10.0, 20.0]) == pytest.approx(5.0)  # two seeds: half their difference


def test_flies_counts_the_circled_episodes_apart() -> None:
    steps = [1000, 1000, 400, 1000]
    reach = [1.0, 5.0, 2.0, 2.9]  # circled; flew the whole episode; crashed near the start; circled
    assert flies(steps, reach, 1000) == Flies(mean=700.0, episodes=2, circled=2)
    assert flies([1000, 1000], [0.5, 1.0], 1000) == Flies(mean=None, episodes=0, circled=2)
    assert flies([300], [0.5], 300).circled == 1  # the step limit is the evaluation's, not the paper's
    with pytest.raises(ValueError):
        flies([1000], [1.0, 2.0], 1000)


def _summary(cells: dict[str, dict[str, tuple[float, int, float | None]]], energy: dict[str, float | None],
             seed: int = 0) -> EvalSummary:
    """A per-seed summary: policy -> world -> (mean, circled, flies mean)."""
    table = {p: {w: StepsCell(mean=m, std=1.0, episodes=10, truncated=0, circled=c, flies=Flies(f, 10 - c, c))
                 for w, (m, c, f) in row.items()} for p, row in cells.items()}
    return EvalSummary(table, energy, dict.fromkeys(energy, 0.0), seed=seed, noise=True, depth="noisy",
                       episodes=10, max_episode_steps=1000)


def test_across_seeds_by_hand() -> None:
    per_seed = {
        0: _summary({"random": {"Env-1": (100, 0, 100)}, "dqn": {"Env-1": (900, 8, 500.0)}},
                    {"random": None, "dqn": 0.05}),
        1: _summary({"random": {"Env-1": (100, 0, 100)}, "dqn": {"Env-1": (500, 10, None)}},
                    {"random": None, "dqn": None}),
        2: _summary({"random": {"Env-1": (100, 0, 100)}, "dqn": {"Env-1": (700, 0, 700.0)}},
                    {"random": None, "dqn": 0.07}),
    }
    table = across_seeds(per_seed)
    assert table.steps_until_collision["dqn"]["Env-1"].steps.seeds == 3
    out = table.as_dict()  # the JSON of control_eval_seeds.json
    dqn = out["steps_until_collision"]["dqn"]["Env-1"]
    assert dqn["per_seed"] == {"0": 900, "1": 500, "2": 700}
    assert dqn["mean"] == pytest.approx(700) and dqn["seeds"] == 3 and dqn["episodes"] == 10
    assert dqn["se"] == pytest.approx(math.sqrt((200**2 + 200**2) / 2 / 3))  # 115.5
    # seed 1 circled in every episode: no "flies" mean, left out of the mean and the standard error
    assert dqn["flies"]["per_seed"] == {"0": 500.0, "1": None, "2": 700.0}
    assert dqn["flies"]["mean"] == pytest.approx(600) and dqn["flies"]["seeds"] == 2
    assert dqn["flies"]["se"] == pytest.approx(100)
    assert dqn["circled"] == {"mean": pytest.approx(6.0), "per_seed": {"0": 8, "1": 10, "2": 0}}
    assert out["steps_until_collision"]["random"]["Env-1"]["se"] == 0.0  # the same figures for every seed
    e = out["energy_wh_per_m"]["dqn"]
    assert e["per_seed"] == {"0": 0.05, "1": None, "2": 0.07}  # seed 1 never reached the hallway goal
    assert e["mean"] == pytest.approx(0.06) and e["seeds"] == 2 and e["se"] == pytest.approx(0.01)
    assert out["energy_wh_per_m"]["random"] == {"mean": None, "se": None, "seeds": 0,
                                                "per_seed": {"0": None, "1": None, "2": None}}
    single = across_seeds({3: per_seed[0]}).as_dict()
    assert single["steps_until_collision"]["dqn"]["Env-1"]["se"] is None  # one seed: no spread


def test_with_flies_reads_the_shards_episodes() -> None:
    summary = _summary({"dqn": {"Env-1": (800, 1, None)}}, {})
    shard = StepsShard("dqn", "Env-1", steps=[1000, 600, 1000], collided=[False, True, False], distance_m=None,
                       reach_m=[1.0, 9.0, 12.0], straight_fraction=None, seed=0, first_episode_seed=0, noise=True,
                       fingerprint=None)
    cell = with_flies(summary, [shard]).steps_until_collision["dqn"]["Env-1"]
    assert cell.flies == Flies(mean=800.0, episodes=2, circled=1)
    assert cell.as_dict()["flies"] == {"mean": 800.0, "episodes": 2}
    assert summary.steps_until_collision["dqn"]["Env-1"].flies == Flies(None, 9, 1)  # the input is left alone


# ---- options and weights (pure) ----------------------------------------------------------------------
def test_seed_options() -> None:
    assert seeds_stem((0, 1, 2)) == "control_eval_seeds"
    assert seeds_stem((1, 2)) == "control_eval_seeds1-2"  # a partial set never overwrites the three-seed table
    assert run_folder(Path("runs/control"), "darqn", 2) == Path("runs/control/darqn-seed2-stall50")
    assert check_seeds([0, 1, 2]) == (0, 1, 2)
    for bad in ([0, 0], [-1]):
        with pytest.raises(ValueError, match="--seeds"):
            check_seeds(bad)
    given = parse_seed_runs(["darqn:1=a/run", "dqn:2=b.pt"], ("dqn", "darqn"), (0, 1, 2))
    assert given == {("darqn", 1): Path("a/run"), ("dqn", 2): Path("b.pt")}
    for bad, why in (("darqn=a", "ALGO:SEED=PATH"), ("darqn:x=a", "ALGO:SEED=PATH"), ("drqn:1=a", "not one of"),
                     ("darqn:7=a", "not in --seeds")):
        with pytest.raises(ValueError, match=why):
            parse_seed_runs([bad], ("dqn", "darqn"), (0, 1, 2))
    with pytest.raises(ValueError, match="twice"):
        parse_seed_runs(["dqn:1=a", "dqn:1=b"], ("dqn",), (1,))


def test_weights_problems() -> None:
    ok = {"algo": "dqn", "seed": 1, "env_steps": 200_047, "budget": 200_000}
    assert weights_problem("dqn", 1, ok, require_finished=True) is None
    assert "'dqn' network, not 'd3qn'" in str(weights_problem("d3qn", 1, ok, require_finished=True))
    assert "seed 1, not 2" in str(weights_problem("dqn", 2, ok, require_finished=True))
    early = {**ok, "env_steps": 40_077}
    assert "40,077 of its 200,000" in str(weights_problem("dqn", 1, early, require_finished=True))
    assert weights_problem("dqn", 1, early, require_finished=False) is None  # named with --seed-run: as given
    assert weights_problem("dqn", 1, {"algo": "dqn", "seed": None, "env_steps": None, "budget": None}, True) is None


# ---- a real small run --------------------------------------------------------------------------------------
def _tiny(seed: int) -> TrainConfig:
    """200 env steps of a DQN with a one-layer encoder: seconds, and a real run folder (log, checkpoints)."""
    return TrainConfig(
        algo="dqn", network=DQNConfig(encoder=EncoderConfig(obs_size=84, conv_layers=((4, 8, 4),), feature_dim=16)),
        seed=seed, total_env_steps=200, learning_starts=32, train_frequency=8, batch_size=8, seq_targets=4,
        epsilon_decay_steps=100, max_episode_steps=60, replay_capacity=500, target_sync_every=10,
        curriculum=("Train-01",), world_min_env_steps=50, world_max_env_steps=150, eval_every=100, eval_episodes=1,
        eval_worlds=("Train-01",), checkpoint_every=100, keep_checkpoints=5, progress=False, device="cpu")


@pytest.fixture(scope="module")
def runs_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("runs")
    for seed in (1, 2):
        train(_tiny(seed), run_folder(root, "dqn", seed))
    return root


def _last_json(capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    out: dict[str, Any] = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    return out


SMALL = ["--policy", "straight", "dqn", "--world", "Env-6", "--episodes", "2", "--max-steps", "50",
         "--energy-episodes", "1", "--no-progress", "--json"]


def test_eval_seeds_matches_each_seeds_own_evaluation(runs_root: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "results"
    argv = ["eval", "--seeds", "0", "1", "2", "--runs-root", str(runs_root), "--out", str(out), *SMALL]
    assert main(argv) == 0
    result = _last_json(capsys)
    stem = "control_eval_seeds_max50_n2"
    for ext in ("json", "md", "csv", "png"):
        assert (out / f"{stem}.{ext}").stat().st_size > 0, ext
    assert json.loads((out / f"{stem}.json").read_text()) == result
    assert result["training_seeds"] == [0, 1, 2] and result["baselines_flown_once"] == ["straight"]
    origins = {s: w["origin"] for s, w in result["weights"]["dqn"].items()}
    assert origins == {"0": "shipped", "1": "run", "2": "run"}  # models/weights/dqn.pt records seed 0

    # each seed's means are what a plain evaluation of that seed's weights gives
    singles = {"0": [], "1": ["--checkpoint", f"dqn={checkpoint_dirs(run_folder(runs_root, 'dqn', 1))[-1]}/state.pt"],
               "2": ["--checkpoint", f"dqn={checkpoint_dirs(run_folder(runs_root, 'dqn', 2))[-1]}/state.pt"]}
    for seed, extra in singles.items():
        assert main(["eval", "--out", str(tmp_path / f"single{seed}"), *SMALL, *extra]) == 0
        single = _last_json(capsys)
        for policy, row in single["steps_until_collision"].items():
            for world, cell in row.items():
                assert result["steps_until_collision"][policy][world]["per_seed"][seed] == cell["mean"]
                assert result["per_seed"][seed]["steps_until_collision"][policy][world]["circled"] == cell["circled"]
        assert result["energy_wh_per_m"]["dqn"]["per_seed"][seed] == single["energy_wh_per_m"]["dqn"]
    for world, cell in result["steps_until_collision"]["dqn"].items():
        means = [cell["per_seed"][s] for s in ("0", "1", "2")]
        mean = sum(means) / 3
        assert cell["mean"] == pytest.approx(mean), world
        assert cell["se"] == pytest.approx(math.sqrt(sum((m - mean) ** 2 for m in means) / 2 / 3)), world
        assert result["steps_until_collision"]["straight"][world]["se"] == 0.0
    csv = (out / f"{stem}.csv").read_text().splitlines()
    assert csv[0] == "policy,world,seed,mean,se,flies_mean,flies_se,circled,episodes"
    assert sum(row.startswith("dqn,Env-6,") for row in csv) == 4  # seeds 0, 1, 2 and all
    assert "| dqn |" in (out / f"{stem}.md").read_text()

    # a second run flies nothing: every shard is read back (the shipped seed's from the plain evaluation's folder)
    shards = sorted((out / "shards").rglob("*.json"))
    assert {p.parent.name for p in shards} == {"noisy-seed0-n2-max50", "noisy-seed0-n2-max50-weights-seed1",
                                                "noisy-seed0-n2-max50-weights-seed2"}
    stamps = [p.stat().st_mtime_ns for p in shards]
    assert main(argv) == 0
    assert _last_json(capsys) == result
    assert [p.stat().st_mtime_ns for p in shards] == stamps


def test_a_missing_or_unfinished_run_is_refused_in_one_line(runs_root: Path, tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    base = ["eval", "--runs-root", str(runs_root), "--out", str(out), *SMALL]
    assert main([*base, "--seeds", "1", "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dqn seed 3: no run at" in err[0] and "--seed-run dqn:3=PATH" in err[0]
    assert main([*base, "--seeds", "3", "5"]) == 2
    assert "<algo>-seed<S>-stall50 for dqn seed 3, dqn seed 5 (train them" in capsys.readouterr().err
    early = tmp_path / "early"
    shutil.copytree(run_folder(runs_root, "dqn", 1), run_folder(early, "dqn", 1))
    shutil.rmtree(checkpoint_dirs(run_folder(early, "dqn", 1))[-1])  # as if it were still training
    assert main(["eval", "--runs-root", str(early), "--out", str(out), *SMALL, "--seeds", "1"]) == 2
    assert "still training" in capsys.readouterr().err
    # named with --seed-run, weights are taken as given, but never another seed's
    assert main([*base, "--seeds", "4", "--seed-run", f"dqn:4={run_folder(runs_root, 'dqn', 1)}"]) == 2
    assert "trained with seed 1, not 4" in capsys.readouterr().err
    assert not out.exists()  # refused before anything flew
    assert main([*base, "--seeds", "1", "--checkpoint", "dqn=x.pt"]) == 2
    assert "--seed-run" in capsys.readouterr().err
    assert main([*base, "--seed-run", "dqn:1=x"]) == 2
    assert "needs --seeds" in capsys.readouterr().err


def test_resolve_weights_prefers_seed_run_then_shipped_then_the_runs(runs_root: Path) -> None:
    given = {("dqn", 2): run_folder(runs_root, "dqn", 2) / "checkpoints"}
    with pytest.raises(ValueError, match="holds no checkpoint"):
        resolve_weights(("dqn",), (2,), runs_root, given)
    newest = checkpoint_dirs(run_folder(runs_root, "dqn", 2))[-1]
    found = resolve_weights(("dqn",), (0, 1, 2), runs_root, {("dqn", 2): newest})
    assert [found["dqn"][s].origin for s in (0, 1, 2)] == ["shipped", "run", "given"]
    assert found["dqn"][2].file == newest / "state.pt"
    assert (found["dqn"][1].env_steps or 0) >= _tiny(1).total_env_steps  # a finished run
    assert dataclasses.asdict(found["dqn"][0])["file"].name == "dqn.pt"
