"""``uav-oa analyze BAG...``: the command line of bag analysis (mounted by :mod:`uav_oa.cli`).

``add_analyze_parser(subparsers)`` adds the subcommand; ``main_analyze(args)`` runs it and returns the
exit status: 0, or 2 after one ``error:`` line on stderr for a user error (bad bag, bad option, missing
checkpoint). ``--json`` prints one JSON line, the last on stdout (keys: :mod:`~.report`); the Markdown
report goes only to ``--report PATH``; what was skipped is listed in both and on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flight.errors import FlightError
from gcs_plugin.analysis.errors import AnalysisError
from gcs_plugin.analysis.names import KINDS, POLICIES

if TYPE_CHECKING:
    from bags.reader import Bag

PROG = "uav-oa analyze"


def add_analyze_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> argparse.ArgumentParser:
    """Add ``analyze`` to ``uav-oa``'s subcommands; returns its parser."""
    p = subparsers.add_parser(
        "analyze",
        help="analyse flight bags (ROS 1 .bag, ROS 2 .db3/.mcap/folder): metrics, report, plots, replay",
        description="Reads any ROS 1 or ROS 2 bag (the parts of one recording) with the message definitions "
        "stored in it, finds camera, depth, command, odometry/pose, battery (and our) topics by type, and "
        "measures the flight. Convert between ROS 1 and ROS 2 with rosbags-convert.",
    )
    p.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="bag file(s) or ROS 2 bag folder")
    p.add_argument("--list", action="store_true", help="print topics, types, counts, rates and time span, then stop")
    p.add_argument("--topic", action="append", default=[], metavar="KIND=NAME",
                   help=f"use topic NAME as KIND (repeatable); kinds: {', '.join(KINDS)}")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line (last on stdout)")
    p.add_argument("--report", type=Path, default=None, metavar="PATH", help="write a Markdown report to PATH")
    p.add_argument("--plots", type=Path, default=None, metavar="DIR", help="write PNG plots into DIR")
    p.add_argument("--frames", default=None, metavar="T,T,...",
                   help="times (s from the bag's start) of the frame strip (default: 5 evenly spaced)")
    p.add_argument("--replay", action="store_true",
                   help="run the camera frames through a depth source and --policy, compare with the recorded actions")
    p.add_argument("--policy", default="darqn", metavar="NAME",
                   help=f"controller of --replay: {', '.join(POLICIES)} (default darqn; networks need --checkpoint)")
    p.add_argument("--checkpoint", type=Path, default=None, metavar="PATH", help="control network checkpoint")
    p.add_argument("--depth", choices=("network", "recorded"), default="network",
                   help="depth source of --replay: the depth network (default) or the bag's depth topic")
    p.add_argument("--depth-checkpoint", type=Path, default=None, metavar="PATH",
                   help="depth network checkpoint (default: the estimator's own default)")
    p.add_argument("--seed", type=int, default=0, help="seed of --policy random")
    p.add_argument("--no-progress", action="store_true", help="no progress bar during --replay")
    return p


