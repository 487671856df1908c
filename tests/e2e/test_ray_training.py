"""``uav-oa train control --actors N``: the scenarios of :mod:`ray_training_scenarios` on one local Ray with
2 CPUs, run once in a private network namespace (``unshare -n``, loopback up; where that is not permitted, on
this machine's loopback) and read from their JSON report. Skipped, with the reason, where Ray is not installed."""

from __future__ import annotations

import importlib.util
import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parents[1]  # the tests folder, with ray_training_scenarios.py


def _namespace() -> list[str]:
    """``unshare -n bash -c`` where a private network namespace is permitted (the local Ray then reaches no other
    host), else nothing: the local Ray listens on 127.0.0.1 either way."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return []
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True, text=True)
    return ["unshare", "-n", "bash", "-c"] if probe.returncode == 0 else []


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    if importlib.util.find_spec("ray") is None:
        if os.environ.get("CI") == "true":  # .ci/run installs Ray: there a skip would hide a gap
            pytest.fail('the Ray tests must run in CI: Ray is not installed (pip install ".[ray]")')
        pytest.skip('Ray is not installed (pip install ".[ray]")')
    out = tmp_path_factory.mktemp("ray-training") / "runs.json"
    command = [sys.executable, str(HERE / "ray_training_scenarios.py"), str(out)]
    wrap = _namespace()
    if wrap:
        command = [*wrap, "ip link set lo up && exec " + " ".join(shlex.quote(c) for c in command)]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=400)
    assert out.is_file(), f"the scenarios wrote nothing (exit {proc.returncode}): {proc.stderr[-3000:]}"
    report = json.loads(out.read_text())
    by_name = {r["name"]: r for r in report["runs"]}
    print(f"\nray training scenarios{'' if wrap else ' (no private network namespace here)'}: "
          f"{report['wall_s']} s (" + ", ".join(f"{k} {v['scenario_s']} s" for k, v in by_name.items()) + ")")
    return by_name


def _ok(run: dict[str, Any]) -> dict[str, Any]:
    assert "error" not in run, run.get("traceback") or run
    return run


def test_cli_run_with_two_actors_reaches_its_budget(runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(runs["cli_run"])
    assert run["returncode"] == 0, run["stderr_tail"]
    summary = json.loads(run["stdout"][-1])
    assert summary["env_steps"] >= 120 and summary["actors"] == 2
    assert run["env_steps"] == summary["env_steps"] and run["checkpoints"], run
    # the episodes came from actor processes, not the learner's; with 120 env steps one actor may finish every
    # episode before the other's first one ends (Ray starts actors seconds apart on a loaded host): that both
    # actors' experience reaches the replay is the kill test's check, which paces the actors
    assert run["log_pids"] and run["learner_pid"] not in run["log_pids"], run
    assert len(run["log_pids"]) <= 2, run["log_pids"]


def test_a_killed_actor_is_replaced_and_the_budget_reached(runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(runs["kill_actor"])
    assert run["killed"], "the actor was never killed"
    assert run["restarts"] == 1 and "actor_restart" in run["log_kinds"]
    assert run["env_steps"] >= run["budget"] and run["checkpoints"][-1] == f"step_{run['env_steps']:010d}"
    replacements = set(run["slot1_pids_after_kill"]) - {run["killed"]["pid"]}
    assert replacements, "no report from the replacement actor"
    assert run["learner_pid"] not in run["log_pids"] and len(run["log_pids"]) >= 2
    assert sum(run["pids"].values()) == run["env_steps"]
    # the replay ratio: 4 env steps per update from learning_starts (64) on, as the single-process trainer
    assert run["updates"] == run["env_steps"] // 4 - 63 // 4
    assert run["checkpoint_actors"]["actors"] == 2 and run["checkpoint_actors"]["replay_ratio"] == 4


def test_resume_continues_from_the_checkpoint(runs: dict[str, dict[str, Any]]) -> None:
    before, run = _ok(runs["kill_actor"]), _ok(runs["resume"])
    assert [r["env_step"] for r in run["resume_rows"]] == [before["env_steps"]]
    assert run["resume_rows"][0]["replay"] == "restored"
    assert run["env_steps"] >= run["budget"] > before["budget"]
    assert run["call_env_steps"] == run["env_steps"] - before["env_steps"]
    assert run["updates"] == before["updates"] + run["call_updates"] and run["call_updates"] > 0
    assert set(run["pids"]).isdisjoint(before["pids"])  # new actors


def test_a_mismatched_version_is_one_error_line(runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(runs["version_mismatch"])
    assert run["error_line"] and run["lines"] == 1
    assert "0.0.0+not-this-one" in run["error_line"] and "runs uav-oa" in run["error_line"]


def test_actors_zero_and_an_unreachable_address_are_one_error_line_each(runs: dict[str, dict[str, Any]]) -> None:
    zero, nowhere = _ok(runs["actors_zero"]), _ok(runs["unreachable"])
    assert zero["returncode"] == 2 and zero["error_lines"] == ["uav-oa: error: --actors must be >= 1, got 0"]
    assert nowhere["returncode"] == 2 and len(nowhere["error_lines"]) == 1
    assert "127.0.0.1:9" in nowhere["error_lines"][0]
