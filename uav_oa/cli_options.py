"""What ``uav-oa --help`` shows, kept in a module that imports nothing heavy (no torch, numba, OpenCV, MAVSDK
or ONNX Runtime): building the parsers must not pay for the subcommands that are not run."""

from __future__ import annotations

import argparse
from pathlib import Path

DEMO_WORLD = "Env-5"
"""The world the demo flies by default: the test world where the shipped DARQN, on predicted depth, most
often lasts the demo's 60 s while really flying (27 of 30 evaluation episodes; docs/results.md)."""
DEMO_API_PORT = 14640
"""UDP port the demo's MAVSDK listens on (PX4 SITL's 14540 + 100, so a running PX4 is left alone)."""
DEMO_VIDEO_PORT = 5640
"""UDP port of the demo's JPEG camera stream (the SITL default 5601 is left alone)."""
DEMO_DURATION_S = 60.0
DEMO_OUT = Path("uav-oa-demo")
"""Parent of the default output folders (one timestamped folder per run)."""


def add_bench_pipeline_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``uav-oa bench pipeline``."""
    parser.add_argument("--frames", type=int, default=300, help="measured in-process frames (default 300)")
    parser.add_argument("--warmup", type=int, default=10, help="in-process frames run before measuring")
    parser.add_argument("--duration", type=float, default=6.0, help="measured seconds of the RTP stream")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (default 1: 2 threads were ~25x slower on a shared 2-core machine)")
    parser.add_argument("--world", default="Env-6", help="world the in-process frames are rendered from")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="DARQN weights (default: the shipped darqn.pt, else an untrained network of its shape)")
    parser.add_argument("--depth-checkpoint", type=Path, default=None, help="depth weights (default: the shipped)")
    parser.add_argument("--models", type=Path, default=None, metavar="DIR",
                        help="also the exported networks in DIR (`uav-oa export onnx`), in rounds alternating with the "
                             "in-memory path on the same frames; the top-level figures are then the exports'")
    parser.add_argument("--rounds", type=int, default=6,
                        help="with --models: alternating rounds of each path (the frames split between them)")
    parser.add_argument("--rtp-port", type=int, default=5630, help="loopback UDP port of the RTP stream")
    parser.add_argument("--no-rtp", action="store_true", help="skip the glass-to-command measurement")
    parser.add_argument("--reference-seconds", type=float, default=2.0, help="time spent timing the baseline")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="one JSON line")


RECORD_CHOICES = ("full", "light", "no-images")
"""``--record``'s profiles (:data:`gcs_plugin.flight_log.RECORD_PROFILES` defines them)."""
RECORD_HELP = (
    "what the bag keeps of the images; cost per minute of avoidance (docs/performance.md): full = every camera "
    "frame (JPEG) and every decision's depth (float metres), ~105 MB/min; light = only the camera frames decided on "
    "and one depth image a second (millimetres), ~12 MB/min, still read by uav-oa analyze and its --replay; "
    "no-images = telemetry, commands and events only, ~1.5 MB/min (default: %(default)s)"
)


def add_record_argument(parser: argparse.ArgumentParser) -> None:
    """``--record`` of ``uav-oa fly`` and ``uav-oa demo``."""
    parser.add_argument("--record", choices=RECORD_CHOICES, default="full", help=RECORD_HELP)


LIVE_DEFAULT = "127.0.0.1:8765"
"""What ``--live`` alone means (:data:`gcs_plugin.live_address.DEFAULT_LIVE`; a test holds the two equal)."""
LIVE_IMAGE_HZ = 10.0
"""``--live-image-hz``'s default."""


def add_live_arguments(parser: argparse.ArgumentParser) -> None:
    """``--live`` and ``--live-image-hz`` of ``uav-oa fly`` and ``uav-oa demo`` (docs/live.md)."""
    parser.add_argument(
        "--live", nargs="?", const=LIVE_DEFAULT, default=None, metavar="[HOST:]PORT",
        help=f"watch the flight live in Foxglove: a Foxglove WebSocket server with the bag's topics (alone: "
             f"{LIVE_DEFAULT}; another host than loopback is reachable by anyone: the protocol has no "
             f"authentication); docs/live.md")
    parser.add_argument("--live-image-hz", type=float, default=None, metavar="HZ",
                        help=f"with --live: camera and depth images at most this often (default {LIVE_IMAGE_HZ:g})")


def add_bench_live_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``uav-oa bench live``."""
    parser.add_argument("--rounds", type=int, default=5,
                        help="rounds of each kind, alternating: no client, a client subscribed to everything (>= 5)")
    parser.add_argument("--round-seconds", type=float, default=10.0, help="measured seconds per round")
    parser.add_argument("--fps", type=float, default=30.0, help="camera frames per second fed to the pipeline")
    parser.add_argument("--image-hz", type=float, default=LIVE_IMAGE_HZ, help="the live image cap (--live-image-hz)")
    parser.add_argument("--world", default="Env-6", help="world the camera frames are rendered from")
    parser.add_argument("--checkpoint", type=Path, default=None, help="DARQN weights (default: the shipped darqn.pt)")
    parser.add_argument("--depth-checkpoint", type=Path, default=None, help="depth weights (default: the shipped)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="one JSON line")
