"""The ``uav-oa`` argument parser: every subcommand, flag and default (the packages add their own subcommands:
``models.depth.cli``, ``models.exported.cli``, ``uav_oa.analyze_cli``). No command runs here."""

from __future__ import annotations

import argparse
from pathlib import Path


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
    from uav_oa.cli_options import add_bench_pipeline_arguments as add_pipeline_arguments

    pl = bench_sub.add_parser("pipeline", help="frame -> command latency in process, glass-to-command over RTP")
    add_pipeline_arguments(pl)
    from uav_oa.cli_options import add_bench_live_arguments

    lv = bench_sub.add_parser("live", help="decision latency with a Foxglove client watching --live against none")
    add_bench_live_arguments(lv)
    from uav_oa.bench_ray import add_bench_ray_arguments

    ry = bench_sub.add_parser("ray", help="evaluation episodes/s on Ray with 1 and 2 workers against this process")
    add_bench_ray_arguments(ry)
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
    from uav_oa.cli_options import add_live_arguments, add_record_argument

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
    from uav_oa.cli_options import (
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
    c.add_argument("--replay-ratio", type=int, default=4, metavar="STEPS",
                   help="env steps per learner update (default 4, the trainer's as ever; docs/training.md)")
    c.add_argument("--actors", type=int, default=None, metavar="N",
                   help="collect experience with N actor processes on Ray (Ape-X epsilon ladder), one central "
                        "replay and learner; not bit-exact (docs/training.md#actor-training). Default: one process")
    c.add_argument("--sync-every", type=int, default=100, metavar="K",
                   help="with --actors: learner updates between weight publications to the actors (default 100)")
    from models.cluster.options import add_ray_arguments

    add_ray_arguments(c, "the actors (with --actors)", promise="not bit-exact: actors run in parallel")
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
    from models.cluster.options import add_ray_arguments

    add_ray_arguments(p, "the episodes")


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
                                  "docs/training.md: each seed's weights flown in the training worlds (never the "
                                  "test worlds)")
    pick.add_argument("--policy", nargs="+", default=["dqn", "d3qn", "drqn", "darqn"],
                      choices=("dqn", "d3qn", "drqn", "darqn"), help="networks (default: all four)")
    pick.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], metavar="S",
                      help="training seeds (default 0 1 2)")
    pick.add_argument("--runs-root", type=Path, default=Path("runs/control"),
                      help="a seed's weights are the newest checkpoint of <runs-root>/<algo>-seed<S>-stall50, unless "
                           "the shipped file records that seed (as uav-oa eval --seeds finds them)")
    pick.add_argument("--seed-run", action="append", default=[], metavar="ALGO:SEED=PATH",
                      help="this run folder, checkpoint or .pt file is ALGO's weights for seed SEED")
    pick.add_argument("--episodes", type=int, default=10, help="episodes per training world (the rule: 10)")
    pick.add_argument("--max-steps", type=int, default=None, help="episode limit (the rule: the paper's 1000)")
    pick.add_argument("--no-progress", action="store_true")
    pick.add_argument("--json", action="store_true", help="print the picks as one JSON line")
    from uav_oa.analyze_cli import add_analyze_parser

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
