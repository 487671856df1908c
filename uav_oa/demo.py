"""``uav-oa demo``: the whole product in one command on a fresh install.

Starts ``uav-oa sitl`` as a child process (loopback only, on the demo ports below so it never meets a
PX4 SITL on 14540), flies it from this process with :func:`gcs_plugin.fly.run_flight` and the shipped
networks (depth from the JPEG/UDP camera, then the controller), lands, stops the child, draws the
flight over the world and says what happened and where the bag and the picture are.

Everything that can be checked is checked before any process starts: the world, the weights (the
trained controllers ship later; a missing file says how to get one or what to fly meanwhile), the
ports, the output folder. SIGINT/SIGTERM land the vehicle first; SIGKILL takes the child along
(:mod:`uav_oa.sitl_child`).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flight.safety import SupervisorConfig
from gcs_plugin.controllers import NETWORK_POLICIES, POLICIES, make_controller, shipped_weights
from gcs_plugin.errors import PluginError
from gcs_plugin.flight_map import draw_flight_map
from gcs_plugin.fly import FlightSummary, FlyConfig, run_flight
from gcs_plugin.folders import folder_problem
from gcs_plugin.link import LinkConfig
from gcs_plugin.live_server import LiveConfig, check_address_free
from gcs_plugin.network_files import open_exports
from gcs_plugin.operator_stop import install_signal_stop
from models.exported.manifest import DEPTH
from models.onnx_runtime import DEFAULT_BACKEND
from models.shipped import DEPTH_NAME
from sim.scene import World
from sim.worlds.catalog import resolve_world
from uav_oa.cli_options import (
    DEMO_API_PORT,
    DEMO_DURATION_S,
    DEMO_OUT,
    DEMO_VIDEO_PORT,
    DEMO_WORLD,
    RECORD_CHOICES,
)
from uav_oa.console import FlightConsole
from uav_oa.sitl_child import SitlChild, sitl_command

log = logging.getLogger(__name__)

# re-exported: the command line reads them without importing this module


@dataclass(frozen=True)
class DemoConfig:
    """One demo run."""

    world: str = DEMO_WORLD
    """World name (Env-1..6, Train-01..12, ...) or a world .toml file."""
    policy: str = "darqn"
    """Controller: darqn, drqn, d3qn, dqn (trained weights) or straight, random (baselines)."""
    checkpoint: Path | None = None
    """Controller weights instead of the shipped ``models/weights/<policy>.pt``."""
    duration_s: float = DEMO_DURATION_S
    """Avoidance time before landing."""
    out: Path | None = None
    """Folder for the bag and the PNG (default: ``uav-oa-demo/<date>-<time>``)."""
    seed: int = 0
    """Seed of the SITL (start pose, people) and of the random policy."""
    view: Path | None = None
    """``--view``: folder for the camera | depth | Q | attention snapshots."""
    status: bool = True
    """The live status line on stderr."""
    api_port: int = DEMO_API_PORT
    """UDP port on 127.0.0.1 where MAVSDK listens and the SITL sends its offboard-API link."""
    video_port: int = DEMO_VIDEO_PORT
    """UDP port on 127.0.0.1 of the SITL's JPEG camera stream."""
    backend: str = DEFAULT_BACKEND
    """Runtime of the depth and control networks (:attr:`gcs_plugin.fly.FlyConfig.backend`)."""
    models: Path | None = None
    """Exported networks to fly (:attr:`gcs_plugin.fly.FlyConfig.models`; None: the shipped ones)."""
    record: str = "full"
    """What the bag keeps of the images (:attr:`gcs_plugin.fly.FlyConfig.record`)."""
    live: LiveConfig | None = None
    """``--live``: watch the flight in Foxglove (:attr:`gcs_plugin.fly.FlyConfig.live`)."""
    sitl_ready_timeout_s: float = 120.0
    """Longest wait for the SITL child to say it is up."""


DEMO_FIRST_FRAME_S = 120.0
"""Longest wait for the SITL child's first camera frame: on a fresh install its renderer's numba kernels compile on
first use, which took over 30 s on this project's loaded 2-core machine (2026-12-20); nothing is armed meanwhile."""


def missing_weights_message(policy: str, path: Path) -> str:
    """Why the demo cannot fly ``policy`` and the three ways out."""
    return (f"policy {policy!r} needs its trained weights at {path}, which are not there (not shipped yet). "
            f"Either train and ship them (`uav-oa train control --algo {policy}`, then `uav-oa control ship "
            f"runs/control/{policy}-seed0` writes {path.name}), or fly a baseline now (`uav-oa demo --policy "
            f"straight` or `--policy random`), or pass weights of your own (`--checkpoint PATH`)")


