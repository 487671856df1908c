"""The Ray scenarios of ``tests/e2e/test_ray.py``, run once in a private network namespace (``unshare -n``, loopback
only): one local Ray with 2 CPUs for all of them, shut down at the end. Writes a JSON report (argv[1]): per
scenario ``ok``, what it measured, or ``error`` with the traceback.

``python tests/ray_scenarios.py REPORT.json`` (inside ``unshare -n bash -c 'ip link set lo up; ...'``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
WORLDS = ("Env-1", "Env-6")
POLICIES = ("random", "dqn")


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.suffix == ".json"}


def _same(a: Path, b: Path) -> list[str]:
    """The JSON files (shards and control_eval) that differ or exist on one side only."""
    fa, fb = _files(a), _files(b)
    return sorted(k for k in set(fa) | set(fb) if fa.get(k) != fb.get(k))


def _truncate(shard_file: Path, keep: int) -> None:
    """Make a finished shard a half-flown one: its first ``keep`` episodes in its partial file, no shard."""
    from models.evaluation.episodes import RECORD_KEYS, partial_dict, write_partial

    d = json.loads(shard_file.read_text())
    records = [{k: d[k][i] for k in RECORD_KEYS} for i in range(keep)]
    write_partial(shard_file, partial_dict(d["policy"], d["world"], d["seed"], d["first_episode_seed"],
                                           d["fingerprint"], records))
    shard_file.unlink()


def main(report: Path) -> int:
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    from models.cluster.depth_tasks import RaySplitRunner
    from models.cluster.errors import ClusterError
    from models.cluster.eval_tasks import RayShardRunner, TaskCheck
    from models.cluster.session import RayOptions, package_version, ray_session
    from models.depth.export import ExportConfig, SplitSpec, export_dataset
    from models.evaluation import run as eval_run
    from models.evaluation.run import EvalConfig, output_suffix, shard_dir
    from models.evaluation.seeds import parse_seed_runs, resolve_weights, run_seeds, seeds_stem, write_outputs

    tmp = Path(tempfile.mkdtemp(prefix="uav-oa-ray-", dir=report.parent))  # beside the report: pytest prunes it
    cfg = EvalConfig(policies=POLICIES, worlds=WORLDS, episodes=4, max_episode_steps=40, energy=True,
                     energy_episodes=1, progress=False, attention=False)
    runs: list[dict[str, Any]] = []
    t_all = time.perf_counter()

    def scenario(name: str, fn: Callable[[], dict[str, Any]]) -> None:
        t0 = time.perf_counter()
        try:
            out = {"name": name, "ok": True, **fn()}
        except BaseException as err:  # reported, the next scenario still runs
            out = {"name": name, "ok": False, "error": repr(err), "traceback": traceback.format_exc()}
        out["wall_s"] = round(time.perf_counter() - t0, 2)
        runs.append(out)

    local = tmp / "local"

    def fly_local() -> dict[str, Any]:
        eval_run.run(cfg, local)
        return {"files": len(_files(local))}

    scenario("local", fly_local)
    driver = os.getpid()
    with ray_session(RayOptions(num_cpus=2)) as info:
        import ray

        gcs = ray.get_runtime_context().gcs_address

        def on_ray() -> dict[str, Any]:
            runner = RayShardRunner(progress=False)
            eval_run.run(cfg, tmp / "ray", runner)
            return {"differ": _same(local, tmp / "ray"), "pids": sorted(runner.pids), "driver": driver,
                    "episodes": sum(runner.pids.values()), "cpus": info.cpus}

        scenario("eval_ray_same", on_ray)

        def resume_on_ray() -> dict[str, Any]:  # a local run stopped half-way through two shards
            out = tmp / "resume-ray"
            shutil.copytree(local, out)
            folder = shard_dir(cfg, out)
            _truncate(folder / "dqn__Env-1.json", 1)
            _truncate(folder / "random__Env-6.json", 2)
            runner = RayShardRunner(progress=False)
            eval_run.run(cfg, out, runner)
            left = sorted(p.name for p in folder.glob("*.partial.json"))
            return {"differ": _same(local, out), "flown": sum(runner.pids.values()), "partials_left": left,
                    "pids": sorted(runner.pids)}

        scenario("resume_local_on_ray", resume_on_ray)

        def resume_locally() -> dict[str, Any]:  # a Ray run stopped after 5 episodes
            out = tmp / "resume-local"
            calls = {"n": 0}
            add = eval_run.ShardTodo.add

            def stop_after(self: Any, records: Any, c: Any) -> None:
                add(self, records, c)
                calls["n"] += len(records)
                if calls["n"] >= 5:
                    raise KeyboardInterrupt("stopped on purpose")

            eval_run.ShardTodo.add = stop_after  # type: ignore[method-assign]
            try:
                eval_run.run(cfg, out, RayShardRunner(progress=False))
                stopped = False
            except KeyboardInterrupt:
                stopped = True
            finally:
                eval_run.ShardTodo.add = add  # type: ignore[method-assign]
            folder = shard_dir(cfg, out)
            partials = {p.name: len(json.loads(p.read_text())["episodes"]) for p in folder.glob("*.partial.json")}
            done = sorted(p.name for p in folder.glob("*.json") if not p.name.endswith(".partial.json"))
            eval_run.run(cfg, out)
            return {"stopped": stopped, "partials": partials, "done_before": done, "differ": _same(local, out)}

        scenario("resume_ray_locally", resume_locally)

        def worker_dies() -> dict[str, Any]:  # a worker killed mid-run: Ray flies its task again
            out = tmp / "killed"
            runner = RayShardRunner(progress=False)
            killed: list[int] = []

            def kill_one() -> None:
                deadline = time.monotonic() + 30
                while not runner.pids and time.monotonic() < deadline:
                    time.sleep(0.05)
                if runner.pids:
                    pid = next(iter(runner.pids))
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)

            killer = threading.Thread(target=kill_one, daemon=True)
            killer.start()
            eval_run.run(dataclasses.replace(cfg, energy=False), out, runner)
            killer.join(5)
            steps = [p.name for p in shard_dir(cfg, local).glob("*__Env-*.json")]
            differ = [n for n in steps if (shard_dir(cfg, local) / n).read_bytes() != (shard_dir(cfg, out) / n)
                      .read_bytes()]
            return {"killed": killed, "differ": differ, "shards": len(steps)}

        scenario("worker_dies", worker_dies)

        def refused(check: TaskCheck) -> dict[str, Any]:
            out = tmp / f"refused-{len(runs)}"
            try:
                eval_run.run(dataclasses.replace(cfg, energy=False), out, RayShardRunner(progress=False, check=check))
                return {"refused": False}
            except ClusterError as err:
                folder = shard_dir(cfg, out)
                shards = sorted(p.name for p in folder.glob("*.json") if not p.name.endswith(".partial.json"))
                return {"refused": True, "message": str(err), "shards": shards}

        scenario("version_refused", lambda: refused(TaskCheck("0.0.0+other")))
        scenario("weights_refused", lambda: refused(TaskCheck(package_version(), {"dqn": "0" * 16})))

        def depth_export() -> dict[str, Any]:
            specs = (SplitSpec("train", ("Depth-01", "Depth-02"), 5, True), SplitSpec("test", ("Env-1", "Env-2"), 4,
                                                                                   False))
            a, b = tmp / "depth-local", tmp / "depth-ray"
            export_dataset(ExportConfig(out_dir=str(a), size=48, shard_size=3, splits=specs), progress=False)
            runner = RaySplitRunner(progress=False, chunk=2)
            export_dataset(ExportConfig(out_dir=str(b), size=48, shard_size=3, splits=specs), progress=False,
                           runner=runner)
            differ = []
            for p in sorted(a.rglob("*")):
                if not p.is_file():
                    continue
                q = b / p.relative_to(a)
                if p.name == "manifest.json":
                    ma, mb = json.loads(p.read_text()), json.loads(q.read_text())
                    ma.pop("elapsed_s")
                    mb.pop("elapsed_s")
                    if ma != mb:
                        differ.append(str(p.relative_to(a)))
                elif not q.is_file() or p.read_bytes() != q.read_bytes():
                    differ.append(str(p.relative_to(a)))
            return {"differ": differ, "files": sum(1 for p in a.rglob("*") if p.is_file()),
                    "pids": sorted(runner.pids), "pairs": sum(runner.pids.values())}

        scenario("depth_export_same", depth_export)

        def depth_evaluate() -> dict[str, Any]:
            from models.cluster.depth_tasks import RayScorer
            from models.depth.evaluate import EvalConfig as DepthEvalConfig
            from models.depth.evaluate import evaluate
            from models.shipped import DEPTH_NAME, shipped_weights

            specs = (SplitSpec("train", ("Depth-01",), 3, True), SplitSpec("val", ("Depth-01", "Depth-02"), 2, False),
                     SplitSpec("shift_test", ("Shift-01",), 2, False), SplitSpec("test", ("Env-1", "Env-2"), 2, False))
            data = tmp / "depth-eval-data"
            export_dataset(ExportConfig(out_dir=str(data), size=128, shard_size=4, splits=specs), progress=False)
            weights = str(shipped_weights(DEPTH_NAME))
            dcfg = DepthEvalConfig(checkpoint=weights, finetuned=weights, data_dir=str(data), threads=1)
            here = json.dumps(evaluate(dcfg, progress=False))
            ray_scorer = RayScorer(progress=False)
            there = json.dumps(evaluate(dcfg, progress=False, scorer=ray_scorer))
            return {"same": here == there, "pids": sorted(ray_scorer.pids), "jobs": sum(ray_scorer.pids.values())}

        scenario("depth_evaluate_same", depth_evaluate)

        def cli_join() -> dict[str, Any]:  # the command line joins this cluster
            out = tmp / "cli"
            cmd = [sys.executable, "-m", "uav_oa.cli", "eval", "--ray", gcs, "--policy", *POLICIES, "--world",
                   *WORLDS, "--episodes", "4", "--max-steps", "40", "--energy-episodes", "1", "--no-progress",
                   "--out", str(out), "--json"]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
            name = f"control_eval{output_suffix(cfg)}.json"
            same = (out / name).is_file() and (out / name).read_bytes() == (local / name).read_bytes()
            return {"rc": proc.returncode, "same": same, "stderr": proc.stderr[-1500:], "address": gcs}

        scenario("cli_join", cli_join)

        def seeds_same() -> dict[str, Any]:  # uav-oa eval --seeds on the cluster: the same files as one machine
            weights_file = str(ROOT / "models" / "weights" / "dqn.pt")
            seeds = [0]  # the shipped DQN is seed 0's (a file of another seed is refused)
            given = parse_seed_runs([f"dqn:{s}={weights_file}" for s in seeds], ("dqn",), seeds)
            seeds_cfg = dataclasses.replace(cfg, episodes=2, energy=False)
            outs = {}
            for name, runner in (("local", None), ("ray", RayShardRunner(progress=False))):
                weights = resolve_weights(("dqn",), seeds, tmp / "no-runs", given)
                outs[name] = tmp / f"seeds-{name}"
                result = run_seeds(seeds_cfg, seeds, weights, outs[name], runner)
                write_outputs(result, outs[name], seeds_stem(seeds) + output_suffix(seeds_cfg))
                if runner is not None:
                    pids = sorted(runner.pids)
            return {"differ": _same(outs["local"], outs["ray"]), "files": len(_files(outs["ray"])), "pids": pids,
                    "driver": driver}

        scenario("seeds_same", seeds_same)

    def unreachable() -> dict[str, Any]:
        cmd = [sys.executable, "-m", "uav_oa.cli", "eval", "--ray", "10.255.255.1:6379", "--ray-timeout", "2",
               "--policy", "straight", "--world", "Env-1", "--episodes", "1", "--out", str(tmp / "never")]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60, cwd=ROOT)
        return {"rc": proc.returncode, "stderr_lines": proc.stderr.strip().splitlines(),
                "seconds": round(time.perf_counter() - t0, 2)}

    scenario("unreachable", unreachable)
    report.write_text(json.dumps({"runs": runs, "wall_s": round(time.perf_counter() - t_all, 2)}))
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
