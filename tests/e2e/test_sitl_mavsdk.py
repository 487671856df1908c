"""The SITL vehicle flown by the real MAVSDK (pip ``mavsdk`` 4, ``mavsdk.asyncio``) over real UDP loopback.

Every test starts its own :class:`SitlVehicle` on its own free ports (the vehicle binds ephemeral
local ports and sends to a free remote port where the MAVSDK client listens with ``udpin://``).
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import math
import socket
import struct
import threading
import time
from collections.abc import AsyncIterator, Callable
from typing import Any

import numpy as np
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, System
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.offboard import OffboardAsync, OffboardError, OffboardResult, VelocityBodyYawspeed
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode as TelFlightMode
from mavsdk.asyncio.plugins.telemetry import LandedState as TelLandedState
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from pymavlink.dialects.v20 import common as mavlink2

from flight.actions import VelocityCommand
from sim.env import UavOAEnv
from sim.scene import Box, Region, World
from sim.sitl.estimator import EstimatorConfig
from sim.sitl.px4 import COLLISION_TEXT, PARAMS, CommanderConfig, FlightMode, LandedState, respawn_text
from sim.sitl.runner import run_sitl
from sim.sitl.vehicle import SitlConfig, SitlVehicle, VehicleSnapshot

pytestmark = pytest.mark.timeout(120)

M = mavlink2


# ---- helpers -------------------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("0.0.0.0", 0))
        return int(s.getsockname()[1])


def open_world(wall_at_x: float | None = None) -> World:
    """A 40 x 40 m empty hall (walls far away), optionally with a wall across +x at ``wall_at_x``."""
    boxes = [
        Box((0.0, 20.0, 1.5), (40.4, 0.4, 3.0), kind="wall"),
        Box((0.0, -20.0, 1.5), (40.4, 0.4, 3.0), kind="wall"),
        Box((20.0, 0.0, 1.5), (0.4, 40.4, 3.0), kind="wall"),
        Box((-20.0, 0.0, 1.5), (0.4, 40.4, 3.0), kind="wall"),
    ]
    if wall_at_x is not None:
        boxes.append(Box((wall_at_x + 0.2, 0.0, 1.5), (0.4, 8.0, 3.0), kind="wall"))
    return World(name="Open", boxes=tuple(boxes), spawn=Region((-1.0, 1.0), (-1.0, 1.0)))


def config(**kwargs: Any) -> SitlConfig:
    """These tests check the MAVLink mapping against the simulated truth, so the vehicle reports the world's
    frame (no estimator offset) and arms at once; PX4's offset, drift and boot delay are tested, with a
    client that copes with them, in ``test_fly_px4_timing.py``."""
    base: dict[str, Any] = {
        "api_port": free_port(),
        "api_local_port": 0,
        "gcs_port": free_port(),
        "gcs_local_port": 0,
        "estimator": EstimatorConfig.exact(),
        "commander": CommanderConfig(arming_delay_s=0.0),
    }
    base.update(kwargs)
    return SitlConfig(**base)


@contextlib.asynccontextmanager
async def mavsdk_client(port: int, timings: dict[str, float] | None = None) -> AsyncIterator[System]:
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as sdk:
        t0 = time.perf_counter()
        await sdk.add_any_connection(f"udpin://0.0.0.0:{port}")
        system = await sdk.first_autopilot(timeout_s=10)
        assert system is not None, "MAVSDK saw no autopilot"
        if timings is not None:
            timings["connect_s"] = time.perf_counter() - t0
        yield system


async def first(gen: AsyncIterator[Any], timeout: float = 5.0, where: Callable[[Any], bool] | None = None) -> Any:
    async def take() -> Any:
        async for item in gen:
            if where is None or where(item):
                return item
        raise AssertionError("stream ended")

    return await asyncio.wait_for(take(), timeout)


async def until(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return
        await asyncio.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


async def arm_and_take_off(vehicle: SitlVehicle, action: ActionAsync, altitude: float = 1.2) -> None:
    """Take off ``altitude`` above where it stands (PX4's home), the avoidance altitude by default."""
    await action.set_takeoff_altitude(altitude)
    home_z = vehicle.state.position[2]
    await action.arm()
    await action.takeoff()
    await until(lambda: vehicle.mode is FlightMode.HOLD and not vehicle.state.on_ground, 15.0, "takeoff")
    await until(
        lambda: abs(vehicle.state.velocity[2]) < 0.05 and abs(vehicle.state.position[2] - home_z - altitude) < 0.1,
        10.0,
        "a settled hover",
    )


def heading_frame(yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward and right unit vectors (ENU xy) for an ENU yaw."""
    return np.array([math.cos(yaw), math.sin(yaw)]), np.array([math.sin(yaw), -math.cos(yaw)])


def yaw_diff_deg(a: float, b: float) -> float:
    return math.degrees(math.remainder(a - b, 2 * math.pi))


# ---- telemetry, parameters, takeoff and landing --------------------------------------------------
def test_telemetry_params_takeoff_land_disarm() -> None:
    cfg = config(world="Env-1", speedup=2.0)
    timings: dict[str, float] = {}

    async def scenario(v: SitlVehicle) -> None:
        async with mavsdk_client(cfg.api_port, timings) as system:
            tel, action, param = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
            x, y, yaw = v.start_pose
            # position / attitude / heading / armed / mode / battery / health / landed state / home
            pos = await first(tel.subscribe_position())
            lat = cfg.origin_lat_deg + math.degrees(y / 6378137.0)
            lon = cfg.origin_lon_deg + math.degrees(x / (6378137.0 * math.cos(math.radians(cfg.origin_lat_deg))))
            assert pos.latitude_deg == pytest.approx(lat, abs=2e-7)
            assert pos.longitude_deg == pytest.approx(lon, abs=2e-7)
            assert pos.relative_altitude_m == pytest.approx(0.0, abs=0.01)  # home is where it stands, as on PX4
            heading = await first(tel.subscribe_heading())
            assert yaw_diff_deg(math.radians(heading.heading_deg), math.pi / 2 - yaw) == pytest.approx(0.0, abs=1.0)
            att = await first(tel.subscribe_attitude_euler())
            assert yaw_diff_deg(math.radians(att.yaw_deg), math.pi / 2 - yaw) == pytest.approx(0.0, abs=1.0)
            assert abs(att.roll_deg) < 2.0 and abs(att.pitch_deg) < 2.0
            pv = await first(tel.subscribe_position_velocity_ned())
            assert (pv.position.north_m, pv.position.east_m) == pytest.approx((y, x), abs=0.01)
            assert await first(tel.subscribe_armed()) is False
            assert await first(tel.subscribe_flight_mode()) == TelFlightMode.HOLD
            battery = await first(tel.subscribe_battery())
            assert battery.voltage_v == pytest.approx(16.8, abs=0.1) and battery.remaining_percent == 100.0
            health = await first(tel.subscribe_health(), where=lambda h: h.is_home_position_ok)
            assert health.is_armable and health.is_global_position_ok and health.is_local_position_ok
            assert health.is_gyrometer_calibration_ok and health.is_accelerometer_calibration_ok
            assert await first(tel.subscribe_landed_state()) == TelLandedState.ON_GROUND
            home = await first(tel.subscribe_home())
            assert (home.local_north_m, home.local_east_m) == pytest.approx((y, x), abs=0.01)

            # SET_MESSAGE_INTERVAL through MAVSDK changes the stream on that link only
            await tel.set_rate_attitude_euler(10.0)
            rates = v.stream_rates()
            assert rates["api"]["ATTITUDE"] == pytest.approx(10.0) and rates["gcs"]["ATTITUDE"] == pytest.approx(20.0)

            # parameters through MAVSDK
            assert await param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(2.5)  # PX4's default
            assert await action.get_takeoff_altitude() == pytest.approx(2.5)
            await action.set_takeoff_altitude(1.5)
            assert await action.get_takeoff_altitude() == pytest.approx(1.5)
            assert v.params["MIS_TAKEOFF_ALT"] == pytest.approx(1.5)
            assert await param.get_param_int("COM_OBL_RC_ACT") == 0
            await param.set_param_int("COM_OBL_RC_ACT", 4)
            assert v.params["COM_OBL_RC_ACT"] == 4
            await param.set_param_int("COM_OBL_RC_ACT", 5)
            assert await param.get_param_float("COM_OF_LOSS_T") == pytest.approx(1.0)
            await param.set_param_float("COM_DISARM_LAND", 1.0)
            everything = await param.get_all_params()
            ints = {p.name: p.value for p in everything.int_params}
            floats = {p.name: p.value for p in everything.float_params}
            assert set(ints) | set(floats) == {s.name for s in PARAMS}
            assert ints["NAV_DLL_ACT"] == 0 and ints["COM_RCL_EXCEPT"] == 0
            assert floats["MPC_XY_VEL_MAX"] == pytest.approx(12.0) and floats["COM_DISARM_LAND"] == pytest.approx(1.0)

            # arm, take off to the new altitude, land, auto-disarm
            t0 = time.perf_counter()
            await action.arm()
            timings["arm_s"] = time.perf_counter() - t0
            assert await first(tel.subscribe_armed(), where=bool) is True
            await action.takeoff()
            await first(tel.subscribe_landed_state(), where=lambda s: s == TelLandedState.IN_AIR, timeout=10.0)
            await until(lambda: v.mode is FlightMode.HOLD, 10.0, "takeoff complete")
            await asyncio.sleep(0.5)
            assert v.state.position[2] == pytest.approx(1.5, abs=0.1)
            rel = await first(tel.subscribe_position())
            assert rel.relative_altitude_m == pytest.approx(1.5, abs=0.12)
            assert await first(tel.subscribe_flight_mode()) == TelFlightMode.HOLD
            assert math.hypot(v.state.position[0] - x, v.state.position[1] - y) < 0.1

            # the camera hook renders the current view
            rgb, depth, t_frame = v.render_camera(64, 48)
            origin, rot, _ = v.latest_camera_pose()
            assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8 and depth.shape == (48, 64)
            assert origin[2] == pytest.approx(v.state.position[2], abs=0.05) and rot.shape == (3, 3)
            assert t_frame > 0.0

            await action.land()
            await first(tel.subscribe_armed(), where=lambda a: a is False, timeout=15.0)
            assert v.snapshot.landed_state is LandedState.ON_GROUND
            assert await first(tel.subscribe_landed_state()) == TelLandedState.ON_GROUND
            texts = v.event_texts()
            for text in (
                "Armed by external command",
                "Takeoff to 1.50 m",
                "Landing detected",
                "Auto-disarmed after landing",
            ):
                assert text in texts
            # Wh from the battery model = the JSBSim energy the gym environment counts
            snap = v.snapshot
            assert snap.battery_energy_wh == pytest.approx(snap.state.energy_wh, rel=0.03)
            assert snap.battery_energy_wh > 0.05

    with SitlVehicle(cfg) as vehicle:
        asyncio.run(scenario(vehicle))
        assert vehicle.stats["handler_errors"] == 0 and vehicle.running
    print(f"\nMAVSDK connect {timings['connect_s'] * 1000:.0f} ms, arm ack {timings['arm_s'] * 1000:.0f} ms")


# ---- offboard flight, compared with the gym environment ------------------------------------------
def test_offboard_flies_forward_and_turning_like_the_gym_env() -> None:
    world = open_world()
    cfg = config(world=world, start_pose=(0.0, 0.0, 0.4), speedup=1.0)
    record: dict[str, Any] = {}

    async def scenario(v: SitlVehicle) -> None:
        async with mavsdk_client(cfg.api_port) as system:
            tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            await arm_and_take_off(v, action)
            with pytest.raises(OffboardError) as no_setpoint:
                await offboard.start()  # MAVSDK itself refuses without a setpoint
            assert no_setpoint.value.result == OffboardResult.NO_SETPOINT_SET
            await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
            with pytest.raises(OffboardError) as denied:
                await offboard.start()  # the vehicle refuses: the stream is not 0.5 s old yet
            assert denied.value.result == OffboardResult.COMMAND_DENIED
            await asyncio.sleep(0.7)
            t0 = time.perf_counter()
            await offboard.start()
            record["offboard_start_s"] = time.perf_counter() - t0
            assert v.mode is FlightMode.OFFBOARD
            assert (
                await first(tel.subscribe_flight_mode(), where=lambda m: m == TelFlightMode.OFFBOARD)
                == TelFlightMode.OFFBOARD
            )
            await asyncio.sleep(0.5)

            plan = [
                VelocityCommand(1.0, 0.0, 0.0, 0.0),
                VelocityCommand(0.5, 0.0, 0.0, 45.0),
                VelocityCommand(0.0, 0.0, 0.0, 0.0),
            ]
            durations = [3.0, 3.0, 1.5]
            states = [v.state]
            times = [v.sim_time]
            for cmd, dur in zip(plan, durations, strict=True):
                await offboard.set_velocity_body(VelocityBodyYawspeed(*cmd))
                times.append(v.sim_time)
                states.append(v.state)
                await asyncio.sleep(dur)
            times.append(v.sim_time)
            states.append(v.state)
            record.update(plan=plan, times=times, states=states)

            await offboard.stop()
            assert v.mode is FlightMode.HOLD
            await action.land()
            await until(lambda: not v.armed, 15.0, "auto-disarm after landing")

    with SitlVehicle(cfg) as vehicle:
        asyncio.run(scenario(vehicle))

    states, times, plan = record["states"], record["times"], record["plan"]
    s0 = states[1]  # at the first command
    fwd, right = heading_frame(s0.yaw)
    p = [np.array(s.position[:2]) for s in states]
    # 1) straight: about 3 m along the heading, little sideways
    d1 = p[2] - p[1]
    assert float(d1 @ fwd) == pytest.approx(1.0 * (times[2] - times[1]) - 0.25, abs=0.3)
    assert abs(float(d1 @ right)) < 0.15
    # 2) turning right at 45 deg/s: the ENU yaw falls by about 135 deg
    assert yaw_diff_deg(states[3].yaw, states[2].yaw) == pytest.approx(-45.0 * (times[3] - times[2]), abs=10.0)
    assert abs(states[1].position[2] - states[-1].position[2]) < 0.15  # height kept (down = 0)

    # 3) the gym environment, stepped with the same commands for the same simulated durations
    env = UavOAEnv(world)
    try:
        env.reset(seed=0, options={"pose": (s0.position[0], s0.position[1], s0.yaw)})
        env_states = [env.sim.state]
        for i, cmd in enumerate(plan):
            env_states.append(env.sim.advance(cmd, times[i + 2] - times[i + 1], env.np_random))
    finally:
        env.close()
    for k, (sitl, gym) in enumerate(zip(states[1:], env_states, strict=True)):
        err = math.dist(sitl.position[:2], gym.position[:2])
        assert err < 0.3, f"segment {k}: SITL {sitl.position} vs env {gym.position}"
        assert abs(yaw_diff_deg(sitl.yaw, gym.yaw)) < 5.0, f"segment {k}: yaw"
    errors = [math.dist(a.position, b.position) for a, b in zip(states[1:], env_states, strict=True)]
    print(
        f"\noffboard start ack {record['offboard_start_s'] * 1000:.0f} ms; SITL-vs-env position error per "
        f"segment end: {', '.join(f'{e * 1000:.1f} mm' for e in errors)}; command times {times[1:]}"
    )


# ---- offboard refused without a stream (raw MAVLink) ---------------------------------------------
class RawClient:
    """A bare pymavlink client on a UDP socket talking to the vehicle's API link."""

    def __init__(self, vehicle: SitlVehicle) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.addr = ("127.0.0.1", vehicle.local_ports["api"])
        self.mav = mavlink2.MAVLink(None, srcSystem=250, srcComponent=190)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True

    def close(self) -> None:
        self.sock.close()

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.addr)

    def command(self, cmd: int, *params: float, tries: int = 3) -> Any:
        """COMMAND_LONG, resent with ``confirmation`` + 1 when no ACK comes (the MAVLink command protocol's
        retransmission: a UDP reply can be dropped when this socket's buffer filled while it was not read)."""
        p = [*params, *[0.0] * (7 - len(params))]
        for confirmation in range(tries):
            self.send(self.mav.command_long_encode(1, 1, cmd, confirmation, *p))
            try:
                return self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd
                                 and m.target_system == 250, timeout=1.5)
            except AssertionError:
                continue
        raise AssertionError(f"no COMMAND_ACK for command {cmd} after {tries} tries")

    def wait(self, match: Callable[[Any], bool], timeout: float = 3.0) -> Any:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for m in self.parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA" and match(m):
                    return m
        raise AssertionError("no matching reply")

    def setpoint(self) -> None:
        self.send(
            self.mav.set_position_target_local_ned_encode(
                0, 1, 1, M.MAV_FRAME_BODY_NED, 0x05C7, 0, 0, 0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0.0
            )
        )


