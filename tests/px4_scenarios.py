"""Flights against the stock PX4 firmware (``../shared/px4-sitl``, SIH physics): one PX4, many scenarios.

Run inside a private network namespace (PX4 must never reach another host), as ``test_px4_firmware.py``
does: ``unshare -n python tests/px4_scenarios.py OUT.json [SCENARIO ...]``. PX4 boots once with its default
parameters; each scenario flies ``gcs_plugin.fly`` (real MAVSDK) with a fresh ``uav-oa cosim`` as the camera,
and the results go to OUT.json, one entry per scenario. A UDP relay between PX4's offboard-API port and
MAVSDK parses everything MAVSDK sends, so "the plugin sent nothing after the pilot took over" is checked
on the wire.

``--repeat N straight`` flies the straight scenario N times (the figures of docs/px4.md).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import re
import signal
import socket
import statistics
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
sys.path.insert(0, str(ROOT))

from flight.commands import CommandConfig  # noqa: E402
from flight.safety import SupervisorConfig  # noqa: E402
from gcs_plugin.fly import FlightHooks, FlightRun, FlyConfig, run_flight  # noqa: E402
from gcs_plugin.link import LinkConfig  # noqa: E402
from sim.cosim.follower import MAV_CMD_DO_SET_MODE, MAV_CMD_NAV_LAND  # noqa: E402
from sim.cosim.run import Cosim, CosimConfig  # noqa: E402
from sim.stream.service import CameraStreamConfig  # noqa: E402

PX4_ENV = "UAV_OA_PX4_SITL"

COSIM_POSE_TIMEOUT_S = 120.0
"""SIH sends no attitude until its EKF has tilt-aligned, 32-35 s of PX4's own time after boot (ULogs of
2026-12-21); on a starved host SIH ran at half speed (29 s of PX4 time in 60 s), so the first pose may take
twice that."""


def find_px4() -> Path:
    """The stock PX4 SITL build: ``$UAV_OA_PX4_SITL``, else ``../shared/px4-sitl`` beside the repository (or
    beside the working directory); the first that has ``bin/px4``, else the default path."""
    candidates = [Path(os.environ[PX4_ENV])] if os.environ.get(PX4_ENV) else []
    candidates += [ROOT.parent / "shared" / "px4-sitl", Path.cwd().parent / "shared" / "px4-sitl"]
    return next((c for c in candidates if (c / "bin" / "px4").is_file()), candidates[0])


PX4_DIR = find_px4()
PX4_API_PORT = 14540
"""PX4 sends its offboard-API link here; the relay listens on it."""
PLUGIN_PORT = 14541
"""MAVSDK listens here, behind the relay."""
MAVSDK_SYSID = 245
WORLD = "Env-5"
SPAWN = (0.0, -7.0, math.pi / 2)
"""A start in Env-5 with room ahead."""
BOOT_WAIT_S = 90.0


class WireTap:
    """UDP relay PX4 <-> MAVSDK that records (time, sysid, type, command) of every message MAVSDK sends."""

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import common as mavlink2

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", PX4_API_PORT))
        self.sock.settimeout(0.2)
        self.plugin = ("127.0.0.1", PLUGIN_PORT)
        self.px4: tuple[str, int] | None = None
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.sent: list[tuple[float, int, str, int | None]] = []
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            if addr == self.plugin:
                now = time.monotonic()
                for m in self.parser.parse_buffer(data) or []:
                    if m.get_type() != "BAD_DATA":
                        with self.lock:
                            self.sent.append((now, m.get_srcSystem(), m.get_type(), getattr(m, "command", None)))
                if self.px4 is not None:
                    self.sock.sendto(data, self.px4)
            else:
                self.px4 = addr
                self.sock.sendto(data, self.plugin)

    def commands_after(self, t0: float) -> list[tuple[float, int, str, int | None]]:
        kinds = ("SET_POSITION_TARGET_LOCAL_NED", "SET_MODE", "COMMAND_LONG", "COMMAND_INT")
        with self.lock:
            return [r for r in self.sent if r[0] > t0 and r[1] == MAVSDK_SYSID and r[2] in kinds]

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=1.0)
        self.sock.close()


def runnable_px4(into: Path) -> Path:
    """A runnable copy of the shared build under ``into`` (outside the repository): its ``bin/px4-*`` module
    aliases arrive as 3-byte files holding the link target ``px4`` (symlinks flattened by the copy that made
    the shared folder), which PX4's start-up script cannot execute; here they are symlinks again."""
    import shutil

    dest = into / "px4-sitl"
    shutil.copytree(PX4_DIR, dest, symlinks=True)
    for alias in (dest / "bin").glob("px4-*"):
        if alias.is_file() and not alias.is_symlink() and alias.stat().st_size <= 16:
            target = alias.read_text().strip()
            if target == "px4":
                alias.unlink()
                alias.symlink_to(target)
    for f in (dest / "run-sih.sh", dest / "bin" / "px4", dest / "bin" / "px4-alias.sh"):
        f.chmod(0o755)
    return dest


