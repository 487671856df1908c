"""``uav-oa bench ray``: what scaling out on Ray buys, against a baseline measured in the same run.

* ``eval_eps_per_s_local``: evaluation episodes per second flown in this process (one thread), the baseline;
* ``eval_eps_per_s_ray1`` / ``eval_eps_per_s_ray2``: the same episodes as Ray tasks
  (:func:`models.cluster.eval_tasks.fly_task`, what ``uav-oa eval --ray`` runs) with one task in flight at a time
  and with ``--cpus`` (default 2) at a time, every worker warmed up first (its world and agent built), so the
  figures are the steady state of a long evaluation;
* ``task_overhead_ms``: the round trip of an empty task, one after the other (scheduling, not compute);
* ``train_*``: the training actors' figures (:mod:`models.cluster.training_bench`: DARQN env steps/s and updates/s
  of the single-process trainer and of 2 actors, ``--train-steps`` each); null with ``--no-training``.

The goal of the Ray issue is ``eval_speedup_2_vs_1 >= 1.7``; a machine whose CPUs other jobs share (this one: two
training runs on 2 cores) gets less, which ``cpus_busy_before`` (the 1-minute load average at the start) shows.
``projection`` is a model, not a measurement: the wall time of the paper's table and of a training run on 8, 32 and
128 CPUs from these per-episode and per-task costs (docs/scale.md).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

PAPER_EPISODES = 6 * 6 * 200
"""The paper's table: 6 policies x 6 worlds x 200 episodes."""
RANDOM_SHARDS = 6
"""Its random policy's shards fly their 200 episodes in order, one task each (the critical path)."""