def test_offboard_refused_without_setpoint_stream_raw_mavlink() -> None:
    cfg = config(world=open_world(), start_pose=(0.0, 0.0, 0.0), speedup=1.0)
    with SitlVehicle(cfg) as v:
        c = RawClient(v)
        try:
            c.send(c.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            hb = c.wait(lambda m: m.get_type() == "HEARTBEAT")
            assert hb.autopilot == M.MAV_AUTOPILOT_PX4 and hb.type == M.MAV_TYPE_QUADROTOR
            assert hb.custom_mode == FlightMode.HOLD.custom_mode
            assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            ack = c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0)  # OFFBOARD, no setpoint ever
            assert ack.result == M.MAV_RESULT_DENIED and v.mode is FlightMode.HOLD
            for _ in range(4):  # 0.2 s of stream: still too short
                c.setpoint()
                time.sleep(0.05)
            assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_DENIED
            for _ in range(12):
                c.setpoint()
                time.sleep(0.05)
            assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == M.MAV_RESULT_ACCEPTED
            hb = c.wait(lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == FlightMode.OFFBOARD.custom_mode)
            assert hb is not None and v.mode is FlightMode.OFFBOARD
            # unknown and malformed commands get a clear answer
            assert c.command(31337).result == M.MAV_RESULT_UNSUPPORTED
            assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, math.nan).result == M.MAV_RESULT_DENIED
            assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4).result == M.MAV_RESULT_DENIED  # AUTO.MISSION
            assert (
                c.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, -1).result == M.MAV_RESULT_DENIED
            )
            assert (
                c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == M.MAV_RESULT_ACCEPTED
            )
            ver = c.wait(lambda m: m.get_type() == "AUTOPILOT_VERSION")
            assert ver.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            # PARAM_REQUEST_LIST sends every parameter with its index and the count
            c.send(c.mav.param_request_list_encode(1, 1))
            seen: dict[str, Any] = {}
            while len(seen) < len(PARAMS):
                m = c.wait(lambda m: m.get_type() == "PARAM_VALUE")
                seen[m.param_id] = m
                assert m.param_count == len(PARAMS)
            act = seen["COM_OBL_RC_ACT"]
            assert act.param_type == M.MAV_PARAM_TYPE_INT32
            assert struct.unpack("<i", struct.pack("<f", act.param_value))[0] == 0
        finally:
            c.close()