def start_px4(work: Path) -> subprocess.Popen[bytes]:
    log = (work / "px4.log").open("wb")
    px4 = runnable_px4(work)
    return subprocess.Popen([str(px4 / "run-sih.sh"), str(work)], stdout=log, stderr=subprocess.STDOUT,
                            start_new_session=True)


def stop_px4(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def camera(kind: str) -> CameraStreamConfig:
    if kind == "depth":
        return CameraStreamConfig(rtp_port=None, jpeg_url=None, depth_url="depth+udp://127.0.0.1:5602",
                                  width=160, height=120, fps=15)
    return CameraStreamConfig(rtp_port=None, jpeg_url="jpeg+udp://127.0.0.1:5601", width=320, height=240, fps=15)


def fly_config(**kw: Any) -> FlyConfig:
    base: dict[str, Any] = {
        "link": LinkConfig(url=f"udpin://0.0.0.0:{PLUGIN_PORT}", connect_timeout_s=20),
        "depth_source": "true", "depth_url": "depth+udp://0.0.0.0:5602", "policy": "straight",
        "duration_s": 8.0, "ready_timeout_s": BOOT_WAIT_S, "land_timeout_s": 60.0, "takeoff_timeout_s": 40.0,
    }
    base.update(kw)
    return FlyConfig(**base)


def with_cosim(kind: str, on_collision: str, fn: Callable[[Cosim], dict[str, Any]]) -> dict[str, Any]:
    cfg = CosimConfig(world=WORLD, autopilot="udpin://0.0.0.0:14550", spawn=SPAWN, on_collision=on_collision,
                      camera=camera(kind), pose_timeout_s=COSIM_POSE_TIMEOUT_S)
    cosim = Cosim(cfg).start()
    try:
        _wait_first_frame(cosim, 60.0)
        out = fn(cosim)
    finally:
        cosim.stop()
    out["cosim"] = cosim.summary()
    return out


def _wait_first_frame(cosim: Cosim, timeout_s: float) -> None:
    """Until the co-simulation has sent a frame: its first render compiles the ray caster (numba), which on a
    cold cache and a loaded machine takes longer than the plugin's 10 s wait for video."""
    end = time.monotonic() + timeout_s
    while (cosim.streamer is None or cosim.streamer.frames == 0) and time.monotonic() < end:
        time.sleep(0.2)


def _track(marks: dict[str, Any]) -> Callable[[FlightRun], None]:
    def on_airborne(run: FlightRun) -> None:
        marks["t_air"] = time.monotonic()
        marks["track"] = []

        def listener(snap: Any) -> None:
            marks["track"].append((time.monotonic(), snap.position_ned))
            if snap.rangefinder is not None:  # SIH's rangefinder reads the true height
                marks.setdefault("ranges", []).append((time.monotonic(), snap.rangefinder.distance_m))

        run.link.telemetry_listeners.append(listener)
        marks["run"] = run

    return on_airborne


def _px4_clock_leg(cosim: Cosim, t0: float, t1: float) -> dict[str, float]:
    """The leg between two wall times, measured on PX4's own clock (``time_boot_ms``) and on the wall's: a
    starved SIH runs its simulation slower than real time, so speeds are judged by PX4's time."""
    legs = [(t, ms, ned) for t, ms, ned in cosim.track if t0 <= t <= t1]
    if len(legs) < 2:
        return {"px4_s": 0.0, "wall_s": 0.0, "displacement_m": 0.0, "speed_px4_m_s": 0.0}
    (ta, ma, a), (tb, mb, b) = legs[0], legs[-1]
    d = math.hypot(b[0] - a[0], b[1] - a[1])
    px4_s = (mb - ma) / 1000.0
    return {"px4_s": px4_s, "wall_s": tb - ta, "displacement_m": d, "speed_px4_m_s": d / px4_s if px4_s > 0 else 0.0}


def _flown_after(marks: dict[str, Any], settle_s: float, duration_s: float) -> tuple[float, float]:
    """Horizontal distance flown from ``settle_s`` after offboard to its end, and that span (the displacement:
    summing 50 Hz of estimator jitter would count noise as path)."""
    t0 = marks["t_air"] + settle_s
    t1 = marks["t_air"] + duration_s
    pts = [p for t, p in marks["track"] if t0 <= t <= t1]
    if len(pts) < 2:
        return 0.0, t1 - t0
    return math.hypot(pts[-1][0] - pts[0][0], pts[-1][1] - pts[0][1]), t1 - t0  # a straight leg: its displacement


def scenario_straight_then_pilot(tap: WireTap) -> dict[str, Any]:
    """Straight for 10 s (co-simulation with ``--on-collision none``); then a ground station switches to
    Position, 3 s later to Hold, 3 s later lands the vehicle: the pilot wins from the first switch PX4 takes."""
    marks: dict[str, Any] = {"modes": []}

    def fly(cosim: Cosim) -> dict[str, Any]:
        hooks = FlightHooks(on_airborne=_track(marks))
        cfg = fly_config(duration_s=40.0)

        def on_airborne(run: FlightRun) -> None:
            assert hooks.on_airborne is not None
            hooks.on_airborne(run)
            loop = asyncio.get_running_loop()

            def on_authority(state: Any, _reason: str) -> None:
                if state.value == "taken":
                    marks.setdefault("t_taken", time.monotonic())

            run.link.authority_listeners.append(on_authority)

            def switch(main: int, sub: int, name: str) -> None:
                marks["modes"].append((name, run.link.snapshot.flight_mode, run.link.pilot_has_it))
                marks.setdefault("t_first_switch", time.monotonic())
                cosim.follower.command(MAV_CMD_DO_SET_MODE, 1, main, sub)

            def land() -> None:
                marks["modes"].append(("land", run.link.snapshot.flight_mode, run.link.pilot_has_it))
                cosim.follower.command(MAV_CMD_NAV_LAND)

            loop.call_later(10.0, switch, 3, 0, "POSCTL")
            loop.call_later(13.0, switch, 4, 3, "HOLD")
            loop.call_later(16.0, land)

        s = asyncio.run(run_flight(cfg, FlightHooks(on_airborne=on_airborne)))
        leg = _px4_clock_leg(cosim, marks["t_air"] + 4.0, marks["t_air"] + 10.0)
        flown, span = _flown_after(marks, 3.0, 10.0)
        commanded = CommandConfig().forward_speed_m_s * span
        t_air = marks["t_air"]
        per_s = []
        for k in range(10):
            pts = [p for t, p in marks["track"] if t_air + k <= t <= t_air + k + 1]
            per_s.append(round(math.hypot(pts[-1][0] - pts[0][0], pts[-1][1] - pts[0][1]), 3) if len(pts) > 1
                         else None)
        # from 6 s: PX4 may end its take-off on a drifted estimate with the vehicle still on the floor (seen
        # 2026-12-21), and the hold then climbs 1.2 m at 0.5 m/s in offboard
        ranges = [d for t, d in marks.get("ranges", []) if t_air + 6.0 <= t <= t_air + 10.0]
        taken = marks.get("t_taken")
        # MAVSDK stops its setpoint stream at the first HEARTBEAT that shows the pilot's mode (<= 1 s)
        late = tap.commands_after(taken + 1.2) if taken is not None else []
        return {"summary": s.as_dict(), "flown_m": flown, "commanded_m": commanded, "metres_per_second": per_s,
                "leg_px4_clock": leg, "modes_at_switch": marks["modes"],
                "leg_rangefinder_m": [min(ranges), statistics.median(ranges), max(ranges)] if ranges else None,
                "taken_after_first_switch_s": None if taken is None else taken - marks["t_first_switch"],
                "commands_after_takeover": [list(r) for r in late[:10]], "n_after": len(late)}

    return with_cosim("depth", "none", fly)


def scenario_darqn_then_video_loss(tap: WireTap) -> dict[str, Any]:
    """The DARQN on predicted depth from the co-simulation's JPEG camera; after 8 s the camera stops."""
    marks: dict[str, Any] = {}

    def fly(cosim: Cosim) -> dict[str, Any]:
        def on_airborne(run: FlightRun) -> None:
            marks["run"] = run

            def cut() -> None:
                marks["t_cut"] = time.monotonic()
                marks["steps_at_cut"] = run.decisions.decisions
                if cosim.streamer is not None:
                    cosim.streamer.stop()

            asyncio.get_running_loop().call_later(8.0, cut)

        cfg = fly_config(depth_source="predicted", video_url="jpeg+udp://0.0.0.0:5601", policy="darqn",
                         duration_s=40.0, supervisor=SupervisorConfig(hover_to_land_s=2.0))
        s = asyncio.run(run_flight(cfg, FlightHooks(on_airborne=on_airborne)))
        return {"summary": s.as_dict(), "steps_at_cut": marks.get("steps_at_cut")}

    return with_cosim("jpeg", "none", fly)


def scenario_sigint(tap: WireTap) -> dict[str, Any]:
    """``uav-oa fly`` as a user runs it; SIGINT 3 s into offboard."""

    def fly(_cosim: Cosim) -> dict[str, Any]:
        t_start = time.monotonic()
        proc = subprocess.Popen(
            [sys.executable, "-m", "uav_oa.cli", "fly", "--url", f"udpin://0.0.0.0:{PLUGIN_PORT}",
             "--policy", "straight", "--depth-source", "true", "--depth-url", "depth+udp://0.0.0.0:5602",
             "--duration", "60", "--no-bag", "--json", "--quiet"],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + BOOT_WAIT_S + 30
        sent_at = None
        while time.monotonic() < deadline and proc.poll() is None:
            offboard = [r for r in tap.commands_after(t_start) if r[3] == 176]  # DO_SET_MODE: offboard start
            if offboard and time.monotonic() - offboard[0][0] > 4.0:
                proc.send_signal(signal.SIGINT)
                sent_at = time.monotonic()
                break
            time.sleep(0.1)
        try:
            out, err = proc.communicate(timeout=90)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        return {"returncode": proc.returncode, "sigint_sent": sent_at is not None,
                "summary": json.loads(lines[-1]) if lines else None, "stderr_tail": err[-2000:]}

    return with_cosim("depth", "none", fly)


def scenario_straight(tap: WireTap) -> dict[str, Any]:
    """Straight for 20 s and land (the repeated flight of docs/px4.md)."""
    marks: dict[str, Any] = {}

    def fly(cosim: Cosim) -> dict[str, Any]:
        cfg = fly_config(duration_s=20.0)
        s = asyncio.run(run_flight(cfg, FlightHooks(on_airborne=_track(marks))))
        flown, span = _flown_after(marks, 8.0, cfg.duration_s)
        leg = _px4_clock_leg(cosim, marks["t_air"] + 8.0, marks["t_air"] + cfg.duration_s)
        return {"summary": s.as_dict(), "flown_m": flown, "commanded_m": CommandConfig().forward_speed_m_s * span,
                "leg_px4_clock": leg, "commanded_speed_m_s": CommandConfig().forward_speed_m_s}

    return with_cosim("depth", "none", fly)


def _newest_ulog(work: Path) -> Path | None:
    logs = sorted((work / "rootfs" / "log").rglob("*.ulg"), key=lambda f: f.stat().st_mtime)
    return logs[-1] if logs else None


def _ulog_check(ulg: Path, cosim: Cosim, bag: Path) -> dict[str, Any]:
    """PX4's own log against what we saw: the co-simulation's poses (error at the same PX4 time) and
    ``uav-oa analyze``'s path over the armed window (against the log's, over its armed window)."""
    import numpy as np
    from pyulog import ULog

    from gcs_plugin.analysis.metrics import compute
    from gcs_plugin.analysis.reader import read_bag
    from gcs_plugin.analysis.series import load_flight

    log = ULog(str(ulg), ["vehicle_local_position", "vehicle_status", "distance_sensor"])
    lp = log.get_dataset("vehicle_local_position").data
    st = log.get_dataset("vehicle_status").data
    t_us = lp["timestamp"].astype(np.float64)
    armed_t = st["timestamp"][st["arming_state"] == 2]
    a0, a1 = (float(armed_t[0]), float(armed_t[-1])) if armed_t.size else (t_us[0], t_us[-1])
    inside = (t_us >= a0) & (t_us <= a1)
    xy = np.stack([lp["x"], lp["y"]], axis=1)[inside]
    ulog_path = float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))
    track = [(ms, ned) for _t, ms, ned in cosim.track if a0 <= ms * 1000.0 <= a1]
    err = []
    for ms, ned in track:
        q = ms * 1000.0
        ex = float(np.interp(q, t_us, lp["x"])) - ned[0]
        ey = float(np.interp(q, t_us, lp["y"])) - ned[1]
        ez = float(np.interp(q, t_us, lp["z"])) - ned[2]
        err.append(math.sqrt(ex * ex + ey * ey + ez * ez))
    e = np.asarray(err)
    m = compute(read_bag([bag], load_flight)).to_dict()
    ds = log.get_dataset("distance_sensor").data  # SIH's rangefinder: the true height above the floor
    ds_in = (ds["timestamp"] >= a0) & (ds["timestamp"] <= a1)
    ds_t, ds_m = ds["timestamp"][ds_in].astype(np.float64), ds["current_distance"][ds_in].astype(np.float64)
    ground = float(np.interp(a0, t_us, lp["z"]))  # the estimate's z at the arming, as the plugin takes it
    drift = np.abs(ground - np.interp(ds_t, t_us, lp["z"]) - ds_m)  # PX4's estimate above the take-off point
    return {"ulog_rangefinder_median_m": float(np.median(ds_m)) if ds_m.size else None,
            "ulog_height_disagreement_max_m": float(drift.max()) if drift.size else None,
            "analyze_rangefinder_readings": m["rangefinder_readings"],
            "analyze_rangefinder_median_m": m["rangefinder_median_m"],
            "analyze_height_disagreement_max_m": m["height_disagreement_max_m"],
            "ulog": ulg.name, "ulog_rate_hz": float(inside.sum() / max((a1 - a0) * 1e-6, 1e-9)),
            "ulog_path_m": ulog_path, "analyze_path_m": m["path_length_m"], "flight_window_s": m["flight_window_s"],
            "pose_error_m_p50": float(np.percentile(e, 50)) if e.size else None,
            "pose_error_m_p99": float(np.percentile(e, 99)) if e.size else None, "pose_samples": int(e.size)}