def add_bench_ray_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``uav-oa bench ray``."""
    p.add_argument("--episodes", type=int, default=8, help="episodes per measured mode (default 8)")
    p.add_argument("--max-steps", type=int, default=100, help="episode truncation of the measured episodes")
    p.add_argument("--policy", default="dqn", choices=("straight", "dqn", "d3qn", "drqn", "darqn"))
    p.add_argument("--world", default="Env-3")
    p.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray (default 2)")
    p.add_argument("--rounds", type=int, default=3, help="alternating rounds of 1 and 2 workers (medians reported)")
    p.add_argument("--train-steps", type=int, default=600,
                   help="env steps of each timed training run (single process, 2 actors)")
    p.add_argument("--no-training", action="store_true", help="skip the training figures (train_* keys null)")
    p.add_argument("--json", action="store_true")


def project(seconds_per_step: float, overhead_s: float, cpus: int, total_steps: float, chain_steps: float,
            tasks: int) -> float:
    """Modelled wall time (s) of an evaluation of ``total_steps`` env steps in ``tasks`` tasks on ``cpus`` workers,
    whose longest in-order chain (a random-policy shard) is ``chain_steps``: the larger of the spread work and
    that chain (pure)."""
    spread = (total_steps * seconds_per_step + tasks * overhead_s) / max(1, cpus)
    return max(spread, chain_steps * seconds_per_step + overhead_s)


def paper_table_steps(episodes: int = 200) -> tuple[float, float, int]:
    """``(total steps, longest random-policy shard's steps, tasks)`` of the paper's table from the published means
    (results/control_eval.json), else 300 steps an episode (pure but for the file)."""
    path = Path("results") / "control_eval.json"
    try:
        table = json.loads(path.read_text())["steps_until_collision"]
        total = sum(cell["mean"] * episodes for row in table.values() for cell in row.values())
        chain = max((cell["mean"] * episodes for cell in table.get("random", {}).values()), default=0.0)
        return float(total), float(chain), PAPER_EPISODES - RANDOM_SHARDS * (episodes - 1)
    except (OSError, ValueError, KeyError):
        return 300.0 * PAPER_EPISODES, 300.0 * episodes, PAPER_EPISODES - RANDOM_SHARDS * (episodes - 1)


TRAIN_KEYS = ("train_env_steps_per_s_single", "train_env_steps_per_s_actors2", "train_updates_per_s_single",
              "train_updates_per_s_actors2")


def _training_figures(args: argparse.Namespace) -> dict[str, Any]:
    """The training actors' figures (:func:`models.cluster.training_bench.measure_training`, on the Ray this process
    is connected to); None with ``--no-training``, or where that module is not installed."""
    out: dict[str, Any] = dict.fromkeys(TRAIN_KEYS)
    if args.no_training:
        return out
    try:
        from models.cluster.training_bench import measure_training
    except ImportError as err:  # the actor training lands separately
        print(f"bench ray: no training figures ({err})", file=sys.stderr)
        return out
    out.update(measure_training(env_steps=args.train_steps))
    return out


def measure(args: argparse.Namespace) -> dict[str, Any]:
    """Every figure of the module docstring."""
    from models.cluster.eval_tasks import RayShardRunner
    from models.cluster.session import RayOptions, one_thread_per_task, ray_session
    from models.evaluation.run import EpisodeFlyer, EvalConfig

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    cfg = EvalConfig(policies=(args.policy,), worlds=(args.world,), episodes=args.episodes,
                     max_episode_steps=args.max_steps, progress=False, energy=False, attention=False)
    one_thread_per_task()
    flyer = EpisodeFlyer(args.policy, args.world, cfg)
    flyer.fly(0)  # warm-up: the first episode traces the network
    t0 = time.perf_counter()
    local_steps = sum(int(flyer.fly(i)["steps"]) for i in range(args.episodes))
    local_s = time.perf_counter() - t0
    flyer.close()
    with ray_session(RayOptions(num_cpus=args.cpus)) as info:
        import ray

        runner = RayShardRunner(progress=False)
        blobs = runner._policy_blobs(cfg, args.policy)
        check = runner._check(cfg, [args.policy])
        fly = runner._fly

        def batch(indices: list[int], at_once: int) -> tuple[float, set[int]]:
            """Fly ``indices`` with at most ``at_once`` tasks in flight (the same 1-CPU tasks, so the same warm
            workers either way)."""
            t = time.perf_counter()
            pids: set[int] = set()
            pending: list[Any] = []
            for i in indices:
                if len(pending) >= at_once:
                    ready, pending = ray.wait(pending, num_returns=1)
                    pids |= {pid for pid, _ in ray.get(ready)}
                pending.append(fly.remote(cfg, args.policy, args.world, [i], [], blobs, check))
            pids |= {pid for pid, _ in ray.get(pending)}
            return time.perf_counter() - t, pids

        for _ in range(2):  # until every worker has built its world and agent
            batch(list(range(2 * args.cpus)), args.cpus)
        ones, twos, pids1, pids2 = [], [], set(), set()
        for _ in range(args.rounds):  # alternating, so a change of the machine's load hits both alike
            s1, p1 = batch(list(range(args.episodes)), 1)
            s2, p2 = batch(list(range(args.episodes)), args.cpus)
            ones.append(s1)
            twos.append(s2)
            pids1 |= p1
            pids2 |= p2
        one_s, two_s = statistics.median(ones), statistics.median(twos)

        @ray.remote(num_cpus=1)
        def empty() -> int:
            return os.getpid()

        ray.get(empty.remote())
        n = 50
        t = time.perf_counter()
        for _ in range(n):
            ray.get(empty.remote())
        overhead_s = (time.perf_counter() - t) / n
        cpus, version = info.cpus, info.ray_version
        training = _training_figures(args)
    out: dict[str, Any] = {
        "cpus": cpus, "ray_version": version, "machine_cpus": os.cpu_count(), "cpus_busy_before": load,
        "policy": args.policy, "world": args.world, "episodes": args.episodes, "max_steps": args.max_steps,
        "steps_per_episode": round(local_steps / args.episodes, 1),
        "eval_eps_per_s_local": round(args.episodes / local_s, 3),
        "eval_eps_per_s_ray1": round(args.episodes / one_s, 3),
        "eval_eps_per_s_ray2": round(args.episodes / two_s, 3),
        "eval_speedup_2_vs_1": round(one_s / two_s, 3),
        "eval_ray1_vs_local": round(local_s / one_s, 3),
        "task_overhead_ms": round(overhead_s * 1000, 2),
        "rounds": args.rounds, "workers": {"ray1": len(pids1), "ray2": len(pids2)},
        **training,
    }
    out["goal_speedup_1_7"] = out["eval_speedup_2_vs_1"] >= 1.7
    per_step = local_s / max(1, local_steps)
    total, chain, tasks = paper_table_steps()
    out["projection"] = {
        "model": "wall = max((steps x s/step + tasks x task overhead) / CPUs, the longest random-policy shard's "
                 "steps x s/step); steps from the published table's means (6 x 6 x 200 episodes), s/step and "
                 "the overhead measured here with one worker",
        "s_per_step": round(per_step, 5), "paper_table_steps": round(total), "longest_chain_steps": round(chain),
        **{f"paper_table_h_{c}cpus": round(project(per_step, overhead_s, c, total, chain, tasks) / 3600, 2)
           for c in (1, 8, 32, 128)},
    }
    return out


def run(args: argparse.Namespace) -> int:
    """Entry point of ``uav-oa bench ray``."""
    for name in ("episodes", "max_steps", "cpus", "rounds", "train_steps"):
        if getattr(args, name) <= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    result = measure(args)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    if not result["goal_speedup_1_7"]:
        print(f"bench ray: 2 workers gave {result['eval_speedup_2_vs_1']}x of 1 (goal 1.7x); load average at the "
              f"start {result['cpus_busy_before']} on {result['machine_cpus']} CPUs", file=sys.stderr)
    return 0
