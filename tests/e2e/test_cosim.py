"""``uav-oa cosim`` against a MAVLink autopilot: here our strict SITL vehicle (its local frame offset and
drifting like PX4's, its GCS link at PX4's default rates) stands in for PX4; the same code follows the
stock PX4 in ``test_px4_firmware.py``. The plugin flies on the co-simulation's camera."""

from __future__ import annotations

import asyncio
import json
import math
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import free_udp_ports
from test_fly import fly_config, open_hall

from flight.frames import Quaternion, euler_from_quaternion, ned_yaw_to_enu
from gcs_plugin.fly import PILOT_TOOK_OVER, run_flight
from sim.cosim.alignment import FrameAlignment, arming_origin
from sim.cosim.follower import CosimError, pymavlink_url
from sim.cosim.run import Cosim, CosimConfig, parse_spawn
from sim.scene import Box, Region, World
from sim.sitl.estimator import EstimatorConfig
from sim.sitl.vehicle import SitlConfig, SitlVehicle
from sim.stream.service import CameraStreamConfig


def test_alignment_maps_the_arming_pose_onto_the_spawn() -> None:
    a = FrameAlignment(origin_ned=(10.0, -3.0, 0.7), yaw_ned=0.0, spawn=(1.0, 2.0, 0.0), rest_z_m=0.12)
    at_arm = a.to_world((10.0, -3.0, 0.7), 0.0, 0.0, 0.0)
    assert (at_arm.x, at_arm.y, at_arm.z, at_arm.yaw) == pytest.approx((1.0, 2.0, 0.12, 0.0))
    # PX4 faced north (yaw_ned 0 = ENU pi/2), the world spawn faces +x: 1 m north in PX4 is 1 m +x here
    ahead = a.to_world((11.0, -3.0, -0.3), 0.0, 0.0, 0.0)
    assert (ahead.x, ahead.y, ahead.z) == pytest.approx((2.0, 2.0, 1.12))
    assert ned_yaw_to_enu(math.pi / 2) == pytest.approx(0.0)
    assert euler_from_quaternion(Quaternion(1.0, 0.0, 0.0, 0.0)) == pytest.approx((0.0, 0.0, 0.0))


def test_the_frame_is_fixed_where_the_vehicle_stood_at_arming_not_before_an_estimator_jump() -> None:
    """Poses of the last 2 s on the ground, oldest first: a 5 m jump of the estimator (our SITL's first 2 s, a
    stock PX4's before it is armable) ended before arming; the climb's first cm came in before the HEARTBEAT."""
    ground = [((5.0, 0.0, 0.70), 0.1), ((5.0, 0.0, 0.73), 0.1), ((0.0, 0.0, 0.72), 0.2), ((0.0, 0.01, 0.69), 0.2)]
    origin, yaw = arming_origin(ground)
    assert origin == (0.0, 0.01, 0.73) and yaw == 0.2  # across and in yaw the newest, in height the lowest
    with pytest.raises(ValueError, match="at least one pose"):
        arming_origin([])


def test_bad_options_are_one_clear_error() -> None:
    with pytest.raises(CosimError, match="udpin"):
        pymavlink_url("http://x")
    with pytest.raises(CosimError, match="x,y,yaw"):
        parse_spawn("1,2")
    with pytest.raises(CosimError, match="on-collision"):
        CosimConfig(on_collision="explode")


def _gcs_sitl(world: World, api: int, gcs: int, flight_drift_m_s: float = 0.0) -> SitlVehicle:
    return SitlVehicle(SitlConfig(world=world, api_port=api, api_local_port=0, gcs_port=gcs, gcs_local_port=0,
                                  start_pose=(0.0, 0.0, 0.0),
                                  estimator=EstimatorConfig(flight_drift_m_s=flight_drift_m_s))).start()


def _cosim(world: World, gcs: int, vport: int, tmp: Path, on_collision: str) -> Cosim:
    cam = CameraStreamConfig(rtp_port=None, jpeg_url=None, depth_url=f"depth+udp://127.0.0.1:{vport}",
                             width=160, height=120, fps=20)
    cfg = CosimConfig(world=world, autopilot=f"udpin://127.0.0.1:{gcs}", spawn=(0.0, 0.0, 0.0),
                      on_collision=on_collision, events=tmp / "events.jsonl", camera=cam, pose_timeout_s=10.0)
    return Cosim(cfg).start()


TRUTH_WINDOW_S = 0.3