# ---- offboard loss, seen from the ground-station link --------------------------------------------
def test_offboard_loss_failsafe_when_the_client_stops() -> None:
    cfg = config(world=open_world(), start_pose=(0.0, 0.0, 0.0), speedup=2.0)
    seen: dict[str, float] = {}

    async def gcs_watch(v: SitlVehicle, done: asyncio.Event) -> list[str]:
        texts: list[str] = []
        assert cfg.gcs_port is not None
        async with mavsdk_client(cfg.gcs_port) as system:
            tel = TelemetryAsync(system)

            async def collect() -> None:
                async for st in tel.subscribe_status_text():
                    texts.append(st.text)

            task = asyncio.create_task(collect())
            await done.wait()
            await asyncio.sleep(0.5)
            task.cancel()
        return texts

    async def scenario(v: SitlVehicle) -> None:
        done = asyncio.Event()
        gcs = asyncio.create_task(gcs_watch(v, done))
        async with mavsdk_client(cfg.api_port) as system:
            action, offboard = ActionAsync(system), OffboardAsync(system)
            await arm_and_take_off(v, action)
            await offboard.set_velocity_body(VelocityBodyYawspeed(0.3, 0.0, 0.0, 0.0))
            await asyncio.sleep(0.6)
            await offboard.start()
            await asyncio.sleep(1.0)
            assert v.mode is FlightMode.OFFBOARD
        # the API client is gone: no more setpoints
        seen["lost"] = v.sim_time
        await until(lambda: v.mode is FlightMode.HOLD, 5.0, "failsafe hold")
        seen["hold"] = v.sim_time
        await until(lambda: v.mode is FlightMode.LAND, 10.0, "failsafe land")
        seen["land"] = v.sim_time
        await until(lambda: not v.armed, 15.0, "auto-disarm")
        done.set()
        texts = await gcs
        assert "Failsafe: offboard lost, Hold" in texts
        assert "Failsafe: offboard lost, landing" in texts
        assert "Auto-disarmed after landing" in texts

    with SitlVehicle(cfg) as vehicle:
        asyncio.run(scenario(vehicle))
    # COM_OF_LOSS_T = 1 s (+ the last setpoints in flight), then 5 s of hold (simulated time)
    assert 0.8 <= seen["hold"] - seen["lost"] <= 1.6
    assert seen["land"] - seen["hold"] == pytest.approx(5.0, abs=0.1)


