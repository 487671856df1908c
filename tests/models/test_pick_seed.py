"""uav-oa control pick-seed: the rule of docs/training.md on synthetic training logs."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

from models.control.pick_seed import LAST_EVALUATIONS, evaluations, pick_seeds, read_run
from uav_oa.cli import main


def _rows(algo: str, seed: int, evals: Sequence[float], stage_two_from: int | None = 100_000,
          budget: int = 200_000) -> list[dict[str, Any]]:
    """A two-stage run's log as the trainer writes it: stage 1's config row (budget 100k) copied into the stall
    stage's folder, an ``init`` row raising the budget, then ``eval`` rows every 10k steps and other rows."""
    first = 100_000 if stage_two_from is not None else budget
    rows: list[dict[str, Any]] = [{"kind": "config", "env_step": 0, "algo": algo,
                                   "config": {"algo": algo, "seed": seed, "total_env_steps": first,
                                              "eval_every": 10_000}}]
    for k, mean in enumerate(evals, start=1):
        step = 10_000 * k
        if stage_two_from is not None and step - 10_000 < stage_two_from <= step:
            rows.append({"kind": "init", "env_step": stage_two_from, "from": "x",
                         "changes": {"total_env_steps": [100_000, budget], "stall_steps": [0, 50]}})
        rows.append({"kind": "episode", "env_step": step - 3, "steps": 999})  # never read: training episodes
        rows.append({"kind": "eval", "env_step": step, "worlds": {}, "mean_steps": mean})
    return rows


def _write_run(root: Path, algo: str, seed: int, evals: Sequence[float], **kw: Any) -> Path:
    run = root / f"{algo}-seed{seed}-stall50"
    run.mkdir(parents=True)
    (run / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _rows(algo, seed, evals, **kw)))
    return run


def test_the_rule_by_hand() -> None:
    base = [100.0] * 15
    runs = [evaluations(_rows("darqn", 0, [*base, 200, 700, 212, 300, 400]), "s0"),  # last 5: mean 362.4
            evaluations(_rows("darqn", 1, [*base, 500, 500, 100, 200, 460]), "s1"),  # 352.0
            evaluations(_rows("darqn", 2, [900.0] * 15 + [100] * 5), "s2")]  # best early, worst at the end
    pick = pick_seeds(runs)["darqn"]
    assert pick.seed == 0 and pick.run == "s0"
    assert pick.scores == {0: pytest.approx(362.4), 1: pytest.approx(352.0), 2: pytest.approx(100.0)}
    assert pick.env_steps == (160_000, 170_000, 180_000, 190_000, 200_000)
    assert pick.as_dict()["ship"] == "uav-oa control ship s0 --algo darqn"
    assert pick_seeds(runs, last=1)["darqn"].seed == 1  # a different window is a different rule: fixed at 5
    assert LAST_EVALUATIONS == 5


def test_ties_go_to_the_lower_seed_and_networks_are_picked_apart() -> None:
    runs = [evaluations(_rows("dqn", 2, [300.0] * 20), "a"), evaluations(_rows("dqn", 1, [300.0] * 20), "b"),
            evaluations(_rows("drqn", 0, [50.0] * 20), "c")]
    picks = pick_seeds(runs)
    assert (picks["dqn"].seed, picks["drqn"].seed) == (1, 0)


def test_the_budget_comes_from_the_stage_that_raised_it() -> None:
    run = evaluations(_rows("d3qn", 1, [1.0] * 20), "r")
    assert run.budget == 200_000 and run.env_steps[-1] == 200_000 and run.seed == 1 and run.algo == "d3qn"
    one_stage = evaluations(_rows("d3qn", 1, [1.0] * 10, stage_two_from=None, budget=100_000), "r")
    assert one_stage.budget == 100_000


@pytest.mark.parametrize(("runs", "why"), [
    ([("dqn", 1, 20), ("dqn", 2, 4)], "has 4 training-world evaluations"),
    ([("dqn", 1, 20), ("dqn", 2, 14)], "last evaluated at 140,000 of its 200,000 env steps"),
    ([("dqn", 1, 20), ("dqn", 1, 20)], "dqn seed 1 is in two runs"),
])
def test_refusals(runs: list[tuple[str, int, int]], why: str) -> None:
    with pytest.raises(ValueError, match=why):
        pick_seeds([evaluations(_rows(a, s, [1.0] * n), f"{a}{s}") for a, s, n in runs])


def test_runs_evaluated_at_other_steps_are_not_compared() -> None:
    short = evaluations(_rows("dqn", 1, [1.0] * 10, stage_two_from=None, budget=100_000), "short")
    full = evaluations(_rows("dqn", 2, [1.0] * 20), "full")
    with pytest.raises(ValueError, match="different env steps"):
        pick_seeds([short, full])
    with pytest.raises(ValueError, match="no config row"):
        evaluations([{"kind": "eval", "env_step": 1, "mean_steps": 1.0}], "r")


def test_pick_seed_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    runs = [_write_run(tmp_path, "darqn", 0, [100.0] * 20), _write_run(tmp_path, "darqn", 1, [100.0] * 15 + [300] * 5),
            _write_run(tmp_path, "dqn", 0, [10.0] * 20)]
    with (runs[0] / "log.jsonl").open("a") as f:
        f.write('{"kind": "episode", "env_st')  # a torn last line, as a killed trainer leaves it
    assert read_run(runs[0]).mean_steps[-1] == 100.0
    assert main(["control", "pick-seed", *map(str, runs)]) == 0
    out = capsys.readouterr().out
    assert f"darqn: seed 1 ships ({runs[1]})" in out and "seed 1 300.0, seed 0 100.0" in out
    assert f"uav-oa control ship {runs[1]} --algo darqn" in out
    assert main(["control", "pick-seed", *map(str, runs), "--json"]) == 0
    picked = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert picked["darqn"]["seed"] == 1 and picked["darqn"]["scores"] == {"0": 100.0, "1": 300.0}
    assert picked["dqn"]["seed"] == 0
    assert main(["control", "pick-seed", str(tmp_path / "nothing")]) == 2
    assert "no log.jsonl" in capsys.readouterr().err
    assert main(["control", "pick-seed", str(runs[0]), "--last", "0"]) == 2
    assert "--last" in capsys.readouterr().err
