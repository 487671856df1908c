"""The pure logic of running on Ray (no Ray needed): episodes reassembled in order, half-flown shards kept and
merged, the tasks a shard or a split is cut into, the options, the checks, the projection; and a local run that
stops in the middle of a shard and resumes to the same bytes."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import pytest

from models.cluster.errors import ClusterError
from models.cluster.eval_tasks import TaskCheck, check_version, check_weights, episode_tasks, weights_id
from models.cluster.options import add_ray_arguments, ray_options
from models.cluster.progress import task_failure, wait_one
from models.evaluation.episodes import (
    RECORD_KEYS,
    InOrder,
    columns,
    kept_records,
    partial_dict,
    partial_path,
    read_partial,
    write_partial,
)
from models.evaluation.source import partial_fingerprint, source_id
from uav_oa.bench_ray import project


def _rec(steps: int) -> dict[str, object]:
    return {"steps": steps, "collided": True, "distance_m": 1.0, "reach_m": 0.5, "straight_fraction": 0.25}


def test_in_order_hands_on_records_in_episode_order() -> None:
    order = InOrder(start=2, total=6)
    assert order.add(4, _rec(4)) == []
    assert order.add(3, _rec(3)) == []
    assert [r["steps"] for r in order.add(2, _rec(2))] == [2, 3, 4]
    assert not order.done
    assert [r["steps"] for r in order.add(5, _rec(5))] == [5]
    assert order.done
    with pytest.raises(ValueError):
        order.add(1, _rec(1))  # already kept


def test_in_order_refuses_an_episode_twice() -> None:
    order = InOrder(0, 3)
    order.add(2, _rec(2))
    with pytest.raises(ValueError):
        order.add(2, _rec(2))


def test_a_partial_file_is_kept_only_for_its_policy_world_seeds_weights_and_code(tmp_path: Path) -> None:
    shard = tmp_path / "dqn__Env-1.json"
    weights = {"weights": "abc", "depth_weights": None}
    write_partial(shard, partial_dict("dqn", "Env-1", 0, 0, weights, [_rec(3), _rec(5)]))
    assert partial_path(shard).name == "dqn__Env-1.partial.json"
    assert not shard.exists()  # a partial file is never the shard
    assert [r["steps"] for r in read_partial(shard, "dqn", "Env-1", 0, weights, 10)] == [3, 5]
    assert len(read_partial(shard, "dqn", "Env-1", 0, weights, 1)) == 1  # never more than the shard holds
    assert read_partial(shard, "dqn", "Env-1", 0, {"weights": "new", "depth_weights": None}, 10) == []
    assert read_partial(shard, "dqn", "Env-1", 1_000_000, weights, 10) == []
    assert read_partial(shard, "d3qn", "Env-1", 0, weights, 10) == []
    write_partial(shard, partial_dict("dqn", "Env-1", 0, 0, weights, [_rec(3)], code="0" * 16))
    assert read_partial(shard, "dqn", "Env-1", 0, weights, 10) == []  # flown by other code
    partial_path(shard).write_text("{not json")
    assert read_partial(shard, "dqn", "Env-1", 0, weights, 10) == []


def test_a_damaged_record_ends_what_is_kept() -> None:
    data = partial_dict("dqn", "Env-1", 0, 0, {}, [_rec(1), {"steps": 2}, _rec(3)])
    assert [r["steps"] for r in kept_records(data, "dqn", "Env-1", 0, {}, 10) or []] == [1]


def test_columns_are_the_shard_lists() -> None:
    cols = columns([_rec(1), _rec(2)])
    assert list(cols) == list(RECORD_KEYS)
    assert cols["steps"] == [1, 2]


def test_episode_tasks_one_per_episode_but_one_per_random_shard() -> None:
    tasks = episode_tasks([("dqn", 1, 4), ("random", 2, 4), ("straight", 4, 4)])
    assert tasks == [(0, [1]), (0, [2]), (0, [3]), (1, [2, 3])]
    assert episode_tasks([("dqn", 0, 5)], chunk=2) == [(0, [0, 1]), (0, [2, 3]), (0, [4])]


def test_view_tasks_cut_worlds_after_the_written_pairs() -> None:
    from models.cluster.depth_tasks import view_tasks

    assert view_tasks(2, 5, 0, chunk=2) == [(0, 0, 2), (0, 2, 4), (0, 4, 5), (1, 0, 2), (1, 2, 4), (1, 4, 5)]
    assert view_tasks(2, 5, 7, chunk=10) == [(1, 2, 5)]
    assert view_tasks(2, 5, 10) == []


def _parse(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_ray_arguments(p, "things")
    return p.parse_args(argv)


def test_ray_options() -> None:
    assert ray_options(_parse([])) is None
    local = ray_options(_parse(["--ray"]))
    assert local is not None and local.address is None and local.timeout_s == 30.0
    joined = ray_options(_parse(["--ray", "10.0.0.1:6379", "--ray-timeout", "2",
                                 "--ray-runtime-env", '{"working_dir": "."}']))
    assert joined is not None and joined.address == "10.0.0.1:6379" and joined.timeout_s == 2.0
    assert joined.runtime_env == {"working_dir": "."}
    with pytest.raises(ClusterError):
        ray_options(_parse(["--ray", "--ray-runtime-env", "[1]"]))
    with pytest.raises(ValueError):
        ray_options(_parse(["--ray-runtime-env", "{}"]))
    with pytest.raises(ClusterError):
        ray_options(_parse(["--ray", "--ray-timeout", "0"]))


def test_checks_refuse_another_version_or_weights() -> None:
    check_version(TaskCheck("0.1.0"), "0.1.0")
    with pytest.raises(ClusterError, match=re.escape("runs uav-oa 0.2.0, the driver 0.1.0")):
        check_version(TaskCheck("0.1.0"), "0.2.0")
    check_weights("dqn", None, "abc")  # nothing expected: a baseline
    check_weights("dqn", weights_id(b"x"), weights_id(b"x"))
    with pytest.raises(ClusterError, match="dqn weights"):
        check_weights("dqn", weights_id(b"x"), weights_id(b"y"))


def test_task_failure_names_the_task_error() -> None:
    class WrappedError(Exception):
        def __init__(self, cause: BaseException) -> None:
            super().__init__("RayTaskError(ClusterError): long\ntraceback")
            self.cause = cause

    assert task_failure(WrappedError(ClusterError("weights differ"))) == "weights differ"
    assert task_failure(RuntimeError("worker died\nmore")) == "worker died"


def test_projection_is_spread_work_or_the_longest_chain() -> None:
    assert project(0.01, 0.0, 8, total_steps=8000, chain_steps=100, tasks=10) == 10.0
    assert project(0.01, 0.0, 128, total_steps=8000, chain_steps=2000, tasks=10) == 20.0  # the chain dominates
    assert project(1.0, 0.5, 1, total_steps=2, chain_steps=0, tasks=2) == 3.0


def _cut_after_one(whole: dict[str, bytes], cut: Path, code: str | None) -> None:
    """The finished shards ``whole`` as partial files of their first episode, recorded as flown by ``code``
    (None: this code)."""
    cut.mkdir(parents=True)
    for name, data in whole.items():
        d = json.loads(data)
        write_partial(cut / name, partial_dict(d["policy"], d["world"], d["seed"], d["first_episode_seed"],
                                               d["fingerprint"], [{k: d[k][i] for k in RECORD_KEYS} for i in range(1)],
                                               code))


@pytest.mark.parametrize("code", [None, "0123456789abcdef"], ids=["this-code", "other-code"])
def test_a_local_run_stopped_in_a_shard_resumes_to_the_same_bytes(tmp_path: Path, code: str | None,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from models.evaluation.run import EvalConfig, run, shard_dir

    cfg = EvalConfig(policies=("straight", "random"), worlds=("Env-6",), episodes=3, max_episode_steps=25,
                     energy=False, progress=False, attention=False)
    run(cfg, tmp_path / "whole")
    folder = shard_dir(cfg, tmp_path / "whole")
    whole = {p.name: p.read_bytes() for p in folder.glob("*.json")}
    assert sorted(whole) == ["random__Env-6.json", "straight__Env-6.json"]  # no partial file is left
    cut = shard_dir(cfg, tmp_path / "cut")
    _cut_after_one(whole, cut, code)
    capsys.readouterr()
    run(cfg, tmp_path / "cut")
    err = capsys.readouterr().err
    if code is None:
        assert err.count("resuming after 1") == 2, err
    else:  # another code's episodes are flown again, with a line saying why
        assert "resuming" not in err and err.count("start poses or code; flying its episodes again") == 2, err
    assert {p.name: p.read_bytes() for p in cut.glob("*.json")} == whole
    assert (tmp_path / "cut" / "control_eval_max25_n3.json").read_bytes() == (
        tmp_path / "whole" / "control_eval_max25_n3.json").read_bytes()


def test_the_source_id_follows_every_python_file_of_the_flying_packages(tmp_path: Path) -> None:
    for package in ("sim", "flight", "models", "gcs_plugin"):
        (tmp_path / package / "sub").mkdir(parents=True)
        (tmp_path / package / "sub" / "a.py").write_text("x = 1\n")
    first = source_id.__wrapped__(tmp_path)
    assert len(first) == 16 and first == source_id.__wrapped__(tmp_path)
    (tmp_path / "gcs_plugin" / "sub" / "a.py").write_text("x = 2\n")  # not run by an evaluation episode
    (tmp_path / "models" / "sub" / "notes.txt").write_text("not code")
    assert source_id.__wrapped__(tmp_path) == first
    (tmp_path / "flight" / "sub" / "a.py").write_text("x = 2\n")
    assert source_id.__wrapped__(tmp_path) != first
    assert partial_fingerprint({"weights": "w", "depth_weights": None}) == {
        "weights": "w", "depth_weights": None, "code": source_id()}


def test_without_ray_options_nothing_imports_ray() -> None:
    import subprocess
    import sys

    code = ("import sys; from uav_oa.cli import build_parser; build_parser(); import models.evaluation.run, "
            "models.evaluation.seeds, models.depth.export, models.depth.cli; "
            "print(sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip() == "[]"


def test_world_jobs_score_each_world_with_pairs_then_all() -> None:
    import numpy as np

    from models.depth.dataset import DepthSplit
    from models.depth.evaluate import ScoreJob, world_jobs

    split = DepthSplit(np.zeros((3, 2, 2, 3), np.uint8), np.zeros((3, 2, 2), np.uint16),
                       np.asarray([0, 2, 2], np.int16), {"worlds": ["Env-1", "Env-2", "Env-3"]})
    assert world_jobs("g.pt", "test", split) == [("Env-1", ScoreJob("g.pt", "test", 0)),
                                                 ("Env-3", ScoreJob("g.pt", "test", 2)),
                                                 ("all", ScoreJob("g.pt", "test", wall_ceiling=True))]


class _LostCluster:
    """A Ray whose tasks never finish: first with CPUs, then with every node lost."""

    def __init__(self, cpus: list[int]) -> None:
        self.cpus = cpus
        self.waits = 0

    def wait(self, refs: list[object], num_returns: int, timeout: float) -> tuple[list[object], list[object]]:
        self.waits += 1
        return [], refs

    def cluster_resources(self) -> dict[str, float]:
        return {"CPU": self.cpus.pop(0) if len(self.cpus) > 1 else self.cpus[0]}


def test_a_cluster_that_lost_every_node_stops_the_wait_with_one_line() -> None:
    ticks = iter(float(t) for t in range(0, 1000, 10))
    ray = _LostCluster([2, 2, 0])
    with pytest.raises(ClusterError, match="no CPU for 30 s"):
        wait_one(ray, ["ref"], poll_s=0.0, no_cpus_s=30.0, clock=lambda: next(ticks))
    assert ray.waits == 2 + 4  # two polls with CPUs, then 0, 10, 20, 30 s without


def test_a_ready_task_is_returned_at_once() -> None:
    class Ready(_LostCluster):
        def wait(self, refs: list[object], num_returns: int, timeout: float) -> tuple[list[object], list[object]]:
            return refs[:1], refs[1:]

    assert wait_one(Ready([0]), ["a", "b"], poll_s=0.0, no_cpus_s=0.0) == ["a"]