# ---- collision -----------------------------------------------------------------------------------
def test_collision_is_reported_once_and_blocks_arming_until_reboot() -> None:
    cfg = config(world=open_world(wall_at_x=2.5), start_pose=(0.0, 0.0, 0.0), speedup=2.0)

    async def scenario(v: SitlVehicle) -> None:
        async with mavsdk_client(cfg.api_port) as system:
            tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            texts: list[str] = []

            async def collect() -> None:
                async for st in tel.subscribe_status_text():
                    texts.append(st.text)

            task = asyncio.create_task(collect())
            await arm_and_take_off(v, action)
            await offboard.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0))
            await asyncio.sleep(0.6)
            await offboard.start()
            await until(lambda: v.collisions == 1, 10.0, "the collision")
            x_hit = v.state.position[0]
            assert 2.5 - 0.292 - 0.1 <= x_hit <= 2.5 - 0.292 + 0.05
            await until(lambda: v.state.on_ground, 5.0, "the crashed drone on the floor")
            await asyncio.sleep(1.0)
            assert texts.count(COLLISION_TEXT) == 1 and v.collisions == 1
            assert v.crashed and not v.armed
            with pytest.raises(ActionError):
                await action.arm()
            await action.reboot()
            await until(lambda: not v.crashed, 5.0, "the reboot")
            assert math.hypot(*v.state.position[:2]) < 0.05
            await action.arm()
            await action.disarm()
            task.cancel()

    with SitlVehicle(cfg) as vehicle:
        asyncio.run(scenario(vehicle))
        assert vehicle.event_texts().count(COLLISION_TEXT) == 1


