"""``uav-oa``: one console script, thin parsers over importable ``main(config)`` functions.

Subcommands import their modules lazily so ``uav-oa sim view`` does not pay for MAVSDK or torch.
Every ``--json`` output is one JSON object on one line, the last line on stdout; logs go to stderr.
User errors (a bad world file, a bad option value) print one ``error:`` line and exit with 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from models.torch_extra import is_missing_torch, torch_missing
from uav_oa.cli_parser import build_parser
from uav_oa.vehicle_commands import live_config, run_cosim_command, run_fly, run_sitl_command


def _positive(name: str, value: int) -> int:
    if value <= 0:
        raise ValueError(f"--{name} must be > 0, got {value}")
    return value


def _non_negative(name: str, value: int) -> int:
    if value < 0:
        raise ValueError(f"--{name} must be >= 0, got {value}")
    return value


def _dispatch(args: argparse.Namespace) -> int:
    depth_main = getattr(args, "depth_main", None)
    if depth_main is not None:  # uav-oa train/dataset/bench depth, uav-oa depth ...
        return int(depth_main(args))
    if args.command == "sim":
        if args.sim_command == "view":
            from sim.view import ViewConfig
            from sim.view import main as view_main

            cfg = ViewConfig(world=args.world, out=args.out, policy=args.policy,
                             steps=_positive("steps", args.steps), poses=_positive("poses", args.poses),
                             seed=args.seed)
            return view_main(cfg, as_json=args.json)
        if args.sim_command == "generate":
            from sim.worlds.catalog import regenerate_all

            written = regenerate_all(args.out)
            print(f"wrote {len(written)} world files", file=sys.stderr)
            return 0
        if args.sim_command == "calibrate":
            from sim.calibrate import CalibrateConfig
            from sim.calibrate import main as calibrate_main

            ccfg = CalibrateConfig(episodes=_positive("episodes", args.episodes), seed=args.seed,
                                   worlds=tuple(args.worlds))
            return calibrate_main(ccfg, as_json=args.json)
        if args.sim_command == "list":
            import json

            from sim.worlds.catalog import CATALOG

            if args.json:
                print(json.dumps({"worlds": list(CATALOG)}))
            else:
                for name in CATALOG:
                    print(f"UavOA/{name}-v0")
            return 0
    if args.command == "sitl":
        return run_sitl_command(args)
    if args.command == "cosim":
        return run_cosim_command(args)
    if args.command == "fly":
        return run_fly(args)
    if args.command == "demo":
        from uav_oa.demo import DemoConfig
        from uav_oa.demo import main as demo_main

        dcfg = DemoConfig(world=args.world, policy=args.policy, checkpoint=args.checkpoint, duration_s=args.duration,
                          out=args.out, seed=args.seed, view=args.view, status=not args.quiet,
                          api_port=args.api_port, video_port=args.video_port, backend=args.backend, models=args.models,
                          record=args.record, live=live_config(args))
        return demo_main(dcfg, as_json=args.json)
    if args.command == "export":  # export onnx, the one export subcommand
        from models.exported.export import main as export_main

        return export_main(args)
    if args.command == "analyze":
        from uav_oa.analyze_cli import main_analyze

        return main_analyze(args)
    if args.command == "train" and args.train_command == "control":
        from models.control.trainer import TrainConfig
        from models.control.trainer import main as train_main

        stage = f"-stall{args.stall_steps}" if args.stall_steps else ""
        run_dir = args.run_dir or Path("runs") / "control" / f"{args.algo}-seed{args.seed}{stage}"
        tcfg = TrainConfig(algo=args.algo, seed=args.seed, total_env_steps=_positive("env-steps", args.env_steps),
                           torch_threads=args.threads, device=args.device, progress=not args.no_progress,
                           stall_steps=args.stall_steps, stall_radius_m=args.stall_radius_m,
                           train_frequency=_positive("replay-ratio", args.replay_ratio))
        if args.init_from is not None and run_dir.resolve() == args.init_from.resolve():
            raise ValueError("--init-from must name another run than --run-dir (it is left as it was)")
        from models.cluster.options import ray_options

        ray = ray_options(args)
        if args.actors is not None:
            from models.cluster.actor_training import ActorOptions
            from models.cluster.actor_training import main as actors_main
            from models.cluster.session import RayOptions

            aopts = ActorOptions(actors=args.actors, ray=ray or RayOptions(), sync_every=args.sync_every)
            return actors_main(tcfg, run_dir, aopts, args.init_from)
        if ray is not None:
            raise ValueError("--ray needs --actors N (training without actors runs in this process)")
        return train_main(tcfg, run_dir, args.init_from)
    if args.command == "eval":
        from models.evaluation.run import EvalConfig
        from models.evaluation.run import main as eval_main
        from models.named_paths import parse_named_paths

        checkpoints = parse_named_paths(args.checkpoint)
        if args.depth_checkpoint is not None and not args.predicted_depth:
            raise ValueError("--depth-checkpoint needs --predicted-depth (only then does a depth network fly)")
        ecfg = EvalConfig(policies=tuple(args.policy), worlds=tuple(args.world),
                          episodes=_positive("episodes", args.episodes), seed=_non_negative("seed", args.seed),
                          noise=not args.clean,
                          predicted_depth=args.predicted_depth, depth_checkpoint=args.depth_checkpoint,
                          checkpoints=checkpoints, energy=not args.no_energy, progress=not args.no_progress,
                          energy_episodes=_positive("energy-episodes", args.energy_episodes),
                          max_episode_steps=_positive("max-steps", args.max_steps))
        from models.cluster.options import ray_options

        if args.seeds is not None:
            from models.evaluation.seeds import main as seeds_main

            if checkpoints:
                raise ValueError("--checkpoint names one set of weights; with --seeds use --seed-run ALGO:SEED=PATH")
            return seeds_main(ecfg, args.seeds, args.runs_root, args.seed_run, args.out, as_json=args.json,
                              ray=ray_options(args))
        if args.seed_run:
            raise ValueError("--seed-run needs --seeds")
        return eval_main(ecfg, args.out, as_json=args.json, ray=ray_options(args))
    if args.command == "bench" and args.bench_command == "control":
        import json

        from models.control.bench import bench_control

        bres = bench_control(steps=_positive("steps", args.steps), rounds=_positive("rounds", args.rounds),
                             updates=_positive("updates", args.updates))
        print(json.dumps(bres) if args.json else json.dumps(bres, indent=2))
        return 0
    if args.command == "control" and args.control_command == "pick-seed":
        from models.evaluation.pick_seed import main as pick_main

        return pick_main(args.policy, args.seeds, args.runs_root, args.seed_run, args.episodes, args.max_steps,
                         as_json=args.json, progress=not args.no_progress)
    if args.command == "control" and args.control_command == "ship":
        import json

        from models.control.ship import ship_policy

        shipped = ship_policy(args.source, args.algo, args.out)
        print(json.dumps({"shipped": str(shipped), "bytes": shipped.stat().st_size}))
        return 0
    if args.command == "bench" and args.bench_command == "pipeline":
        from uav_oa.bench_pipeline import run as bench_pipeline_run

        return bench_pipeline_run(args)
    if args.command == "bench" and args.bench_command == "ray":
        from uav_oa.bench_ray import run as bench_ray_run

        return bench_ray_run(args)
    if args.command == "bench" and args.bench_command == "live":
        from uav_oa.bench_live import run as bench_live_run

        return bench_live_run(args)
    if args.command == "bench" and args.bench_command == "stream":
        import json

        from uav_oa.bench_stream import measure_transports

        result = measure_transports(duration_s=args.duration, cpu_load=max(0, args.load))
        if args.json:
            print(json.dumps(result))
        else:
            print(json.dumps(result, indent=2))
        return 0
    if args.command == "bench" and args.bench_command == "sim":
        from sim.bench import BenchSimConfig
        from sim.bench import main as bench_main

        bcfg = BenchSimConfig(worlds=tuple(args.worlds), steps=_positive("steps", args.steps), seed=args.seed,
                              pin_core=not args.no_pin)
        return bench_main(bcfg, as_json=args.json)
    raise AssertionError(f"unhandled command {args}")  # argparse guarantees a known subcommand


_USER_ERRORS = {"bags.errors": "BagError", "flight.errors": "FlightError", "sim.errors": "SimError",
                "gcs_plugin.errors": "PluginError", "models.depth.errors": "DepthError",
                "models.control.errors": "ControlError", "models.exported.errors": "ExportError",
                "models.cluster.errors": "ClusterError"}
"""The packages' base error classes, by module."""