def scenario_straight_ulog(tap: WireTap) -> dict[str, Any]:
    """Straight for 15 s with a bag; then the bag and the co-simulation against PX4's ULog."""
    bag = Path(tempfile.mkdtemp(prefix="uav-oa-bag-", dir=SCRATCH[0])) / "flight"

    def fly(cosim: Cosim) -> dict[str, Any]:
        s = asyncio.run(run_flight(fly_config(duration_s=15.0, bag=bag)))
        time.sleep(2.0)  # the logger closes the file after the disarm
        ulg = _newest_ulog(Path(CURRENT_WORK[0]))
        out: dict[str, Any] = {"summary": s.as_dict()}
        if ulg is None:
            out["error"] = "no ULog written"
            return out
        try:
            out["ulog_check"] = _ulog_check(ulg, cosim, bag)
        except ImportError as err:
            out["ulog_check"] = {"skipped": f"pyulog is not installed ({err})"}
        return out

    return with_cosim("depth", "none", fly)


CURRENT_WORK: list[str] = [""]
"""The running PX4's working folder (its ULogs are under rootfs/log)."""
SCRATCH: list[str] = [tempfile.gettempdir()]
"""Where PX4's working folders and the bags go: beside the report (``main`` sets it), so the test's folder holds
them and pytest prunes them with it."""