def _times(text: str | None) -> list[float] | None:
    if not text:
        return None
    try:
        return [float(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise AnalysisError(f"--frames {text!r}: expected comma-separated seconds, e.g. 1.5,10,20") from None


def _analyze(
    bag: Bag, args: argparse.Namespace, overrides: dict[str, str], prepared: dict[str, Any]
) -> dict[str, Any]:
    # deferred to the subcommand: metrics/plots load scipy and matplotlib (0.5-0.7 s), replay torch (1.2 s)
    from gcs_plugin.analysis.metrics import compute
    from gcs_plugin.analysis.report import summary
    from gcs_plugin.analysis.series import load_flight

    data = load_flight(bag, overrides)
    if data.start_ns is None:
        raise AnalysisError(f"{bag.name}: the bag holds no messages (empty bag)" + _extra(data.skipped))
    if not any(k in data.kinds for k in ("camera", "depth")):
        data.skipped.append("no camera or depth image topic: camera fps, clearance, frames and replay unavailable")
    metrics = compute(data)
    replayed = None
    if args.replay:
        from gcs_plugin.analysis.replay import recorded_depth, replay

        if args.depth == "recorded":
            depth: Any = recorded_depth(bag, data)
            frame_depth, depth_name = True, "the bag's depth topic"
        else:
            depth, frame_depth, depth_name = prepared["depth"], False, "the depth network"
        replayed = replay(
            bag, data, depth, prepared["controller"], controller_name=args.policy, depth_name=depth_name,
            frame_depth=frame_depth, progress=not args.no_progress,
        )
    plots: list[Path] = []
    if args.plots is not None:
        from gcs_plugin.analysis.plots import write_plots

        plots = write_plots(bag, data, args.plots, _times(args.frames), prepared.get("depth"))
    return summary(data, metrics, replayed, plots)


def _extra(skipped: list[str]) -> str:
    return f" ({'; '.join(skipped)})" if skipped else ""


def _window_line(result: dict[str, Any]) -> str:
    w = result.get("flight_window")
    if not w:
        return "flight window: the whole bag (it records no arming)"
    start, end = result["flight_window_s"]
    left = "n/a" if w["left_out_s"] is None else f"{w['left_out_s']:.1f} s"
    stretches = len(w["intervals_s"])
    return (f"flight window: armed {start:.1f}..{end:.1f} s ({w['source']}; {stretches} armed stretch(es)); "
            f"left out {left} and {w['left_out_odometry']} odometry messages on the ground")


def _human(result: dict[str, Any]) -> str:
    def f(key: str, unit: str = "", digits: int = 3) -> str:
        v = result.get(key)
        return "n/a" if v is None else (f"{v:.{digits}f}{unit}" if isinstance(v, float) else f"{v}{unit}")

    lines = [
        f"bag: {result['bag']} (ROS {result['ros_version']}, {result['messages']} messages, {f('duration_s', ' s')})",
        "topics: " + ", ".join(f"{k}={v}" for k, v in result["topics"].items()),
        _window_line(result),
        f"path {f('path_length_m', ' m')} horizontal ({f('path_length_3d_m', ' m')} in 3-D), speed mean "
        f"{f('speed_mean_m_s', ' m/s')}, altitude {f('altitude_min_m', ' m')}..{f('altitude_max_m', ' m')}",
        f"energy {f('energy_wh', ' Wh', 4)}, {f('energy_wh_per_m', ' Wh/m', 4)}; wobbles {f('wobble_count')}; "
        f"collisions {f('collisions')}; min clearance {f('min_clearance_m', ' m')}",
        f"camera {f('camera_frames')} frames at {f('camera_fps', ' fps', 1)}, {f('camera_gaps')} gaps; "
        f"commands at {f('command_rate_hz', ' Hz', 1)}; latency p50 {f('latency_ms_p50', ' ms', 1)}",
    ]
    rp = result.get("replay")
    if rp:
        agree = "n/a" if rp["agreement_pct"] is None else f"{rp['agreement_pct']:.1f} %"
        lines.append(f"replay {rp['controller']}: agreement {agree} over {rp['compared']} decisions")
    sv = result.get("salvage")
    if sv and sv["expected"] is None:
        lines.append(f"salvaged: {sv['read']} messages read, the total is unknown")
    elif sv:
        lines.append(f"salvaged: {sv['read']} of {sv['expected']} messages read, {sv['lost']} lost "
                     f"(total from the {sv['source_of_expected']})")
    lines += [f"warning: {w}" for w in result.get("warnings", [])]
    lines += [f"skipped: {s}" for s in result["skipped"]]
    return "\n".join(lines)


def main_analyze(args: argparse.Namespace) -> int:
    """Run ``uav-oa analyze`` for parsed ``args``; 0, or 2 on a user error (one line on stderr)."""
    try:
        return _main(args)
    except (AnalysisError, FlightError, ValueError, OSError) as err:
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2


def _main(args: argparse.Namespace) -> int:
    # deferred to the subcommand: --help loads none of the bag readers or torch
    from bags.kinds import parse_topic_overrides
    from bags.reader import read_bag
    from gcs_plugin.analysis import report

    overrides = parse_topic_overrides(args.topic)
    if args.list:
        def lst(bag: Bag) -> tuple[str, list[str], list[str]]:
            text = report.listing(bag.name, bag.summaries(), bag.start_ns, bag.end_ns)
            return text, bag.finish(), list(bag.warnings)

        text, skipped, warnings = read_bag(args.bags, lst)
        print(text)
        for line in warnings:
            print(f"warning: {line}")
        for line in skipped:
            print(f"skipped: {line}")
        return 0
    prepared: dict[str, Any] = {}
    if args.replay:  # load the networks first: a bad checkpoint fails before the bag is read
        from gcs_plugin.analysis.replay import load_controller, load_depth_fn

        prepared["controller"] = load_controller(args.policy, args.checkpoint, args.seed)
        if args.depth == "network":
            prepared["depth"] = load_depth_fn(args.depth_checkpoint)
    _times(args.frames)
    result = read_bag(args.bags, lambda bag: _analyze(bag, args, overrides, prepared))
    for line in result["skipped"]:
        print(f"{PROG}: skipped: {line}", file=sys.stderr)
    if args.report is not None:
        report.write_report(args.report, result)
    if args.json:
        print(report.to_json_line(result))
    else:
        print(_human(result))
    return 0
