"""``uav-oa fly`` against a vehicle with PX4's real timing and frames (the strict SITL): the mode shows only
in the 1 Hz HEARTBEAT, the local origin is not the floor and drifts, arming is refused after boot. Each
test here is one of the defects a stock PX4 showed (offboard judged too early, the wrong height, a
take-off time-out that left the drone in the air, the pilot's mode change overridden)."""

from __future__ import annotations

import asyncio
import itertools
import math
import socket
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import free_udp_ports
from pymavlink.dialects.v20 import common as mavlink2
from test_fly import fly_config, open_hall

from gcs_plugin.errors import LinkError
from gcs_plugin.fly import PILOT_TOOK_OVER, FlightHooks, FlightRun, run_flight
from sim.sitl.estimator import EstimatorConfig
from sim.sitl.px4 import CommanderConfig, FlightMode
from sim.sitl.vehicle import SitlConfig, SitlVehicle
from sim.stream.service import CameraStreamConfig, CameraStreamer

M = mavlink2
MAVSDK_SYSID = 245
"""MAVSDK's system id (the plugin's, on the wire)."""


class Wire:
    """Every message that reached the vehicle: (monotonic time, source system, type, command id)."""

    def __init__(self, vehicle: SitlVehicle) -> None:
        self.lock = threading.Lock()
        self.rx: list[tuple[float, int, str, int | None]] = []
        vehicle.message_listeners.append(self._on)

    def _on(self, t: float, m: Any) -> None:
        with self.lock:
            self.rx.append((t, m.get_srcSystem(), m.get_type(), getattr(m, "command", None)))

    def from_plugin_after(self, t0: float, types: tuple[str, ...]) -> list[tuple[float, int, str, int | None]]:
        with self.lock:
            return [r for r in self.rx if r[0] > t0 and r[1] == MAVSDK_SYSID and r[2] in types]


