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
from typing import TYPE_CHECKING

from models.torch_extra import is_missing_torch, torch_missing

if TYPE_CHECKING:
    from gcs_plugin.live_server import LiveConfig
    from sim.sitl.vehicle import SitlConfig


def _add_sim(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("sim", help="the simulated world")
    sim_sub = p.add_subparsers(dest="sim_command", required=True)
    view = sim_sub.add_parser("view", help="write PNGs of a world: top-down map with a flight, camera RGB and depth")
    view.add_argument("--world", default="Env-6", help="world name (Env-1..6, Train-01..12, ...) or a .toml path")
    view.add_argument("--out", type=Path, default=Path("uav-oa-view"), help="output folder (default: uav-oa-view)")
    view.add_argument("--policy", choices=("random", "straight"), default="random", help="who flies the trajectory")
    view.add_argument("--steps", type=int, default=300, help="longest flight drawn, in 0.2 s steps")
    view.add_argument("--poses", type=int, default=4, help="camera snapshots along the flight")
    view.add_argument("--seed", type=int, default=0)
    view.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    gen = sim_sub.add_parser("generate", help="regenerate the shipped world files from the catalog")
    gen.add_argument("--out", type=Path, default=None, help="folder (default: the package's sim/worlds)")
    cal = sim_sub.add_parser("calibrate", help="straight/random steps until collision in Env-1..6 vs the paper")
    cal.add_argument("--episodes", type=int, default=50)
    cal.add_argument("--seed", type=int, default=0)
    cal.add_argument("--worlds", nargs="+", default=["Env-1", "Env-2", "Env-3", "Env-4", "Env-5", "Env-6"])
    cal.add_argument("--json", action="store_true")
    lst = sim_sub.add_parser("list", help="list the shipped worlds")
    lst.add_argument("--json", action="store_true")


def _add_bench(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> argparse._SubParsersAction[
    argparse.ArgumentParser
]:
    p = sub.add_parser("bench", help="benchmarks (figures on this machine, baselines measured in the same run)")
    bench_sub = p.add_subparsers(dest="bench_command", required=True)
    s = bench_sub.add_parser("sim", help="environment steps/s, render and physics cost, pinned to one core")
    s.add_argument("--worlds", nargs="+", default=["Env-1", "Env-6"])
    s.add_argument("--steps", type=int, default=3000)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--no-pin", action="store_true", help="do not pin the process to one core")
    s.add_argument("--json", action="store_true")
    st = bench_sub.add_parser("stream", help="camera transports: glass-to-receive latency and delivered fps")
    st.add_argument("--duration", type=float, default=6.0, help="measured seconds per transport")
    st.add_argument("--load", type=int, default=1, help="busy processes standing in for the plugin (0: none)")
    st.add_argument("--json", action="store_true")
    ctl = bench_sub.add_parser("control", help="Q-network inference Hz (incremental, batch 1) and updates/s")
    ctl.add_argument("--steps", type=int, default=300, help="inference steps per timed round")
    ctl.add_argument("--rounds", type=int, default=5, help="timed rounds (the best and the median are reported)")
    ctl.add_argument("--updates", type=int, default=8, help="training updates per timed round")
    ctl.add_argument("--json", action="store_true")
    from gcs_plugin.cli_options import add_bench_pipeline_arguments as add_pipeline_arguments

    pl = bench_sub.add_parser("pipeline", help="frame -> command latency in process, glass-to-command over RTP")
    add_pipeline_arguments(pl)
    from gcs_plugin.cli_options import add_bench_live_arguments

    lv = bench_sub.add_parser("live", help="decision latency with a Foxglove client watching --live against none")
    add_bench_live_arguments(lv)
    return bench_sub


def _add_sitl(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "sitl",
        help="a PX4-like MAVLink vehicle with a camera stream over the simulated world",
        description="Starts world, vehicle and camera stream and prints where to connect: MAVSDK "
        "udpin://0.0.0.0:14540, a ground station on UDP 14550, RTP/H.264 video on UDP 5600 (SDP file "
        "printed) and JPEG/UDP on 5601. Runs until Ctrl-C/SIGTERM or --duration.",
    )
    p.add_argument("--world", default="Env-1", help="world name or .toml path (default Env-1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the start pose and the people")
    p.add_argument("--speedup", type=float, default=1.0,
                   help="simulated seconds per wall second for world and vehicle timers (keep <= 4 with MAVSDK)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    p.add_argument("--api-port", type=int, default=14540, help="offboard-API link (MAVSDK) remote port")
    p.add_argument("--api-local-port", type=int, default=14580,
                   help="local port the offboard-API link sends from (0: any free port)")
    p.add_argument("--bind-host", default="0.0.0.0", help="address the MAVLink links bind (127.0.0.1: loopback only)")
    p.add_argument("--gcs-port", type=int, default=14550, help="ground-station link remote port (0: none)")
    p.add_argument("--arming-delay-s", type=float, default=2.0,
                   help="arming is refused this long after boot, with PX4's preflight text (a stock PX4: ~35 s)")
    p.add_argument("--battery-capacity-ah", type=float, default=None,
                   help="capacity of the simulated 4S pack, Ah (default 5; a bigger pack lasts proportionally longer)")
    p.add_argument("--on-collision", choices=("crash", "respawn"), default="crash",
                   help="crash: motors off until a reboot, as PX4; respawn: put the armed vehicle back in the air at "
                        "its start and fly on (a simulation feature for long flights)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a PX4 parameter at start, over PX4's defaults (repeatable), e.g. COM_RCL_EXCEPT=4")
    _add_camera_options(p)


def _add_camera_options(p: argparse.ArgumentParser) -> None:
    """The camera stream's options, shared by ``sitl`` and ``cosim`` (same outputs, same defaults)."""
    p.add_argument("--camera-width", type=int, default=320)
    p.add_argument("--camera-height", type=int, default=240)
    p.add_argument("--fps", type=float, default=30.0, help="camera frames per second")
    p.add_argument("--rtp-port", type=int, default=5600, help="RTP/H.264 port (0: no RTP stream)")
    p.add_argument("--sdp", type=Path, default=None, help="where to write the SDP file for RTP receivers")
    p.add_argument("--jpeg-url", default="jpeg+udp://127.0.0.1:5601", help="JPEG/UDP destination ('' = off)")
    p.add_argument("--depth-url", default="", help="true-depth stream destination, e.g. depth+udp://127.0.0.1:5602")
    p.add_argument("--no-video", action="store_true", help="no camera stream at all")


def _add_cosim(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "cosim",
        help="a real autopilot (PX4 SITL) flies one of our worlds: its pose in, our camera out",
        description="Runs no dynamics of its own: follows the autopilot's pose from its ground-station link "
        "(asking for LOCAL_POSITION_NED and ATTITUDE_QUATERNION at 50 Hz), places it on the world's spawn "
        "pose at arming, streams the camera from that pose exactly as `uav-oa sitl` does (RTP/H.264 on 5600, "
        "JPEG/UDP on 5601) and detects collisions with the world. Runs until Ctrl-C/SIGTERM or --duration.",
    )
    p.add_argument("--world", default="Env-5", help="world name or .toml path (default Env-5)")
    p.add_argument("--autopilot", default="udpin://0.0.0.0:14550",
                   help="the autopilot's ground-station link (default udpin://0.0.0.0:14550, PX4 SITL's)")
    p.add_argument("--spawn", default=None,
                   help="x,y,yaw (m, m, rad) the vehicle stands on at arming (default: the world's spawn region)")
    p.add_argument("--on-collision", choices=("land", "hold", "none"), default="land",
                   help="what the autopilot is told on a collision (default land)")
    p.add_argument("--events", type=Path, default=None, help="JSON Lines of collisions, pose gaps and state")
    p.add_argument("--json", action="store_true", help="print a one-line JSON summary at exit")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--seed", type=int, default=0, help="seed of the people's walk")
    _add_camera_options(p)


def _add_fly(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "fly", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        help="fly a PX4 vehicle off-board from its camera: depth + controller -> velocity commands",
        description="Connects through MAVSDK, takes off to the avoidance altitude, avoids obstacles in offboard "
        "mode for --duration seconds under the safety supervisor, then lands. Ctrl-C, SIGTERM or the stop "
        "file land it at any time.",
    )
    p.add_argument("--url", default="udpin://0.0.0.0:14540", help="MAVSDK connection URL (serial, tcp, udp)")
    p.add_argument("--sysid", type=int, default=None, help="lock onto this autopilot system id (default: first)")
    p.add_argument("--video", default="jpeg+udp://0.0.0.0:5601",
                   help="camera: an .sdp (RTP/H.264), udp://, rtsp://, a file, /dev/videoN, or jpeg+udp://")
    p.add_argument("--depth-source", choices=("predicted", "true"), default="predicted",
                   help="depth from the network (default) or the SITL's true-depth stream")
    p.add_argument("--depth-url", default="depth+udp://0.0.0.0:5602", help="true-depth stream (--depth-source true)")
    p.add_argument("--camera-info", type=Path, default=None, metavar="FILE",
                   help="the camera's calibration (a ROS camera_info YAML or an OpenCV FileStorage, with its image "
                        "size): each frame is undistorted and remapped to the 90-degree camera the networks were "
                        "trained on; a camera narrower than that is refused (default: frames are centre-cropped)")
    p.add_argument("--policy", choices=("darqn", "drqn", "d3qn", "dqn", "straight", "random"), default="darqn")
    p.add_argument("--checkpoint", type=Path, default=None, help="controller weights (default: shipped)")
    p.add_argument("--int8", action="store_true",
                   help="the controller's encoder layer in int8 weights (faster step; off: fp32)")
    p.add_argument("--depth-checkpoint", type=Path, default=None, help="depth weights (default: shipped)")
    _add_backend_option(p)
    p.add_argument("--duration", type=float, default=60.0, help="seconds of avoidance before landing")
    p.add_argument("--max-flight-time", type=float, default=300.0,
                   help="the supervisor's limit: it lands after this many seconds of avoidance (raise it with "
                        "--duration for longer flights)")
    p.add_argument("--altitude", type=float, default=1.2, help="avoidance altitude (m)")
    p.add_argument("--stop-file", type=Path, default=None, help="land when this file appears")
    p.add_argument("--seed", type=int, default=None, help="seed of the random policy")
    p.add_argument("--bag", type=Path, default=None,
                   help="the flight's ROS 2 bag (MCAP) folder, which must not exist yet; it is created once the "
                        "vehicle is connected (default: uav-oa-flights/<date>-<time>)")
    p.add_argument("--no-bag", action="store_true", help="record no bag")
    from gcs_plugin.cli_options import add_live_arguments, add_record_argument

    add_record_argument(p)
    add_live_arguments(p)
    p.add_argument("--json", action="store_true", help="print the flight summary as one JSON line")
    _add_console_options(p)


def _add_backend_option(p: argparse.ArgumentParser) -> None:
    from models.backends import BACKENDS, DEFAULT_BACKEND

    p.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND,
                   help="runtime of the depth and control networks (default onnxruntime: faster on a CPU)")
    p.add_argument("--models", type=Path, default=None, metavar="DIR",
                   help="exported networks to fly with ONNX Runtime alone, a folder written by `uav-oa export onnx` "
                        "(default: the shipped ones beside models/weights/*.pt); a network given as a .pt checkpoint, "
                        "and --backend torch, fly with PyTorch instead (the torch extra)")


def _add_console_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--view", type=Path, default=None, metavar="DIR",
                   help="write ~1 PNG per second of camera | depth | Q-values | attention into DIR")
    p.add_argument("--quiet", action="store_true", help="no live status line on stderr")


def _add_demo(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    from gcs_plugin.cli_options import (
        DEMO_API_PORT,
        DEMO_DURATION_S,
        DEMO_OUT,
        DEMO_VIDEO_PORT,
        DEMO_WORLD,
        add_live_arguments,
        add_record_argument,
    )

    p = sub.add_parser(
        "demo",
        help="start a SITL, fly it with the shipped networks, land, summarise",
        description=f"Starts `uav-oa sitl` as a child process (loopback only: MAVSDK on UDP {DEMO_API_PORT}, "
        f"camera JPEG/UDP on {DEMO_VIDEO_PORT}), flies it with the depth network and the chosen controller for "
        "--duration seconds, lands, stops the SITL, and prints a summary with where the flight's bag and "
        "top-down trajectory PNG are. Ctrl-C or SIGTERM land first.",
    )
    p.add_argument("--world", default=DEMO_WORLD, help=f"world name or .toml path (default {DEMO_WORLD})")
    p.add_argument("--policy", choices=("darqn", "drqn", "d3qn", "dqn", "straight", "random"), default="darqn")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="controller weights instead of the shipped models/weights/<policy>.pt")
    p.add_argument("--duration", type=float, default=DEMO_DURATION_S, help="seconds of avoidance before landing")
    p.add_argument("--out", type=Path, default=None,
                   help=f"folder for the bag and the PNG (default: {DEMO_OUT}/<date>-<time>)")
    p.add_argument("--seed", type=int, default=0, help="seed of the SITL's start pose and people, and of random")
    p.add_argument("--api-port", type=int, default=DEMO_API_PORT, help="UDP port of the MAVSDK link")
    p.add_argument("--video-port", type=int, default=DEMO_VIDEO_PORT, help="UDP port of the JPEG camera stream")
    _add_backend_option(p)
    add_record_argument(p)
    add_live_arguments(p)
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    _add_console_options(p)


def _add_train(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> argparse._SubParsersAction[
    argparse.ArgumentParser
]:
    p = sub.add_parser("train", help="train the networks (resumable; runs span sessions)")
    train_sub = p.add_subparsers(dest="train_command", required=True)
    c = train_sub.add_parser("control", help="DQN / D3QN / DRQN / DARQN on the training curriculum")
    c.add_argument("--algo", choices=("dqn", "d3qn", "drqn", "darqn"), default="darqn")
    c.add_argument("--run-dir", type=Path, default=None,
                   help="default runs/control/<algo>-seed<seed>[-stall<N>]")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--env-steps", type=int, default=200_000, help="environment-step budget (same for every algo)")
    c.add_argument("--threads", type=int, default=1, help="torch threads (1 on a shared 2-core machine)")
    c.add_argument("--stall-steps", type=int, default=0,
                   help="end a training episode when the drone stayed inside a --stall-radius-m disc this many "
                        "steps (0 = off, the paper; see sim/stall.py)")
    c.add_argument("--stall-radius-m", type=float, default=2.0)
    c.add_argument("--init-from", type=Path, default=None,
                   help="start a new --run-dir from this run's newest checkpoint (or a checkpoints/step_* "
                        "folder); only the budget and the stall rule may differ")
    c.add_argument("--device", default="auto", help="auto (CUDA when present), cpu or cuda")
    c.add_argument("--no-progress", action="store_true")
    return train_sub


def _add_eval(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("eval", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
                       help="steps until collision in Env-1..6 and energy in the hallway (resumable)")
    p.add_argument("--policy", nargs="+", default=["straight", "random", "dqn", "d3qn", "drqn", "darqn"],
                   choices=("straight", "random", "dqn", "d3qn", "drqn", "darqn"))
    p.add_argument("--world", nargs="+", default=[f"Env-{i}" for i in range(1, 7)],
                   help="test worlds (names or .toml paths)")
    p.add_argument("--episodes", type=int, default=200, help="episodes per policy and world")
    p.add_argument("--seed", type=int, default=0,
                   help="evaluation seed: the start poses (episode i resets with seed * 1,000,000 + i)")
    p.add_argument("--seeds", type=int, nargs="+", default=None, metavar="S",
                   help="training seeds: the table per seed and across seeds, every seed on the same start poses "
                        "(results/control_eval_seeds.*; docs/results.md)")
    p.add_argument("--runs-root", type=Path, default=Path("runs/control"),
                   help="with --seeds: a seed's weights are the newest checkpoint of "
                        "<runs-root>/<algo>-seed<S>-stall50, unless the shipped file records that seed")
    p.add_argument("--seed-run", action="append", default=[], metavar="ALGO:SEED=PATH",
                   help="with --seeds: this run folder, checkpoint or .pt file is ALGO's weights for seed SEED")
    p.add_argument("--clean", action="store_true", help="clean depth instead of the paper's noisy depth")
    p.add_argument("--predicted-depth", action="store_true",
                   help="the shipped depth network on the rendered camera (what uav-oa fly flies on)")
    p.add_argument("--checkpoint", action="append", default=[], metavar="NAME=PATH",
                   help="weights of a network policy (default: shipped models/weights/NAME.pt)")
    p.add_argument("--depth-checkpoint", type=Path, default=None, metavar="PATH",
                   help="depth network of --predicted-depth (default: shipped models/weights/depth_g.pt)")
    p.add_argument("--no-energy", action="store_true", help="skip the energy hallway")
    p.add_argument("--energy-episodes", type=int, default=5, help="hallway flights per policy")
    p.add_argument("--max-steps", type=int, default=1000, help="episode truncation (paper: 1000)")
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder (default: results)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", action="store_true", help="print the results as one JSON line")


DESCRIPTION = (
    "Obstacle avoidance for a PX4 drone with one forward camera, run from a ground station: it turns the "
    "camera's images into depth, decides every 0.2 s to fly straight, turn left or turn right, and flies the "
    "drone in offboard mode, landing it when anything goes wrong. It also simulates the drone and its worlds, "
    "trains and evaluates the networks, and analyses recorded flights. Start with 'uav-oa demo'."
)
"""What ``uav-oa --help`` says, in plain words."""
VERBOSE_HELP = "on an error, also print what caused it (the underlying errors and where they came from)"


def build_parser() -> argparse.ArgumentParser:
    """The whole command line."""
    parser = argparse.ArgumentParser(prog="uav-oa", description=DESCRIPTION)
    parser.add_argument("--verbose", action="store_true", help=VERBOSE_HELP)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_sim(sub)
    bench_sub = _add_bench(sub)
    _add_sitl(sub)
    _add_cosim(sub)
    _add_fly(sub)
    _add_demo(sub)
    train_sub = _add_train(sub)
    _add_eval(sub)
    from models.depth.cli import add_depth_commands

    dataset_sub = sub.add_parser("dataset", help="export training data").add_subparsers(
        dest="dataset_command", required=True)
    depth_sub = sub.add_parser("depth", help="the depth network: predict, evaluate, ship").add_subparsers(
        dest="depth_command", required=True)
    add_depth_commands(train_sub, dataset_sub, depth_sub, bench_sub)
    from models.exported.cli import add_export_commands

    add_export_commands(sub)
    control_sub = sub.add_parser("control", help="the control networks: ship trained weights").add_subparsers(
        dest="control_command", required=True)
    ship = control_sub.add_parser("ship", help="a training run's newest checkpoint -> models/weights/<algo>.pt (fp16)")
    ship.add_argument("source", type=Path, help="a run folder (runs/control/<algo>-seed<s>) or a checkpoint folder")
    ship.add_argument("--algo", choices=("dqn", "d3qn", "drqn", "darqn"), default=None,
                      help="refuse a checkpoint of another network")
    ship.add_argument("--out", type=Path, default=None, help="default: the package's models/weights/<algo>.pt")
    pick = control_sub.add_parser("pick-seed", help="which training seed of each network ships, by the rule of "
                                  "docs/training.md on the runs' training-world evaluations (never the test worlds)")
    pick.add_argument("runs", type=Path, nargs="+", help="run folders, e.g. runs/control/*-stall50 (any networks)")
    pick.add_argument("--last", type=int, default=5, help="evaluations averaged, the newest (default 5)")
    pick.add_argument("--json", action="store_true", help="print the picks as one JSON line")
    from gcs_plugin.analysis.cli import add_analyze_parser

    add_analyze_parser(sub)
    _accept_verbose_anywhere(parser)
    return parser


def _accept_verbose_anywhere(parser: argparse.ArgumentParser) -> None:
    """``--verbose`` after any subcommand too (``uav-oa fly ... --verbose``); SUPPRESS keeps the top-level value
    when a subcommand does not repeat it."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                child.add_argument("--verbose", action="store_true", default=argparse.SUPPRESS, help=VERBOSE_HELP)
                _accept_verbose_anywhere(child)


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
        return _run_sitl(args)
    if args.command == "cosim":
        return _run_cosim(args)
    if args.command == "fly":
        return _run_fly(args)
    if args.command == "demo":
        from gcs_plugin.demo import DemoConfig
        from gcs_plugin.demo import main as demo_main

        dcfg = DemoConfig(world=args.world, policy=args.policy, checkpoint=args.checkpoint, duration_s=args.duration,
                          out=args.out, seed=args.seed, view=args.view, status=not args.quiet,
                          api_port=args.api_port, video_port=args.video_port, backend=args.backend, models=args.models,
                          record=args.record, live=_live_config(args))
        return demo_main(dcfg, as_json=args.json)
    if args.command == "export":  # export onnx, the one export subcommand
        from models.exported.export import main as export_main

        return export_main(args)
    if args.command == "analyze":
        from gcs_plugin.analysis.cli import main_analyze

        return main_analyze(args)
    if args.command == "train" and args.train_command == "control":
        from models.control.trainer import TrainConfig
        from models.control.trainer import main as train_main

        stage = f"-stall{args.stall_steps}" if args.stall_steps else ""
        run_dir = args.run_dir or Path("runs") / "control" / f"{args.algo}-seed{args.seed}{stage}"
        tcfg = TrainConfig(algo=args.algo, seed=args.seed, total_env_steps=_positive("env-steps", args.env_steps),
                           torch_threads=args.threads, device=args.device, progress=not args.no_progress,
                           stall_steps=args.stall_steps, stall_radius_m=args.stall_radius_m)
        if args.init_from is not None and run_dir.resolve() == args.init_from.resolve():
            raise ValueError("--init-from must name another run than --run-dir (it is left as it was)")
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
        if args.seeds is not None:
            from models.evaluation.seeds import main as seeds_main

            if checkpoints:
                raise ValueError("--checkpoint names one set of weights; with --seeds use --seed-run ALGO:SEED=PATH")
            return seeds_main(ecfg, args.seeds, args.runs_root, args.seed_run, args.out, as_json=args.json)
        if args.seed_run:
            raise ValueError("--seed-run needs --seeds")
        return eval_main(ecfg, args.out, as_json=args.json)
    if args.command == "bench" and args.bench_command == "control":
        import json

        from models.control.bench import bench_control

        bres = bench_control(steps=_positive("steps", args.steps), rounds=_positive("rounds", args.rounds),
                             updates=_positive("updates", args.updates))
        print(json.dumps(bres) if args.json else json.dumps(bres, indent=2))
        return 0
    if args.command == "control" and args.control_command == "pick-seed":
        from models.control.pick_seed import main as pick_main

        return pick_main(args.runs, _positive("last", args.last), as_json=args.json)
    if args.command == "control" and args.control_command == "ship":
        import json

        from models.control.ship import ship_policy

        shipped = ship_policy(args.source, args.algo, args.out)
        print(json.dumps({"shipped": str(shipped), "bytes": shipped.stat().st_size}))
        return 0
    if args.command == "bench" and args.bench_command == "pipeline":
        from gcs_plugin.bench_pipeline import run as bench_pipeline_run

        return bench_pipeline_run(args)
    if args.command == "bench" and args.bench_command == "live":
        from gcs_plugin.bench_live import run as bench_live_run

        return bench_live_run(args)
    if args.command == "bench" and args.bench_command == "stream":
        import json

        from gcs_plugin.bench_stream import measure_transports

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


def _live_config(args: argparse.Namespace) -> LiveConfig | None:
    """``--live`` and ``--live-image-hz``, checked (one error line each); None without ``--live``."""
    if args.live is None:
        if args.live_image_hz is not None:
            raise ValueError("--live-image-hz needs --live")
        return None
    import math

    from gcs_plugin.cli_options import LIVE_IMAGE_HZ

    # deferred: the live server loads the Foxglove SDK, which `uav-oa --help` does not need
    from gcs_plugin.live_address import parse_live_address
    from gcs_plugin.live_server import LiveConfig

    hz = LIVE_IMAGE_HZ if args.live_image_hz is None else args.live_image_hz
    if not (math.isfinite(hz) and hz > 0):
        raise ValueError(f"--live-image-hz must be a number of Hz > 0, got {hz}")
    return LiveConfig(address=parse_live_address(args.live), image_hz=hz)


def _flight_bag(args: argparse.Namespace) -> Path | None:
    """``--bag``, else a new timestamped folder under ``uav-oa-flights/``; None with ``--no-bag``."""
    if args.no_bag:
        if args.bag is not None:
            raise ValueError("--bag and --no-bag contradict each other")
        return None
    if args.bag is not None:
        return Path(args.bag)
    import time

    return Path("uav-oa-flights") / time.strftime("%Y%m%d-%H%M%S")


def _run_fly(args: argparse.Namespace) -> int:
    import asyncio
    import json
    import threading

    from flight.commands import CommandConfig
    from flight.safety import SupervisorConfig
    from gcs_plugin.console import FlightConsole
    from gcs_plugin.fly import PILOT_TOOK_OVER, FlyConfig, install_signal_stop, run_flight
    from gcs_plugin.link import LinkConfig

    if not (args.duration > 0 and args.duration < 1e6):
        raise ValueError(f"--duration must be > 0 seconds, got {args.duration}")
    if not (args.max_flight_time > 0 and args.max_flight_time < 1e6):
        raise ValueError(f"--max-flight-time must be > 0 seconds, got {args.max_flight_time}")
    camera_fit = None
    if args.camera_info is not None:
        if args.depth_source == "true":
            raise ValueError("--camera-info remaps a colour camera; --depth-source true flies the SITL's depth stream")
        # deferred with the rest of fly: it loads OpenCV, which `uav-oa --help` does not need
        from gcs_plugin.camera_info import load_camera_fit

        camera_fit = load_camera_fit(args.camera_info)  # refused here, before anything connects
    cfg = FlyConfig(
        link=LinkConfig(url=args.url, sysid=args.sysid), video_url=args.video, depth_source=args.depth_source,
        depth_url=args.depth_url, policy=args.policy, checkpoint=args.checkpoint, int8=args.int8,
        depth_checkpoint=args.depth_checkpoint, backend=args.backend, models=args.models, duration_s=args.duration,
        commands=CommandConfig(altitude_m=args.altitude), stop_file=args.stop_file, seed=args.seed,
        bag=_flight_bag(args), supervisor=SupervisorConfig(max_flight_time_s=args.max_flight_time),
        record=args.record, camera_fit=camera_fit, live=_live_config(args),
    )
    stop = threading.Event()
    restore = install_signal_stop(stop)
    try:
        with FlightConsole(status=not args.quiet, view_dir=args.view) as console:
            summary = asyncio.run(run_flight(cfg, console.hooks(stop)))
    finally:
        restore()
    result = summary.as_dict()
    if args.json:
        print(json.dumps(result))
    else:
        for key in ("steps", "collisions", "distance_m", "latency_ms_p50", "latency_ms_p99", "end_reason", "landed"):
            print(f"{key}: {result[key]}")
        if summary.bag is not None:
            print(f"bag: {summary.bag} ({summary.bag_mb} MB, {summary.bag_mb_per_min} MB per minute, "
                  f"--record {summary.record})")
    if summary.end_reason == PILOT_TOOK_OVER:  # the pilot's flight now: nothing of ours failed
        if not summary.landed:
            print("uav-oa: the pilot has the vehicle; it was still armed when recording stopped", file=sys.stderr)
        return 0
    if not summary.landed:
        print("uav-oa: the landing was never confirmed (no disarm seen): check the vehicle", file=sys.stderr)
        return 3
    return 0


def _param(item: str) -> tuple[str, float]:
    name, sep, value = item.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name.strip(), float(value)
    except ValueError:
        raise ValueError(f"--param {item!r}: expected NAME=VALUE with a number, e.g. COM_RCL_EXCEPT=4") from None


def sitl_config(args: argparse.Namespace) -> SitlConfig:
    """The vehicle ``uav-oa sitl ARGS`` runs (the camera stream aside)."""
    import math

    from sim.battery import BatteryConfig
    from sim.sitl.px4 import CommanderConfig
    from sim.sitl.vehicle import SitlConfig

    capacity = args.battery_capacity_ah
    if capacity is not None and not (math.isfinite(capacity) and 1e-3 <= capacity <= 1000.0):
        raise ValueError(f"--battery-capacity-ah must be a number of Ah in [0.001, 1000], got {capacity}")
    return SitlConfig(world=args.world, seed=args.seed, speedup=args.speedup, api_port=args.api_port,
                      api_local_port=args.api_local_port, bind_host=args.bind_host, gcs_port=args.gcs_port or None,
                      params=tuple(_param(item) for item in args.param),
                      commander=CommanderConfig(arming_delay_s=args.arming_delay_s),
                      battery=BatteryConfig() if capacity is None else BatteryConfig(capacity_ah=capacity),
                      on_collision=args.on_collision)


def _run_sitl(args: argparse.Namespace) -> int:
    from sim.sitl.runner import run_sitl
    from sim.stream.service import CameraStreamConfig, CameraStreamer, camera_service

    cfg = sitl_config(args)
    services = []
    if not args.no_video:
        cam = CameraStreamConfig(
            width=args.camera_width, height=args.camera_height, fps=args.fps,
            rtp_port=args.rtp_port or None, sdp_path=args.sdp,
            jpeg_url=args.jpeg_url or None, depth_url=args.depth_url or None,
        )

        def announce(streamer: CameraStreamer) -> None:
            for line in streamer.describe():
                print(line, flush=True)

        services.append(camera_service(cam, on_start=announce))
    return run_sitl(cfg, duration_s=args.duration, services=services)


def _run_cosim(args: argparse.Namespace) -> int:
    import json
    import signal
    import threading

    from sim.cosim.run import CosimConfig, parse_spawn, run_cosim
    from sim.stream.service import CameraStreamConfig

    cam = CameraStreamConfig(width=args.camera_width, height=args.camera_height, fps=args.fps,
                             rtp_port=None if args.no_video else (args.rtp_port or None), sdp_path=args.sdp,
                             jpeg_url=None if args.no_video else (args.jpeg_url or None),
                             depth_url=None if args.no_video else (args.depth_url or None))
    cfg = CosimConfig(world=args.world, autopilot=args.autopilot,
                      spawn=None if args.spawn is None else parse_spawn(args.spawn), on_collision=args.on_collision,
                      events=args.events, duration_s=args.duration, camera=cam, seed=args.seed)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())

    def announce(cosim: object) -> None:
        streamer = getattr(cosim, "streamer", None)
        print(f"cosim: following {args.autopilot} in {args.world}", flush=True)
        for line in [] if streamer is None else streamer.describe():
            print(line, flush=True)

    summary = run_cosim(cfg, stop, on_start=announce)
    if args.json:
        print(json.dumps(summary), flush=True)
    return 0


_USER_ERRORS = {"bags.errors": "BagError", "flight.errors": "FlightError", "sim.errors": "SimError",
                "gcs_plugin.errors": "PluginError", "models.depth.errors": "DepthError",
                "models.control.errors": "ControlError", "models.exported.errors": "ExportError"}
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