def test_respawn_puts_the_vehicle_back_at_the_start_armed_in_offboard_with_its_battery() -> None:
    """``on_collision = "respawn"``: flown into a wall twice, the vehicle is put back at its start each time, at
    the height it hit at, at rest, and flies the streamed setpoint on; never the crash text, never disarmed."""
    cfg = config(world=open_world(wall_at_x=2.5), start_pose=(0.0, 0.0, 0.0), speedup=2.0, on_collision="respawn")
    respawned: list[tuple[VehicleSnapshot, VehicleSnapshot]] = []
    previous: list[VehicleSnapshot] = []

    def watch(snap: VehicleSnapshot) -> None:
        if previous and snap.respawns > previous[-1].respawns:
            respawned.append((previous[-1], snap))
        previous[:] = [snap]

    async def scenario(v: SitlVehicle) -> None:
        async with mavsdk_client(cfg.api_port) as system:
            tel, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
            texts: list[str] = []
            armed: list[bool] = []

            async def collect_texts() -> None:
                async for st in tel.subscribe_status_text():
                    texts.append(st.text)

            async def collect_armed() -> None:
                async for a in tel.subscribe_armed():
                    armed.append(a)

            tasks = [asyncio.create_task(collect_texts())]
            await arm_and_take_off(v, action)
            tasks.append(asyncio.create_task(collect_armed()))
            await offboard.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0))
            await asyncio.sleep(0.6)
            await offboard.start()
            await until(lambda: v.respawns == 2, 20.0, "two respawns")
            await until(lambda: respawn_text(2) in texts, 5.0, "the second respawn's status text")
            await asyncio.sleep(0.5)  # and it flies on
            assert texts.count(respawn_text(1)) == 1 and COLLISION_TEXT not in texts
            assert armed and all(armed), armed
            assert await first(tel.subscribe_flight_mode()) is TelFlightMode.OFFBOARD
            for task in tasks:
                task.cancel()

    with SitlVehicle(cfg) as vehicle:
        vehicle.add_listener(watch)
        asyncio.run(scenario(vehicle))
        assert vehicle.armed and vehicle.mode is FlightMode.OFFBOARD and not vehicle.crashed
    assert vehicle.collisions == vehicle.respawns == len(respawned) >= 2  # it keeps flying into the wall
    for before, after in respawned:
        assert before.state.position[0] > 2.0  # at the wall
        x, y, z = after.state.position
        assert math.hypot(x, y) < 0.01 and z == pytest.approx(before.state.position[2], abs=0.01)
        assert math.hypot(*after.state.velocity) < 0.01 and after.armed and after.mode is FlightMode.OFFBOARD
        assert after.battery_energy_wh >= before.battery_energy_wh > 0.0  # the pack is not refilled