class GroundStation:
    """A second operator on the vehicle's ground-station link (sysid 255), as QGroundControl would be."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.vehicle: tuple[str, int] | None = None

    def _find_vehicle(self) -> tuple[str, int]:
        end = time.monotonic() + 5.0
        while self.vehicle is None and time.monotonic() < end:
            try:
                _data, addr = self.sock.recvfrom(65535)
                self.vehicle = addr
            except TimeoutError:
                continue
        assert self.vehicle is not None, "no traffic from the vehicle's ground-station link"
        return self.vehicle

    def set_mode(self, mode: FlightMode) -> None:
        main, sub = mode.value
        msg = self.mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                           int(main), int(sub), 0, 0, 0, 0)
        self.sock.sendto(msg.pack(self.mav), self._find_vehicle())

    def close(self) -> None:
        self.sock.close()


def _strict_sitl(port: int, vport: int, gcs_port: int | None = None, **kw: Any) -> tuple[SitlVehicle, CameraStreamer]:
    cfg = SitlConfig(world=open_hall(), api_port=port, api_local_port=0, gcs_port=gcs_port, gcs_local_port=0, **kw)
    vehicle = SitlVehicle(cfg).start()
    cam = CameraStreamConfig(rtp_port=None, jpeg_url=None, depth_url=f"depth+udp://127.0.0.1:{vport}",
                             width=160, height=120, fps=20)
    return vehicle, CameraStreamer(vehicle, cam).start()


def test_the_strict_vehicle_on_the_wire_as_a_ground_station_sees_it() -> None:
    """What a ground station (MAVProxy, QGroundControl) reads on the GCS link: arming refused with PX4's text
    while the estimator settles, the floor at the estimator's z (not 0), HEARTBEAT at 1 Hz only (a mode change
    shows in the next one, up to a second after the ACK), and sequence numbers that advance (no packet loss)."""
    api, gport = free_udp_ports(2)
    vehicle = SitlVehicle(SitlConfig(world=open_hall(), api_port=api, api_local_port=0, gcs_port=gport,
                                     gcs_local_port=0, commander=CommanderConfig(arming_delay_s=3.0))).start()
    gcs = GroundStation(gport)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True
    got: list[tuple[float, Any]] = []

    def pump(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data = gcs.sock.recv(65535)
            except TimeoutError:
                continue
            got.extend((time.monotonic(), m) for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA")

    try:
        pump(0.5)
        arm = gcs.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        gcs.sock.sendto(arm.pack(gcs.mav), gcs._find_vehicle())
        pump(1.0)
        acks = [m for _t, m in got if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_COMPONENT_ARM_DISARM]
        assert acks and acks[0].result == M.MAV_RESULT_TEMPORARILY_REJECTED
        assert any(m.get_type() == "STATUSTEXT" and "Preflight Fail" in m.text for _t, m in got)
        t_mode = time.monotonic()
        gcs.set_mode(FlightMode.POSCTL)
        pump(5.5)
    finally:
        gcs.close()
        vehicle.stop()
    window = [(t, m) for t, m in got if t >= t_mode]
    beats = [(t, m) for t, m in window if m.get_type() == "HEARTBEAT"]
    assert 4 <= len(beats) <= 6, f"{len(beats)} heartbeats in 5.5 s: PX4 sends 1 Hz, none extra on a mode change"
    ack_t = next(t for t, m in window if m.get_type() == "COMMAND_ACK" and m.command == M.MAV_CMD_DO_SET_MODE)
    shown = next(t for t, m in beats if m.custom_mode == FlightMode.POSCTL.custom_mode)
    assert 0.0 <= shown - ack_t <= 1.1
    z_floor = [m.z for _t, m in got if m.get_type() == "LOCAL_POSITION_NED"]
    assert z_floor and min(z_floor) > 0.3, "PX4's local origin is not the floor: the floor reads z > 0 (NED)"
    seqs = [m.get_seq() for _t, m in got]
    lost = sum((b - a - 1) % 256 for a, b in itertools.pairwise(seqs))
    assert lost / (lost + len(seqs)) < 0.01, f"a ground station would count {lost} lost of {lost + len(seqs)}"


def test_takeoff_time_out_lands_the_vehicle() -> None:
    """C: a failure after arming (here a take-off wait of 0.5 s) lands and disarms before the error."""
    port, vport = free_udp_ports(2)
    vehicle, stream = _strict_sitl(port, vport)
    try:
        with pytest.raises(LinkError, match="take-off"):
            asyncio.run(run_flight(fly_config(port, vport, takeoff_timeout_s=0.5)))
        assert not vehicle.armed and vehicle.state.on_ground
    finally:
        stream.stop()
        vehicle.stop()


@pytest.mark.parametrize("mode", [FlightMode.POSCTL, FlightMode.HOLD])
def test_the_pilot_wins(mode: FlightMode) -> None:
    """F: a ground station switches the mode mid-flight. The plugin sends nothing more (no setpoint, no mode
    or land command: checked on the wire), records until the pilot lands and disarms, and ends with
    ``pilot took over``; the pilot's mode is never overridden."""
    port, vport, gport = free_udp_ports(3)
    vehicle, stream = _strict_sitl(port, vport, gcs_port=gport)
    gcs = GroundStation(gport)
    wire = Wire(vehicle)
    marks: dict[str, Any] = {}
    try:

        def on_airborne(run: FlightRun) -> None:
            loop = asyncio.get_running_loop()

            def take_over() -> None:
                marks["t"] = time.monotonic()
                gcs.set_mode(mode)

            def pilot_lands() -> None:
                marks["mode_before_landing"] = vehicle.mode
                gcs.set_mode(FlightMode.LAND)

            loop.call_later(2.0, take_over)
            loop.call_later(6.0, pilot_lands)

        summary = asyncio.run(run_flight(fly_config(port, vport, duration_s=30.0),
                                         FlightHooks(on_airborne=on_airborne)))
        assert summary.end_reason == PILOT_TOOK_OVER, summary
        assert summary.landed and not vehicle.armed
        assert marks["mode_before_landing"] is mode, "the plugin overrode the pilot's mode"
        # MAVSDK stops its setpoint stream at the first HEARTBEAT showing the new mode (<= 1 s), then silence
        late = wire.from_plugin_after(marks["t"] + 1.2, ("SET_POSITION_TARGET_LOCAL_NED", "SET_MODE", "COMMAND_LONG",
                                                         "COMMAND_INT"))
        assert not late, f"the plugin kept commanding after the pilot took over: {late[:5]}"
        before = wire.from_plugin_after(marks["t"] - 1.0, ("SET_POSITION_TARGET_LOCAL_NED",))
        assert before, "the wire tap saw no setpoints at all: the check above proves nothing"
    finally:
        gcs.close()
        stream.stop()
        vehicle.stop()