def missing_export_message(policy: str, folder: Path) -> str:
    """Why the demo cannot fly ``policy`` from the exports in ``folder``, and the ways out."""
    return (f"policy {policy!r} has no exported network in {folder}: export it (`uav-oa export onnx {folder} "
            f"--policy {policy}`, which needs PyTorch), or fly a baseline now (`uav-oa demo --policy straight` or "
            f"`--policy random`), or pass weights of your own (`--checkpoint PATH`)")


def controller_weights(policy: str, checkpoint: Path | None, backend: str = DEFAULT_BACKEND,
                       models: Path | None = None) -> Path | None:
    """The controller file the demo will load (None for a baseline): the checkpoint, the exported network (the
    default) or, with ``--backend torch``, the shipped ``.pt``; PluginError when it is missing."""
    if policy not in POLICIES:
        raise PluginError(f"unknown policy {policy!r}; choose one of {', '.join(POLICIES)}")
    if policy not in NETWORK_POLICIES:
        return None
    if checkpoint is not None:
        if not checkpoint.exists():
            raise PluginError(f"--checkpoint {checkpoint}: no such file")
        return checkpoint
    if backend != "torch":
        manifest = open_exports(models)
        if policy not in manifest.networks:
            raise PluginError(missing_export_message(policy, manifest.folder))
        return manifest.folder / manifest.networks[policy].file
    path = shipped_weights(policy)
    if not path.exists():
        raise PluginError(missing_weights_message(policy, path))
    return path