def env5_starts(n: int) -> list[tuple[float, float, float]]:
    """The start poses our SITL draws in Env-5 for seeds 0..n-1 (the same starts for both vehicles)."""
    from sim.sitl.vehicle import SitlConfig, SitlVehicle

    starts = []
    for seed in range(n):
        v = SitlVehicle(SitlConfig(world="Env-5", seed=seed, api_port=14999, api_local_port=0, gcs_port=None)).start()
        try:
            starts.append(v.start_pose)
        finally:
            v.stop()
    return starts


def scenario_darqn60(tap: WireTap, start: tuple[float, float, float] = SPAWN) -> dict[str, Any]:
    """The DARQN on predicted depth from the co-simulated JPEG camera for 60 s in Env-5; a collision in the
    world lands the autopilot (``--on-collision land``, the default)."""

    def fly(cosim: Cosim) -> dict[str, Any]:
        cfg = fly_config(depth_source="predicted", video_url="jpeg+udp://0.0.0.0:5601", policy="darqn",
                         duration_s=60.0)
        s = asyncio.run(run_flight(cfg))
        return {"summary": s.as_dict(), "start": start, "load_1min": os.getloadavg()[0]}

    cfg = CosimConfig(world=WORLD, autopilot="udpin://0.0.0.0:14550", spawn=start, on_collision="land",
                      camera=camera("jpeg"), pose_timeout_s=COSIM_POSE_TIMEOUT_S)
    cosim = Cosim(cfg).start()
    try:
        _wait_first_frame(cosim, 60.0)
        out = fly(cosim)
    finally:
        cosim.stop()
    out["cosim"] = cosim.summary()
    return out