@pytest.mark.parametrize("drift", [0.0, 0.25])
def test_the_plugin_flies_on_the_cosimulated_camera_and_the_pose_follows_the_truth(tmp_path: Path,
                                                                                   drift: float) -> None:
    """With ``drift`` the estimated height rises that fast above the truth in flight, as PX4 SIH's did: the
    co-simulation's camera stays at the true height through the rangefinder (the plugin's hold does too)."""
    world = open_hall()
    api, gcs, vport = free_udp_ports(3)
    vehicle = _gcs_sitl(world, api, gcs, drift)
    errors: list[float] = []  # against the nearest truth of the last TRUTH_WINDOW_S
    instant: list[float] = []  # against the truth at the same moment: a constant along-track offset shows here
    stop = threading.Event()
    try:
        cosim = _cosim(world, gcs, vport, tmp_path, "none")

        def sample() -> None:
            # The co-simulation's pose arrives over MAVLink, a few ms behind the truth; on a loaded host a
            # thread can stall for 100 ms at ~1 m/s. So each pose is matched against the truth of the last
            # 0.3 s (a late sample does not count against it) and, for the median, against the truth now.
            recent: deque[tuple[float, float, float]] = deque(maxlen=int(TRUTH_WINDOW_S / 0.01))
            tick = 0
            while not stop.wait(0.01):
                if cosim.alignment is not None and vehicle.armed:
                    recent.append(vehicle.state.position)
                    tick += 1
                    if tick % 5 == 0:
                        wp = cosim.world_pose
                        errors.append(min(math.dist((wp.x, wp.y, wp.z), s) for s in recent))
                        instant.append(math.dist((wp.x, wp.y, wp.z), recent[-1]))

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        try:
            summary = asyncio.run(run_flight(fly_config(api, vport, duration_s=4.0)))
        finally:
            stop.set()
            sampler.join()
            cosim.stop()
        result = cosim.summary()
    finally:
        vehicle.stop()
    assert summary.end_reason == "duration" and summary.landed, summary
    assert result["aligned"] and result["collisions"] == 0
    # 50 Hz asked with SET_MESSAGE_INTERVAL; the GCS link's default is 5 Hz (a loaded host delivers ~49.5)
    assert result["pose_rate_hz"] >= 25.0, result
    assert result["frames"] > 50 and result["pose_to_frame_ms_p99"] is not None
    assert result["true_path_m"] > 2.0
    err, now = np.asarray(errors), np.asarray(instant)
    print(f"\ncosim pose vs SITL truth over {err.size} samples: at the same moment p50 "
          f"{np.percentile(now, 50) * 100:.1f} cm, p99 {np.percentile(now, 99) * 100:.1f} cm; "
          f"nearest in {TRUTH_WINDOW_S} s p99 {np.percentile(err, 99) * 100:.1f} cm; {json.dumps(result)}")
    assert err.size > 50 and np.percentile(err, 99) < 0.10 and np.percentile(now, 50) < 0.03
    assert result["rangefinder_poses"] > 0.5 * result["frames"], result  # the GCS link sends it when asked


def test_a_collision_in_the_cosimulated_world_lands_the_autopilot(tmp_path: Path) -> None:
    """A wall only the co-simulation's world has, 3 m ahead: it lands the autopilot, which the plugin takes as
    someone else's mode change (the pilot wins), and the event is written."""
    empty = World(name="Empty", boxes=open_hall().boxes, spawn=Region((-1.0, 1.0), (-1.0, 1.0), (0.0, 0.0)))
    walled = World(name="Walled", boxes=(*empty.boxes, Box((3.0, 0.0, 1.5), (0.4, 8.0, 3.0), kind="wall")),
                   spawn=empty.spawn)
    api, gcs, vport = free_udp_ports(3)
    vehicle = _gcs_sitl(empty, api, gcs)
    try:
        cosim = _cosim(walled, gcs, vport, tmp_path, "land")
        try:
            summary = asyncio.run(run_flight(fly_config(api, vport, duration_s=15.0)))
        finally:
            cosim.stop()
        result = cosim.summary()
    finally:
        vehicle.stop()
    assert result["collisions"] == 1 and result["collision_surfaces"] == ["obstacle"], result
    assert summary.end_reason == PILOT_TOOK_OVER and summary.landed
    events: list[dict[str, Any]] = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert any(e["kind"] == "collision" and e["action"] == "land" for e in events)
    assert time.time() - events[-1]["t"] < 120