def check_port_free(port: int, option: str) -> None:
    """PluginError when UDP ``127.0.0.1:port`` cannot be bound (another demo, a PX4, a test)."""
    if not 1 <= port <= 65535:
        raise ValueError(f"{option} must be a port 1..65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError as err:
            raise PluginError(f"UDP port {port} is in use ({err}); is another demo running? "
                              f"Pick a free one with {option}") from err


def default_out() -> Path:
    return DEMO_OUT / time.strftime("%Y%m%d-%H%M%S")


def preflight(cfg: DemoConfig) -> World:
    """Everything checkable before a process starts; the world to draw. Raises PluginError/ValueError/SimError."""
    if not (math.isfinite(cfg.duration_s) and 0 < cfg.duration_s < 1e6):
        raise ValueError(f"--duration must be > 0 seconds, got {cfg.duration_s}")
    controller_weights(cfg.policy, cfg.checkpoint, cfg.backend, cfg.models)

    if cfg.backend != "torch":  # the exported depth network, checked (hashes) before any process starts
        open_exports(cfg.models, require=(DEPTH,))
    elif not shipped_weights(DEPTH_NAME).exists():
        raise PluginError(f"the depth network's weights are missing at {shipped_weights(DEPTH_NAME)}: reinstall the "
                          "package (they ship with it) or train them (`uav-oa train depth`, then `uav-oa depth ship`)")

    world = resolve_world(cfg.world)
    make_controller(cfg.policy, cfg.checkpoint, cfg.seed, backend=cfg.backend,  # a bad file fails here, not mid-air
                    models=cfg.models)
    if cfg.record not in RECORD_CHOICES:
        raise ValueError(f"--record must be one of {', '.join(RECORD_CHOICES)}, got {cfg.record!r}")
    if cfg.api_port == cfg.video_port:
        raise ValueError(f"--api-port and --video-port must differ, both are {cfg.api_port}")
    check_port_free(cfg.api_port, "--api-port")
    check_port_free(cfg.video_port, "--video-port")
    if cfg.live is not None:
        check_address_free(cfg.live.address)
    return world


def fly_config(cfg: DemoConfig, bag: Path) -> FlyConfig:
    """The flight against the demo's SITL child: loopback links, predicted depth, a bag."""
    return FlyConfig(
        link=LinkConfig(url=f"udpin://127.0.0.1:{cfg.api_port}", connect_timeout_s=30.0),
        video_url=f"jpeg+udp://127.0.0.1:{cfg.video_port}",
        depth_source="predicted", policy=cfg.policy, checkpoint=cfg.checkpoint, duration_s=cfg.duration_s,
        seed=cfg.seed, bag=bag, video_open_timeout_s=DEMO_FIRST_FRAME_S, backend=cfg.backend, record=cfg.record,
        models=cfg.models,
        live=cfg.live,
        # the simulated flight lasts what --duration asks: the supervisor's limit follows it (never below its default)
        supervisor=SupervisorConfig(max_flight_time_s=max(SupervisorConfig.max_flight_time_s, cfg.duration_s + 30.0)),
    )


@dataclass
class DemoResult:
    """The flight's summary and where its files are."""

    summary: FlightSummary
    world: str
    policy: str
    out: Path
    trajectory_png: Path | None
    view_pngs: int = 0

    def as_dict(self) -> dict[str, Any]:
        d = self.summary.as_dict()
        d.update(world=self.world, policy=self.policy, out=str(self.out),
                 trajectory_png=None if self.trajectory_png is None else str(self.trajectory_png),
                 view_pngs=self.view_pngs)
        return d


def run_demo(cfg: DemoConfig) -> DemoResult:
    """Preflight, SITL child, flight, landing, child stopped, trajectory drawn. Call from the main thread."""
    world = preflight(cfg)
    out = cfg.out if cfg.out is not None else default_out()
    bag = out / "flight"
    if bag.exists():
        raise PluginError(f"--out {out}: it already holds a bag ({bag}); choose another folder")
    problem = folder_problem(out)
    if problem is not None:  # created with the bag, once the vehicle is connected: a failed demo leaves none
        raise PluginError(f"--out {out}: cannot create the folder: {problem}")
    stop = threading.Event()
    restore = install_signal_stop(stop)
    console = FlightConsole(status=cfg.status, view_dir=cfg.view)
    try:
        with console:
            command = sitl_command(cfg.world, cfg.seed, cfg.api_port, cfg.video_port,
                                   duration_s=cfg.duration_s + 600.0)  # a backstop; the demo stops it first
            log.info("demo: starting the SITL (%s, seed %d; MAVSDK 127.0.0.1:%d, camera jpeg+udp://127.0.0.1:%d)",
                     world.name, cfg.seed, cfg.api_port, cfg.video_port)
            with SitlChild(command, cfg.sitl_ready_timeout_s, stop).start() as sitl:
                log.info("demo: SITL up (pid %s); flying %s for %g s", sitl.pid, cfg.policy, cfg.duration_s)
                summary = asyncio.run(run_flight(fly_config(cfg, bag), console.hooks(stop)))
                code = sitl.stop()
                log.info("demo: SITL stopped (exit status %s)", code)
            view_pngs = 0 if console.view is None else len(console.view.written)
    finally:
        restore()
    png = _draw(world, bag, out / "trajectory.png", summary.collisions > 0)
    return DemoResult(summary, world.name, cfg.policy, out, png, view_pngs)


def _draw(world: World, bag: Path, png: Path, collided: bool) -> Path | None:
    try:
        return draw_flight_map(world, bag, png, collided)
    except Exception as err:  # the flight happened; a drawing problem must not hide its summary
        log.error("demo: could not draw the trajectory from %s: %s", bag, err)
        return None


def _fmt(value: float | None, fmt: str, unit: str = "") -> str:
    return "n/a" if value is None else f"{value:{fmt}}{unit}"


def human_summary(result: DemoResult) -> list[str]:
    """The lines printed after a demo flight."""
    s = result.summary
    lines = [
        f"uav-oa demo: {result.policy} in {result.world}, {s.duration_s:.0f} s in all",
        f"  steps:       {s.steps} decisions",
        f"  distance:    {s.distance_m:.1f} m",
        f"  collisions:  {s.collisions}",
        f"  energy:      {_fmt(s.energy_wh_per_m, '.4f', ' Wh/m')}",
        f"  latency:     mean {_fmt(s.latency_ms_mean, '.0f', ' ms')}, p99 {_fmt(s.latency_ms_p99, '.0f', ' ms')}"
        " (frame received -> command)",
        f"  end reason:  {s.end_reason or 'error'}",
        f"  bag:         {s.bag}   (uav-oa analyze {s.bag})",
        f"  recording:   {_fmt(s.bag_mb, '.1f', ' MB')}, {_fmt(s.bag_mb_per_min, '.1f', ' MB per minute')}"
        f" (--record {s.record})",
        f"  trajectory:  {result.trajectory_png or 'not drawn (no odometry in the bag)'}",
    ]
    if result.view_pngs:
        lines.append(f"  snapshots:   {result.view_pngs} PNGs in the --view folder")
    return lines


def main(cfg: DemoConfig, as_json: bool = False) -> int:
    """Entry point of ``uav-oa demo``."""
    result = run_demo(cfg)
    if as_json:
        print(json.dumps(result.as_dict()))
    else:
        print("\n".join(human_summary(result)))
    return 0