SCENARIOS: dict[str, Callable[[WireTap], dict[str, Any]]] = {
    "straight_then_pilot": scenario_straight_then_pilot,
    "darqn_then_video_loss": scenario_darqn_then_video_loss,
    "sigint": scenario_sigint,
    "straight": scenario_straight,
    "straight_ulog": scenario_straight_ulog,
}
TEST_SCENARIOS = ("straight_then_pilot", "darqn_then_video_loss", "sigint")
"""What tests/e2e/test_px4_firmware.py flies."""
NOT_ARMABLE = "health and armable"
"""A stock SIH sometimes stays "Preflight Fail: horizontal velocity unstable" after a few landings: the
scenario then runs again on a freshly booted PX4."""
NEVER_LIFTED = re.compile(r"timed out after [\d.]+ s waiting for take-off|the climb in offboard did not reach")
"""A stock SIH sometimes boots with an unhealthy estimator ("Preflight Fail: vertical velocity unstable" before
the first arming, "Yaw estimate error" after each landing; CI check of 0132dc2, 2026-12-21): it arms and
reports "Takeoff detected" while the vehicle stays on the floor (rangefinder 0.00 m for 40 s), and every
scenario after it on that boot fails alike. The plugin's part is right there (it gives up, lands and disarms);
the scenario then runs again, once, on a freshly booted PX4, and the first try is kept in ``retried``."""