def test_analyze_measures_from_arming_to_disarm(tmp_path: Path) -> None:
    """E: the estimator jumps on the ground before take-off (and drifts after landing); ``analyze`` measures
    path and altitude inside the armed window only, and reports the window."""
    from gcs_plugin.analysis.metrics import compute
    from gcs_plugin.analysis.reader import read_bag
    from gcs_plugin.analysis.series import load_flight

    est = EstimatorConfig(settle_s=5.0, jump_m=5.0, flight_drift_m_s=0.0)  # the origin alone: no drift in flight
    port, vport = free_udp_ports(2)
    vehicle, stream = _strict_sitl(port, vport, estimator=est, commander=CommanderConfig(arming_delay_s=5.0))
    true_path = [0.0]
    last: list[tuple[float, float]] = []

    def on_step(snap: Any) -> None:
        if snap.armed:
            x, y, _z = snap.state.position
            if last:
                true_path[0] += math.hypot(x - last[0][0], y - last[0][1])
            last[:] = [(x, y)]

    vehicle.add_listener(on_step)
    bag = tmp_path / "flight"
    try:
        summary = asyncio.run(run_flight(fly_config(port, vport, bag=bag, duration_s=4.0)))
    finally:
        stream.stop()
        vehicle.stop()
    assert summary.landed and summary.end_reason == "duration"
    m = compute(read_bag([bag], load_flight)).to_dict()
    assert m["flight_window_s"] is not None and m["flight_window"]["source"] == "events"
    assert m["flight_window"]["left_out_odometry"] > 0
    assert m["path_length_m"] == pytest.approx(true_path[0], rel=0.15, abs=0.3), (m["path_length_m"], true_path)
    assert m["path_length_3d_m"] >= m["path_length_m"]
    assert m["altitude_min_m"] > -0.3, "altitude is above the take-off point, not PX4's origin"
    assert m["altitude_max_m"] == pytest.approx(1.2, abs=0.3)


def test_a_ground_station_gets_ftp_naks_at_once_and_its_amsl_takeoff_as_px4_takes_it() -> None:
    """MAVProxy's parameter fetch tries MAVLink FTP first: a NAK at once (not ~11 s of silence) lets it fall
    back. Its ``takeoff 1.5`` is NAV_TAKEOFF at 1.5 m AMSL, below the vehicle: PX4 climbs MIS_TAKEOFF_ALT."""
    api, gport = free_udp_ports(2)
    vehicle = SitlVehicle(SitlConfig(world=open_hall(), api_port=api, api_local_port=0, gcs_port=gport,
                                     gcs_local_port=0, commander=CommanderConfig(arming_delay_s=0.0),
                                     estimator=EstimatorConfig(flight_drift_m_s=0.0))).start()  # the true climb
    gcs = GroundStation(gport)
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True

    def wait(match: Any, timeout: float) -> tuple[float, Any]:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                data = gcs.sock.recv(65535)
            except TimeoutError:
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA" and match(m):
                    return time.monotonic(), m
        raise AssertionError("no reply")

    try:
        addr = gcs._find_vehicle()
        payload = bytearray(251)
        payload[0:2], payload[3], payload[4] = (7).to_bytes(2, "little"), 4, 16  # seq 7, OpenFileRO, 16 bytes
        payload[12:28] = b"@PARAM/param.pck"
        t0 = time.monotonic()
        gcs.sock.sendto(gcs.mav.file_transfer_protocol_encode(0, 1, 1, list(payload)).pack(gcs.mav), addr)
        t1, nak = wait(lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL", 2.0)
        reply = bytes(nak.payload)
        assert t1 - t0 < 0.5 and reply[3] == 129 and reply[5] == 4 and reply[12] == 10
        assert int.from_bytes(reply[0:2], "little") == 8
        home_z = vehicle.state.position[2]
        for cmd, p1, p7 in ((M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0), (M.MAV_CMD_NAV_TAKEOFF, 0.0, 1.5)):
            msg = gcs.mav.command_long_encode(1, 1, cmd, 0, p1, 0, 0, math.nan, math.nan, math.nan, p7)
            gcs.sock.sendto(msg.pack(gcs.mav), addr)
            _t, ack = wait(lambda m, cmd=cmd: m.get_type() == "COMMAND_ACK" and m.command == cmd, 2.0)
            assert ack.result == M.MAV_RESULT_ACCEPTED, (cmd, ack.result)
        assert vehicle.wait_until(lambda v: v.mode is FlightMode.HOLD and not v.state.on_ground, 15.0)
        assert vehicle.state.position[2] - home_z == pytest.approx(2.5, abs=0.15)  # PX4's MIS_TAKEOFF_ALT
    finally:
        gcs.close()
        vehicle.stop()