def _user_error(err: BaseException) -> bool:
    """A bad input the user can fix (one ``uav-oa: error:`` line), not a bug. The error classes are looked up
    among the modules already loaded, never imported: an error of a module that was never imported cannot be
    one of its errors, and importing ``models.control`` here would load torch (1.2 s, and missing where only
    the exported networks are installed)."""
    classes = tuple(getattr(sys.modules[m], name) for m, name in _USER_ERRORS.items() if m in sys.modules)
    return isinstance(err, (*classes, ValueError, FileNotFoundError))


def _command(args: argparse.Namespace) -> str:
    """``uav-oa`` and the subcommands that ran, e.g. ``uav-oa train control``."""
    words = [args.command]
    for attr in ("sim_command", "bench_command", "train_command", "export_command", "dataset_command",
                 "depth_command", "control_command"):
        if isinstance(getattr(args, attr, None), str):
            words.append(getattr(args, attr))
    return "uav-oa " + " ".join(words)


def _print_causes(err: BaseException) -> None:
    """The error's traceback with its chained causes (a library's own message, e.g. PyTorch's), for ``--verbose``."""
    import traceback

    print("uav-oa: the error in full (--verbose):", file=sys.stderr)
    traceback.print_exception(err, file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Console-script entry point."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return _dispatch(args)
    except Exception as err:
        if is_missing_torch(err):  # training, export, evaluation, benchmarks: PyTorch is the torch extra
            print(f"uav-oa: error: {torch_missing(_command(args))}", file=sys.stderr)
            return 2
        if not _user_error(err):
            raise
        print(f"uav-oa: error: {err}", file=sys.stderr)
        if args.verbose:
            _print_causes(err)
        return 2
    except KeyboardInterrupt:
        print("uav-oa: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