def boot_fault(result: dict[str, Any]) -> str | None:
    """Why ``result`` says the PX4 boot is unusable (not armable, or the vehicle never left the floor: the
    plugin's error, or the ``uav-oa fly`` child's last error line), else None."""
    if NOT_ARMABLE in json.dumps(result, default=str):
        return "PX4 not armable"
    said = f"{result.get('error', '')}\n{result.get('stderr_tail', '')}"
    if NEVER_LIFTED.search(said):
        return "the vehicle never left the floor"
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("out", type=Path)
    ap.add_argument("scenarios", nargs="*", default=[],
                    help="scenarios to fly (default: those of test_px4_firmware.py, unless --env5-starts)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--env5-starts", type=int, default=0,
                    help="fly darqn60 from the first N of our SITL's Env-5 start poses (the docs' comparison)")
    args = ap.parse_args()
    if args.env5_starts:
        starts = env5_starts(args.env5_starts)
        for k, start in enumerate(starts):
            SCENARIOS[f"darqn60_start{k}"] = lambda tap, start=start: scenario_darqn60(tap, start)  # type: ignore[misc]
        args.scenarios = [*args.scenarios, *(f"darqn60_start{k}" for k in range(len(starts)))]
    elif not args.scenarios:
        args.scenarios = list(TEST_SCENARIOS)
    subprocess.run(["ip", "link", "set", "lo", "up"], check=False)
    results: dict[str, Any] = {"px4": str(PX4_DIR), "runs": []}
    SCRATCH[0] = str(args.out.resolve().parent)
    work = Path(tempfile.mkdtemp(prefix="uav-oa-px4-", dir=SCRATCH[0]))
    px4 = start_px4(work)
    CURRENT_WORK[0] = str(work)
    results["workdirs"] = [str(work)]
    tap = WireTap()
    t0 = time.monotonic()
    try:
        for _ in range(args.repeat):
            for name in args.scenarios:
                started = time.monotonic()
                print(f"px4 scenario {name} at {started - t0:.0f} s", file=sys.stderr, flush=True)
                for attempt in range(2):
                    try:
                        result = SCENARIOS[name](tap)
                    except Exception as err:
                        result = {"error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc()}
                    fault = boot_fault(result) if attempt == 0 else None
                    if fault is not None:
                        print(f"px4 scenario {name}: {fault}, rebooting PX4", file=sys.stderr, flush=True)
                        results.setdefault("retried", []).append(
                            {"name": name, "why": fault, "error": result.get("error")})
                        stop_px4(px4)
                        work = Path(tempfile.mkdtemp(prefix="uav-oa-px4-", dir=SCRATCH[0]))
                        results["workdirs"].append(str(work))
                        CURRENT_WORK[0] = str(work)
                        px4 = start_px4(work)
                        results.setdefault("px4_reboots", 0)
                        results["px4_reboots"] += 1
                        continue
                    break
                result.update(name=name, wall_s=round(time.monotonic() - started, 1))
                results["runs"].append(result)
                args.out.write_text(json.dumps(results, default=str, indent=1))
                time.sleep(3.0)  # PX4 settles after the disarm before the next arming
    finally:
        tap.close()
        stop_px4(px4)
        results["wall_s"] = round(time.monotonic() - t0, 1)
        results["px4_log_tail"] = (work / "px4.log").read_text(errors="replace")[-3000:]
        args.out.write_text(json.dumps(results, default=str, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
