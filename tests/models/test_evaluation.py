"""uav-oa eval: the JSON contract, tables, resume from shards, network and baseline policies."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from models.control.networks import make_network
from models.control.trainer import export_policy
from uav_oa.cli import main


def test_eval_contract_and_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    torch.manual_seed(0)
    ckpt = tmp_path / "dqn.pt"
    export_policy(make_network("dqn"), ckpt)  # untrained weights: the format, not the skill, is tested
    out = tmp_path / "results"
    argv = ["eval", "--policy", "straight", "random", "dqn", "--world", "Env-5", "Env-6", "--episodes", "3",
            "--seed", "7", "--checkpoint", f"dqn={ckpt}", "--out", str(out), "--no-progress", "--json",
            "--energy-episodes", "1", "--max-steps", "150"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    table = result["steps_until_collision"]
    assert set(table) == {"straight", "random", "dqn"}
    for policy in table:
        assert set(table[policy]) == {"Env-5", "Env-6"}
        for cell in table[policy].values():
            assert cell["episodes"] == 3 and cell["mean"] > 0 and cell["std"] >= 0 and "truncated" in cell
            assert cell["distance_m"] > 0 and 0 < cell["reach_m"] <= cell["distance_m"] + 1e-6
            assert 0 <= cell["straight_fraction"] <= 1
    assert all(c["straight_fraction"] == 1.0 for c in table["straight"].values())
    assert set(result["energy_wh_per_m"]) == {"straight", "random", "dqn"}
    assert set(result["wobble_count"]) == {"straight", "random", "dqn"}
    assert result["seed"] == 7
    # --max-steps 150, 3 episodes, seed 7 are not the paper's: the names say so, control_eval.json is left alone
    stem = "_max150_n3_seed7"
    for name in (f"control_eval{stem}.json", f"control_eval{stem}.md", f"control_eval{stem}.csv",
                 f"steps_until_collision{stem}.png", f"hallway_paths{stem}.png"):
        assert (out / name).exists(), name
    assert not (out / "control_eval.json").exists()
    assert "| straight |" in (out / f"control_eval{stem}.md").read_text()
    assert "How they flew" in (out / f"control_eval{stem}.md").read_text()
    # resume: finished shards are read back, not flown again
    shards = sorted((out / "shards").rglob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in shards]
    assert main(argv) == 0
    again = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert again == result
    assert [p.stat().st_mtime_ns for p in shards] == stamps
    # retrained weights at the same path: the dqn shards are stale and flown again, the baselines' are not
    torch.manual_seed(1)
    export_policy(make_network("dqn"), ckpt)
    assert main(argv) == 0
    capsys.readouterr()
    redone = {p.name for p, t in zip(shards, stamps, strict=True) if p.stat().st_mtime_ns != t}
    assert redone == {"dqn__Env-5.json", "dqn__Env-6.json", "dqn__Hallway-energy.json"}
    fp = json.loads((shards[0].parent / "dqn__Env-5.json").read_text())["fingerprint"]
    assert fp["weights"] and fp["depth_weights"] is None


def test_baseline_shards_do_not_depend_on_any_weights() -> None:
    """Straight and random never read their observation: new depth weights must not re-fly them."""
    from models.evaluation.run import EvalConfig, fingerprint

    predicted = EvalConfig(predicted_depth=True)
    for policy in ("straight", "random"):
        assert fingerprint(policy, predicted) == {"weights": None, "depth_weights": None}
    network = fingerprint("darqn", predicted)
    assert network["weights"] and network["depth_weights"]  # both shipped files hashed
    assert fingerprint("darqn", EvalConfig())["depth_weights"] is None


def test_a_candidate_depth_network_flies_and_is_fingerprinted(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    """--depth-checkpoint: the predicted-depth evaluation flies the given depth network, not the shipped one."""
    import hashlib

    import torch

    from models.depth.checkpoint import generator_checkpoint
    from models.depth.networks import GeneratorConfig, UNetGenerator

    cand = tmp_path / "candidate.pt"
    torch.save(generator_checkpoint(UNetGenerator(GeneratorConfig(input_size=32, base_filters=4))), cand)
    base = ["eval", "--policy", "darqn", "--world", "Env-1", "--episodes", "1", "--no-energy", "--no-progress",
            "--max-steps", "5", "--out", str(tmp_path / "out"), "--predicted-depth"]
    assert main([*base, "--depth-checkpoint", str(cand)]) == 0
    capsys.readouterr()
    shard = json.loads((tmp_path / "out/shards/predicted-seed0-n1-max5/darqn__Env-1.json").read_text())
    assert shard["fingerprint"]["depth_weights"] == hashlib.sha256(cand.read_bytes()).hexdigest()[:16]
    assert len(shard["steps"]) == 1 and shard["steps"][0] <= 5
    cand.write_bytes(b"not a checkpoint")  # a broken candidate fails before anything flies, naming the file
    assert main([*base, "--depth-checkpoint", str(cand)]) == 2
    assert "candidate.pt" in capsys.readouterr().err
    assert main(["eval", "--policy", "straight", "--depth-checkpoint", str(cand)]) == 2  # needs --predicted-depth
    assert "--predicted-depth" in capsys.readouterr().err


def test_same_seed_same_figures(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    figs = []
    for k in range(2):
        argv = ["eval", "--policy", "random", "--world", "Env-6", "--episodes", "3", "--seed", "3", "--no-energy",
                "--out", str(tmp_path / f"r{k}"), "--no-progress", "--json", "--max-steps", "150"]
        assert main(argv) == 0
        figs.append(json.loads(capsys.readouterr().out.strip().splitlines()[-1])["steps_until_collision"])
    assert figs[0] == figs[1]


def test_missing_weights_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["eval", "--policy", "darqn", "--world", "Env-1", "--episodes", "1", "--no-energy",
               "--checkpoint", f"darqn={tmp_path / 'nope.pt'}", "--out", str(tmp_path)])
    assert rc == 2
    assert "nope.pt" in capsys.readouterr().err


def test_variants_never_overwrite_the_papers_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    base = ["eval", "--policy", "straight", "--world", "Env-1", "--episodes", "1", "--no-energy", "--no-progress",
            "--out", str(tmp_path), "--json"]
    assert main([*base, "--predicted-depth", "--max-steps", "8"]) == 0
    predicted = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert predicted["depth"] == "predicted" and predicted["max_episode_steps"] == 8 and not predicted["noise"]
    assert predicted["steps_until_collision"]["straight"]["Env-1"]["mean"] <= 8
    assert main([*base, "--clean", "--max-steps", "8"]) == 0
    capsys.readouterr()
    names = {p.name for p in tmp_path.iterdir()}
    assert {"control_eval_predicted_max8_n1.json", "control_eval_clean_max8_n1.json"} <= names
    assert "control_eval.json" not in names


def test_output_names_carry_the_episode_count_and_seed() -> None:
    from models.evaluation.run import EvalConfig, output_suffix

    assert output_suffix(EvalConfig()) == ""  # the paper's table: results/control_eval.json
    assert output_suffix(EvalConfig(episodes=20, seed=1)) == "_n20_seed1"  # a reproduction keeps apart
    assert output_suffix(EvalConfig(max_episode_steps=300, episodes=10)) != output_suffix(
        EvalConfig(max_episode_steps=300, episodes=30))


def test_circled_episodes_are_those_that_lasted_without_leaving_the_start() -> None:
    from models.evaluation.results import CIRCLE_REACH_M, circled_episodes

    steps = [1000, 1000, 1000, 120, 40]
    reach = [1.2, CIRCLE_REACH_M, 14.0, 0.8, 2.0]  # circled; left the disc; flew; crashed early (twice)
    assert circled_episodes(steps, reach, 1000) == 1
    assert circled_episodes(steps, reach, 100) == 2  # a shorter limit: the early crash at 120 lasted it
    with pytest.raises(ValueError):
        circled_episodes(steps, reach[:-1], 1000)


@pytest.mark.parametrize("bad", ["world", "checkpoint"])
def test_bad_world_or_checkpoint_fails_before_any_shard_is_flown(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], bad: str
) -> None:
    """A typo in the last world or checkpoint must not cost the hours of the shards before it."""
    worlds = ["Env-6", "Env-9"] if bad == "world" else ["Env-6"]
    ckpt = tmp_path / ("nope.pt" if bad == "checkpoint" else "dqn.pt")
    if bad == "world":
        export_policy(make_network("dqn"), ckpt)
    rc = main(["eval", "--policy", "straight", "dqn", "--world", *worlds, "--episodes", "1", "--no-energy",
               "--checkpoint", f"dqn={ckpt}", "--out", str(tmp_path / "out"), "--no-progress"])
    assert rc == 2
    err = capsys.readouterr().err
    assert ("Env-9" if bad == "world" else "nope.pt") in err
    assert "eval: straight in" not in err
    assert not (tmp_path / "out").exists()


def test_each_base_seed_flies_its_own_start_poses() -> None:
    """Episode seeds of two base seeds never meet (with ``seed + i``, seed 1's 20 episodes were 20 of seed 0's
    200, so a "reproduction with another seed" re-flew the table's own starts); seed 0 keeps 0, 1, 2, ..."""
    from sim.episodes import EPISODE_SEED_STRIDE, evaluation_episode_seed

    assert [evaluation_episode_seed(0, i) for i in range(5)] == [0, 1, 2, 3, 4]  # the shipped table's episodes
    table = {evaluation_episode_seed(0, i) for i in range(200)}
    for s in (1, 2, 7):
        assert table.isdisjoint(evaluation_episode_seed(s, i) for i in range(200))
    seed1 = {evaluation_episode_seed(1, i) for i in range(20)}
    assert seed1.isdisjoint(evaluation_episode_seed(2, i) for i in range(20))
    for seed, index in ((-1, 0), (0, -1), (0, EPISODE_SEED_STRIDE)):
        with pytest.raises(ValueError):
            evaluation_episode_seed(seed, index)


@pytest.mark.parametrize("seed", [0, 4])
def test_shards_flown_under_the_old_episode_seeds_are_flown_again(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], seed: int
) -> None:
    """A shard without ``first_episode_seed`` was flown from ``seed + i``: still right for seed 0, stale for others."""
    argv = ["eval", "--policy", "straight", "--world", "Env-5", "--episodes", "2", "--seed", str(seed), "--no-energy",
            "--out", str(tmp_path), "--no-progress", "--max-steps", "20"]
    assert main(argv) == 0
    (shard_path,) = (tmp_path / "shards").rglob("straight__Env-5.json")
    shard = json.loads(shard_path.read_text())
    assert shard["first_episode_seed"] == seed * 1_000_000
    del shard["first_episode_seed"]  # as written before the key existed
    shard_path.write_text(json.dumps(shard))
    capsys.readouterr()
    assert main(argv) == 0
    err = capsys.readouterr().err
    flown_again = "first_episode_seed" in json.loads(shard_path.read_text())
    assert flown_again == (seed != 0)
    assert ("other start poses" in err) == (seed != 0)


def test_a_negative_seed_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["eval", "--policy", "straight", "--world", "Env-5", "--episodes", "1", "--seed", "-1", "--no-energy",
               "--out", str(tmp_path / "out")])
    assert rc == 2
    assert "--seed" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
