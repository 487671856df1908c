"""The ``uav-oa`` commands that run a vehicle or fly one: ``fly`` (the plugin), ``sitl`` (our simulated PX4) and
``cosim`` (our camera and world beside another autopilot). Options are checked here, one error line each, before
anything connects."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs_plugin.live_server import LiveConfig
    from sim.sitl.vehicle import SitlConfig


def live_config(args: argparse.Namespace) -> LiveConfig | None:
    """``--live`` and ``--live-image-hz``, checked (one error line each); None without ``--live``."""
    if args.live is None:
        if args.live_image_hz is not None:
            raise ValueError("--live-image-hz needs --live")
        return None
    import math

    # deferred: the live server loads the Foxglove SDK, which `uav-oa --help` does not need
    from gcs_plugin.live_address import parse_live_address
    from gcs_plugin.live_server import LiveConfig
    from uav_oa.cli_options import LIVE_IMAGE_HZ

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


def run_fly(args: argparse.Namespace) -> int:
    import asyncio
    import json
    import threading

    from flight.commands import CommandConfig
    from flight.safety import SupervisorConfig
    from gcs_plugin.fly import PILOT_TOOK_OVER, FlyConfig, run_flight
    from gcs_plugin.link import LinkConfig
    from gcs_plugin.operator_stop import install_signal_stop
    from uav_oa.console import FlightConsole

    if not (args.duration > 0 and args.duration < 1e6):
        raise ValueError(f"--duration must be > 0 seconds, got {args.duration}")
    if not (args.max_flight_time > 0 and args.max_flight_time < 1e6):
        raise ValueError(f"--max-flight-time must be > 0 seconds, got {args.max_flight_time}")
    if args.duration > args.max_flight_time:  # else the supervisor lands first, and the flight ends short
        raise ValueError(f"--duration {args.duration:g} s is longer than --max-flight-time {args.max_flight_time:g} s "
                         "(the supervisor's limit would land it first): raise --max-flight-time too")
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
        record=args.record, camera_fit=camera_fit, live=live_config(args),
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


def run_sitl_command(args: argparse.Namespace) -> int:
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


def run_cosim_command(args: argparse.Namespace) -> int:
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