# ---- fuzzing -------------------------------------------------------------------------------------
_DANGEROUS_COMMANDS = {
    M.MAV_CMD_COMPONENT_ARM_DISARM,
    M.MAV_CMD_NAV_TAKEOFF,
    M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_NAV_LOITER_UNLIM,
    M.MAV_CMD_DO_SET_MODE,
    M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
    M.MAV_CMD_SET_MESSAGE_INTERVAL,
}
_HANDLED_COMMANDS = sorted(_DANGEROUS_COMMANDS | {M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES})
_WEIRD = (math.nan, math.inf, -math.inf, 1e38, -1e38, 3.5, -1.0, 0.0, 1e-45)


def _obeyable(m: Any) -> bool:
    """Frames that would be *valid* orders (the fuzz must not legitimately land or disarm the drone)."""
    t = m.get_type()
    if t in ("COMMAND_LONG", "COMMAND_INT"):
        if m.command in (
            M.MAV_CMD_NAV_TAKEOFF,
            M.MAV_CMD_NAV_LAND,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
            M.MAV_CMD_NAV_LOITER_UNLIM,
        ):
            return True
        return m.command in _DANGEROUS_COMMANDS and math.isfinite(m.param1) and m.param1 == int(m.param1)
    if t == "SET_MODE":
        return True
    if t == "SET_POSITION_TARGET_LOCAL_NED":
        vals = (m.x, m.y, m.z, m.vx, m.vy, m.vz, m.yaw, m.yaw_rate)
        return m.coordinate_frame in (1, 8, 9) and all(math.isfinite(x) for x in vals)
    if t == "PARAM_SET":
        name = m.param_id
        return name in {s.name for s in PARAMS} and name != "MIS_TAKEOFF_ALT"
    return False


