"""``--ray`` against a real local Ray: the same bytes as one machine, resuming across the two, refused mismatches.

The scenarios of :mod:`ray_scenarios` run once, in a private network namespace (``unshare -n``, loopback brought
up inside) so that nothing Ray starts can reach another address: one local Ray with 2 CPUs for all of them, shut
down at their end; each test here reads its part of the report. Skipped, with the reason, only where ``import ray``
fails (the ``ray`` extra); a missing ``unshare`` is a failure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

TESTS = Path(__file__).resolve().parents[1]
ROOT = TESTS.parent

try:
    import ray  # noqa: F401  (only whether it imports)

    NO_RAY = None
except ImportError as err:
    NO_RAY = f"ray is not installed (the ray extra: pip install torch==2.13.0 \".[ray]\"): {err}"

if NO_RAY is not None and os.environ.get("CI") == "true":  # .ci/run installs Ray: there a skip would hide a gap
    pytest.fail(f"the Ray tests must run in CI: {NO_RAY}", pytrace=False)
pytestmark = pytest.mark.skipif(NO_RAY is not None, reason=NO_RAY or "")


@pytest.fixture(scope="module")
def ray_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    report = tmp_path_factory.mktemp("ray") / "report.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
           "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    script = f"ip link set lo up && exec {sys.executable} {TESTS / 'ray_scenarios.py'} {report}"
    proc = subprocess.run(["unshare", "-n", "bash", "-c", script], capture_output=True, text=True, timeout=300,
                          cwd=ROOT, env=env)
    assert report.is_file(), f"the Ray scenarios wrote nothing (exit {proc.returncode}): {proc.stderr[-3000:]}"
    results = json.loads(report.read_text())
    runs = {r["name"]: r for r in results["runs"]}
    print(f"\nRay scenarios: {results['wall_s']} s (" + ", ".join(f"{k} {v['wall_s']} s" for k, v in runs.items())
          + ")")
    return runs


def _ok(runs: dict[str, dict[str, Any]], name: str) -> dict[str, Any]:
    run = runs[name]
    assert run["ok"], run.get("traceback") or run
    return run


def test_eval_on_ray_is_byte_identical_and_ran_in_workers(ray_runs: dict[str, dict[str, Any]]) -> None:
    _ok(ray_runs, "local")
    run = _ok(ray_runs, "eval_ray_same")
    assert run["differ"] == []
    assert run["driver"] not in run["pids"]
    assert len(run["pids"]) == 2, run["pids"]  # both CPUs' workers flew episodes
    assert run["episodes"] == 2 * 2 * 4 + 2 * 1  # every steps episode and the energy runs, each once


def test_a_local_run_stopped_half_way_resumes_on_ray(ray_runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(ray_runs, "resume_local_on_ray")
    assert run["differ"] == []
    assert run["flown"] == (4 - 1) + (4 - 2)  # only the episodes the partial files did not keep
    assert run["partials_left"] == []


def test_a_ray_run_stopped_half_way_resumes_locally(ray_runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(ray_runs, "resume_ray_locally")
    assert run["stopped"]
    assert run["partials"], "the stop left no half-flown shard"
    assert all(0 < n < 4 for n in run["partials"].values())
    assert not set(run["done_before"]) & {p.replace(".partial", "") for p in run["partials"]}
    assert run["differ"] == []


def test_a_worker_that_dies_is_recovered(ray_runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(ray_runs, "worker_dies")
    assert run["killed"], "no worker was killed"
    assert run["shards"] == 4 and run["differ"] == []


def test_a_mismatched_version_or_weights_hash_is_refused(ray_runs: dict[str, dict[str, Any]]) -> None:
    version = _ok(ray_runs, "version_refused")
    assert version["refused"] and "runs uav-oa" in version["message"] and "0.0.0+other" in version["message"]
    assert version["shards"] == []
    weights = _ok(ray_runs, "weights_refused")
    assert weights["refused"] and "weights" in weights["message"]
    assert not [s for s in weights["shards"] if s.startswith("dqn")]  # nothing of the refused weights is a shard
    assert "\n" not in version["message"] + weights["message"]


def test_depth_export_on_ray_is_byte_identical(ray_runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(ray_runs, "depth_export_same")
    assert run["differ"] == []
    assert run["pairs"] == 2 * 5 + 2 * 4
    assert len(run["pids"]) >= 1 and os.getpid() not in run["pids"]


def test_depth_evaluate_on_ray_is_the_same_report(ray_runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(ray_runs, "depth_evaluate_same")
    assert run["same"]
    assert run["jobs"] == 3 + 2 * 3  # three table rows; per network two test worlds and "all"
    assert os.getpid() not in run["pids"]


def test_the_command_line_joins_a_running_cluster(ray_runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(ray_runs, "cli_join")
    assert run["rc"] == 0, run["stderr"]
    assert run["same"], run["stderr"]
    assert f"at {run['address']}" in run["stderr"]


def test_an_unreachable_address_is_one_error_line(ray_runs: dict[str, dict[str, Any]]) -> None:
    run = _ok(ray_runs, "unreachable")
    assert run["rc"] == 2
    assert len(run["stderr_lines"]) == 1, run["stderr_lines"]
    assert run["stderr_lines"][0].startswith("uav-oa: error: ") and "10.255.255.1:6379" in run["stderr_lines"][0]
    assert run["seconds"] < 30


def test_eval_seeds_on_ray_is_byte_identical(ray_runs: dict[str, dict[str, Any]]) -> None:
    """``uav-oa eval --seeds 0 1 --ray``: every shard and the table across seeds as one machine writes them."""
    run = _ok(ray_runs, "seeds_same")
    assert run["differ"] == [] and run["files"] > 4, run
    assert run["pids"] and run["driver"] not in run["pids"]
