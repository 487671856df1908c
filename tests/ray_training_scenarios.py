"""Actor training on one local Ray (2 CPUs), run once by ``tests/e2e/test_ray_training.py`` inside a private
network namespace (``unshare -n``, loopback up), reporting one JSON file.

Usage: ``python tests/ray_training_scenarios.py OUT.json``. Scenarios (each a ``runs`` entry, ``error`` and
``traceback`` where it failed):

- ``cli_run``: ``uav-oa train control --actors 2 --ray ADDRESS`` joins this Ray and reaches its budget.
- ``kill_actor``: a tiny DRQN run whose actor is killed (``os.kill`` of its PID) mid-run; it is replaced (the
  replacement reports; :data:`THROTTLE_S`) and the run reaches its budget, with a checkpoint.
- ``resume``: the same run folder with a larger budget continues from its checkpoint.
- ``version_mismatch``: a learner of another uav-oa version: one error line, no hang.
- ``actors_zero`` and ``unreachable``: ``--actors 0`` and ``--ray 127.0.0.1:9``: exit 2, one error line each.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SMALL_STEPS = 480
RESUMED_STEPS = 680
KILL_AT = 60
THROTTLE_S = 1.0
"""After the kill, the surviving actor's reports wait this long each until the replacement has reported once,
so the budget is not reached before the replacement (its start-up took 5-20 s on a loaded 2-core machine)."""


def _cli(*args: str, timeout: float = 120) -> dict[str, Any]:
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    env.pop("RAY_ADDRESS", None)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "uav_oa.cli", *args], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=ROOT)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    return {"returncode": proc.returncode, "stdout": proc.stdout.strip().splitlines()[-1:],
            "error_lines": [ln for ln in lines if ln.startswith("uav-oa: error:")],
            "stderr_tail": proc.stderr[-2000:], "wall_s": round(time.perf_counter() - t0, 2)}


def _log(run: Path) -> list[dict[str, Any]]:
    return [json.loads(ln) for ln in (run / "log.jsonl").read_text().splitlines() if ln.strip()]


def _tiny_config(total: int) -> Any:
    from models.control.networks import DRQNConfig, EncoderConfig
    from models.control.train_config import TrainConfig

    net = DRQNConfig(encoder=EncoderConfig(conv_layers=((8, 8, 4), (8, 4, 2)), feature_dim=32), lstm_hidden=16,
                     history_length=4)
    return TrainConfig(algo="drqn", network=net, seed=0, total_env_steps=total, learning_starts=64, batch_size=8,
                       seq_targets=4, max_episode_steps=60, replay_capacity=1000, target_sync_every=10,
                       curriculum=("Train-01", "Train-02"), world_min_env_steps=50, world_max_env_steps=150,
                       eval_every=0, checkpoint_every=150, keep_checkpoints=3, progress=False, device="cpu",
                       torch_threads=1)


def _summary(res: Any, run: Path) -> dict[str, Any]:
    from models.control.checkpoints import checkpoint_dirs, load_checkpoint

    rows = _log(run)
    ckpts = checkpoint_dirs(run)
    return {"env_steps": res.result.env_steps, "updates": res.result.updates, "episodes": res.result.episodes,
            "restarts": res.restarts, "pids": {str(k): v for k, v in res.pids.items()}, "learner_pid": os.getpid(),
            "log_pids": sorted({r["pid"] for r in rows if r["kind"] == "episode"}),
            "log_kinds": sorted({r["kind"] for r in rows}),
            "checkpoints": [p.name for p in ckpts],
            "checkpoint_actors": load_checkpoint(ckpts[-1]).get("actors") if ckpts else None,
            "call_env_steps": res.env_steps, "call_updates": res.updates, "wall_s": round(res.wall_s, 2)}


def main(out: Path) -> int:
    t_all = time.perf_counter()
    runs: list[dict[str, Any]] = []
    tmp = Path(tempfile.mkdtemp(prefix="ray-training-", dir=out.parent))  # beside the report: pytest prunes it

    def scenario(name: str, fn: Callable[[], dict[str, Any]]) -> None:
        t0 = time.perf_counter()
        try:
            entry = {"name": name, **fn()}
        except BaseException as err:  # reported, the next scenario still runs
            entry = {"name": name, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc()}
        entry.setdefault("wall_s", round(time.perf_counter() - t0, 2))
        entry["scenario_s"] = round(time.perf_counter() - t0, 2)
        runs.append(entry)
        print(f"{name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)

    scenario("actors_zero", lambda: _cli("train", "control", "--actors", "0", "--run-dir", str(tmp / "zero"),
                                         "--no-progress"))
    scenario("unreachable", lambda: _cli("train", "control", "--actors", "2", "--ray", "127.0.0.1:9",
                                         "--ray-timeout", "3", "--run-dir", str(tmp / "nowhere"), "--no-progress"))

    import torch

    from models.cluster.actor_training import ActorOptions, train_with_actors
    from models.cluster.errors import ClusterError
    from models.cluster.session import RayOptions, import_ray, ray_session

    torch.set_num_threads(1)
    with ray_session(RayOptions(num_cpus=2)):
        ray = import_ray()
        address = ray.get_runtime_context().gcs_address

        def cli_run() -> dict[str, Any]:
            run = tmp / "cli"
            res = _cli("train", "control", "--algo", "dqn", "--actors", "2", "--ray", address, "--env-steps", "120",
                       "--stall-steps", "25", "--run-dir", str(run), "--no-progress", timeout=240)
            rows = _log(run) if (run / "log.jsonl").is_file() else []
            res.update(log_pids=sorted({r["pid"] for r in rows if r["kind"] == "episode"}),
                       learner_pid=next((r["learner_pid"] for r in rows if r["kind"] == "actors"), None),
                       env_steps=sum(r["steps"] for r in rows if r["kind"] == "episode"),
                       checkpoints=sorted(p.name for p in (run / "checkpoints").glob("step_*")))
            return res

        scenario("cli_run", cli_run)

        killed: dict[str, Any] = {}

        after: list[int] = []

        def kill_one(event: dict[str, Any]) -> None:
            if killed and event["slot"] == 1:
                after.append(int(event["pid"]))  # the replacement's reports
            if killed and not after and event["slot"] == 0:
                time.sleep(THROTTLE_S)  # the replacement starts (imports torch) while the survivor waits
            if not killed and event["collected"] >= KILL_AT and event["slot"] == 1:
                killed.update(pid=event["pid"], at_collected=event["collected"])
                os.kill(int(event["pid"]), signal.SIGKILL)

        def kill_actor() -> dict[str, Any]:
            run = tmp / "tiny"
            res = train_with_actors(_tiny_config(SMALL_STEPS), run,
                                    ActorOptions(actors=2, chunk_steps=20, sync_every=10, on_chunk=kill_one))
            return {**_summary(res, run), "budget": SMALL_STEPS, "killed": killed,
                    "slot1_pids_after_kill": sorted(set(after))}

        scenario("kill_actor", kill_actor)

        def resume() -> dict[str, Any]:
            run = tmp / "tiny"
            res = train_with_actors(_tiny_config(RESUMED_STEPS), run, ActorOptions(actors=2, chunk_steps=20,
                                                                                  sync_every=10))
            rows = _log(run)
            return {**_summary(res, run), "budget": RESUMED_STEPS,
                    "resume_rows": [r for r in rows if r["kind"] == "resume"]}

        scenario("resume", resume)

        def version_mismatch() -> dict[str, Any]:
            t0 = time.perf_counter()
            try:
                train_with_actors(_tiny_config(SMALL_STEPS), tmp / "mismatch",
                                  ActorOptions(actors=2, learner_version="0.0.0+not-this-one", chunk_steps=20))
            except ClusterError as err:
                return {"error_line": str(err), "lines": len(str(err).splitlines()),
                        "wall_s": round(time.perf_counter() - t0, 2)}
            return {"error_line": None}

        scenario("version_mismatch", version_mismatch)

    out.write_text(json.dumps({"runs": runs, "wall_s": round(time.perf_counter() - t_all, 2)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