def fuzz_frames(n: int, seed: int = 1) -> list[bytes]:
    """``n`` bad frames: garbage, truncated frames, CRC-valid frames with bad values or mutated bytes,
    unknown message ids, messages the vehicle does not handle."""
    rng = np.random.default_rng(seed)
    mav = mavlink2.MAVLink(None, srcSystem=66, srcComponent=1)
    out: list[bytes] = []

    def weird() -> float:
        return float(_WEIRD[rng.integers(len(_WEIRD))]) if rng.random() < 0.7 else float(rng.normal() * 1e6)

    def ncmd() -> int:
        if rng.random() < 0.5:
            return int(rng.choice(_HANDLED_COMMANDS))
        return int(rng.integers(0, 65536))

    def valid() -> Any:
        k = int(rng.integers(9))
        if k == 0:
            return mav.command_long_encode(1, 1, ncmd(), 0, *[weird() for _ in range(7)])
        if k == 1:
            return mav.command_int_encode(
                1,
                1,
                int(rng.integers(0, 22)),
                ncmd(),
                0,
                0,
                *[weird() for _ in range(4)],
                int(rng.integers(-(2**31), 2**31)),
                int(rng.integers(-(2**31), 2**31)),
                weird(),
            )
        if k == 2:
            return mav.set_position_target_local_ned_encode(
                int(rng.integers(0, 2**32)),
                1,
                1,
                int(rng.integers(0, 22)),
                int(rng.integers(0, 65536)),
                *[weird() for _ in range(11)],
            )
        if k == 3:
            name = (
                bytes(rng.integers(32, 127, int(rng.integers(1, 17)), dtype=np.uint8))
                if rng.random() < 0.5
                else rng.choice([s.name for s in PARAMS]).encode()
            )
            return mav.param_set_encode(1, 1, name, weird(), int(rng.integers(0, 12)))
        if k == 4:
            return mav.param_request_read_encode(
                1, 1, bytes(rng.integers(0, 256, 16, dtype=np.uint8)), int(rng.integers(-32768, 32768))
            )
        if k == 5:
            return mav.set_mode_encode(1, int(rng.integers(0, 256)), int(rng.integers(0, 2**32)))
        if k == 6:
            return mav.manual_control_encode(
                1, *[int(rng.integers(-1000, 1001)) for _ in range(4)], int(rng.integers(0, 65536))
            )
        if k == 7:
            return mav.set_attitude_target_encode(
                0, 1, 1, int(rng.integers(0, 256)), [weird() for _ in range(4)], weird(), weird(), weird(), weird()
            )
        return mav.heartbeat_encode(
            int(rng.integers(0, 40)),
            int(rng.integers(0, 20)),
            int(rng.integers(0, 256)),
            int(rng.integers(0, 2**32)),
            int(rng.integers(0, 9)),
        )

    def acceptable(frame: bytes) -> bool:
        check = mavlink2.MAVLink(None)
        check.robust_parsing = True
        try:
            msgs = check.parse_buffer(frame) or []
        except Exception:
            return True
        return not any(m.get_type() != "BAD_DATA" and _obeyable(m) for m in msgs)

    while len(out) < n:
        kind = int(rng.integers(6))
        try:
            if kind == 0:  # garbage, sometimes with a MAVLink start byte
                g = bytearray(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes())
                if rng.random() < 0.5:
                    g[0] = 0xFD if rng.random() < 0.7 else 0xFE
                frame = bytes(g)
            elif kind == 1:  # truncated
                full = valid().pack(mav)
                frame = full[: int(rng.integers(1, len(full)))]
            elif kind in (2, 3):  # CRC-valid, bad values
                frame = valid().pack(mav)
            elif kind == 4:  # CRC-valid after mutating payload bytes
                msg = valid()
                buf = bytearray(msg.pack(mav))
                for _ in range(int(rng.integers(1, 6))):
                    i = int(rng.integers(10, len(buf) - 2))
                    buf[i] = int(rng.integers(0, 256))
                crc = mavlink2.x25crc(bytes(buf[1:-2]))
                crc.accumulate(struct.pack("B", msg.crc_extra))
                buf[-2:] = struct.pack("<H", crc.crc)
                frame = bytes(buf)
            else:  # unknown message id (valid framing, CRC over a made-up crc_extra)
                payload = rng.integers(0, 256, int(rng.integers(1, 60)), dtype=np.uint8).tobytes()
                msgid = int(rng.integers(12000, 2**24))
                hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, 66, 1, msgid & 0xFFFF, msgid >> 16)
                crc = mavlink2.x25crc(hdr[1:] + payload)
                crc.accumulate(bytes([int(rng.integers(0, 256))]))
                frame = hdr + payload + struct.pack("<H", crc.crc)
        except (struct.error, OverflowError, ValueError):
            continue
        if acceptable(frame):
            out.append(frame)
    return out


def test_fuzz_10000_bad_frames_while_flying() -> None:
    frames = fuzz_frames(10_500)
    cfg = config(world=open_world(), start_pose=(0.0, 0.0, 0.0), speedup=1.0)
    report: dict[str, float] = {}

    def blast(port: int) -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            t0 = time.perf_counter()
            for i, frame in enumerate(frames):
                s.sendto(frame, ("127.0.0.1", port))
                if i % 50 == 49:
                    time.sleep(0.015)  # ~3000 frames/s: the kernel's socket buffer never overflows
            report["fuzz_s"] = time.perf_counter() - t0

    async def scenario(v: SitlVehicle) -> None:
        async with mavsdk_client(cfg.api_port) as system:
            tel, action, offboard, param = (
                TelemetryAsync(system),
                ActionAsync(system),
                OffboardAsync(system),
                ParamAsync(system),
            )
            await arm_and_take_off(v, action)
            await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
            await asyncio.sleep(0.6)
            await offboard.start()
            before = dict(v.stats)
            fuzzer = threading.Thread(target=blast, args=(v.local_ports["api"],))
            fuzzer.start()
            while fuzzer.is_alive():
                await asyncio.sleep(0.1)
            fuzzer.join()
            await asyncio.sleep(0.3)
            received = v.stats["rx_datagrams"] - before["rx_datagrams"]
            report["received"] = received
            assert received >= len(frames)
            assert v.stats["rx_bad"] - before["rx_bad"] > 1000
            assert v.stats["rx_partial"] - before["rx_partial"] > 1000
            assert v.running and v.error is None
            assert v.stats["handler_errors"] == 0 and v.stats["tick_errors"] == 0
            assert v.armed and v.mode is FlightMode.OFFBOARD and not v.crashed
            for name, value in v.params.items():
                spec = next(s for s in PARAMS if s.name == name)
                assert math.isfinite(value) and spec.minimum <= value <= spec.maximum
            # it still answers ...
            assert await param.get_param_float("COM_OF_LOSS_T") == pytest.approx(1.0)
            count = 0
            async for _ in tel.subscribe_attitude_euler():
                count += 1
                if count == 20:
                    break
            # ... and obeys: hold, then fly 2 s forward at 1 m/s
            await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
            await asyncio.sleep(1.0)
            s0 = v.state
            down = max(-0.5, min(0.5, s0.position[2] - 1.2))
            await offboard.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, down, 0.0))
            await asyncio.sleep(2.0)
            await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
            s1 = v.state
            fwd, right = heading_frame(s0.yaw)
            d = np.array(s1.position[:2]) - np.array(s0.position[:2])
            assert float(d @ fwd) == pytest.approx(1.75, abs=0.35)
            assert abs(float(d @ right)) < 0.25
            await offboard.stop()
            await action.land()
            await until(lambda: not v.armed, 20.0, "auto-disarm")

    with SitlVehicle(cfg) as vehicle:
        asyncio.run(scenario(vehicle))
    print(f"\nfuzz: {len(frames)} frames in {report['fuzz_s']:.1f} s, {report['received']:.0f} datagrams handled")


def test_fuzz_unfiltered_frames_never_break_the_vehicle() -> None:
    """The same generator without the filter: valid orders (arm, land, modes, setpoints) mixed in.
    Whatever the vehicle does with them, it must neither fail nor stop streaming."""
    rng = np.random.default_rng(7)
    cfg = config(world=open_world(), start_pose=(0.0, 0.0, 0.0), speedup=4.0)
    with SitlVehicle(cfg) as v:
        c = RawClient(v)
        try:
            c.send(c.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            c.wait(lambda m: m.get_type() == "HEARTBEAT")
            assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == M.MAV_RESULT_ACCEPTED
            assert c.command(M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7).result == M.MAV_RESULT_ACCEPTED
            frames: list[bytes] = []
            mav = mavlink2.MAVLink(None, srcSystem=67, srcComponent=1)
            for _ in range(3000):  # valid orders with random values
                k = int(rng.integers(4))
                cmd = int(rng.choice(_HANDLED_COMMANDS))
                choices = [0.0, 1.0, 3.0, 4.0, 6.0, 129.0, 21196.0, -1.0, math.nan, 1e9]
                p = [float(rng.choice(choices)) for _ in range(7)]
                if k == 0:
                    msg = mav.command_long_encode(1, 1, cmd, 0, *p)
                elif k == 1:
                    msg = mav.set_position_target_local_ned_encode(
                        0,
                        1,
                        1,
                        int(rng.choice([1, 8, 9])),
                        int(rng.choice([0x05C7, 0x0DC7, 0x0FF8, 0x09F8, 0])),
                        *[float(rng.normal() * rng.choice([1.0, 1e3, 1e30])) for _ in range(11)],
                    )
                elif k == 2:
                    msg = mav.param_set_encode(
                        1,
                        1,
                        str(rng.choice([s.name for s in PARAMS])).encode(),
                        float(rng.normal() * 10),
                        int(rng.choice([6, 9])),
                    )
                else:
                    msg = mav.set_mode_encode(
                        1, int(rng.integers(0, 256)), int(rng.choice([m.custom_mode for m in FlightMode]))
                    )
                frames.append(msg.pack(mav))
            frames += fuzz_frames(3000, seed=3)
            order = rng.permutation(len(frames))
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                for i, j in enumerate(order):
                    s.sendto(frames[j], c.addr)
                    if i % 50 == 49:
                        time.sleep(0.015)
            time.sleep(0.5)
            assert v.running and v.error is None
            assert v.stats["handler_errors"] == 0 and v.stats["tick_errors"] == 0
            assert v.stats["rx_datagrams"] >= len(frames)
            # still answering: a fresh heartbeat arrives and a command is acknowledged
            c.wait(lambda m: m.get_type() == "HEARTBEAT")
            assert c.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION).result == M.MAV_RESULT_ACCEPTED
            c.wait(lambda m: m.get_type() == "HOME_POSITION")
            assert all(math.isfinite(x) for x in v.state.position)
        finally:
            c.close()


# ---- the runner ----------------------------------------------------------------------------------
def test_run_sitl_prints_where_to_connect_and_exits_cleanly() -> None:
    cfg = config(world=open_world(), start_pose=(0.0, 0.0, 0.0), speedup=1.0)
    out = io.StringIO()
    result: dict[str, int] = {}
    runner = threading.Thread(target=lambda: result.setdefault("rc", run_sitl(cfg, 2.5, out=out)))
    runner.start()

    async def connect() -> None:
        async with mavsdk_client(cfg.api_port) as system:
            assert await first(TelemetryAsync(system).subscribe_armed()) is False

    asyncio.run(connect())
    runner.join(timeout=15)
    assert not runner.is_alive() and result["rc"] == 0
    text = out.getvalue()
    assert f"udpin://0.0.0.0:{cfg.api_port}" in text and "stopped" in text
