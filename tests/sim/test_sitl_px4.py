"""The PX4-like rules of the SITL vehicle as pure logic: modes, parameters, the offboard stream rule,
failsafes, auto-disarm and collisions, driven by a fake clock and a kinematic fake vehicle."""

from __future__ import annotations

import math
import struct

import pytest

from flight.actions import VelocityCommand
from flight.frames import enu_to_level_frd, level_frd_to_enu
from sim.sitl.clock import FakeClock, SimClock
from sim.sitl.px4 import (
    COLLISION_TEXT,
    PARAMS,
    Commander,
    CommanderConfig,
    Control,
    FlightMode,
    LandDetector,
    LandedState,
    Observation,
    OffboardSetpoint,
    ParamStore,
    ParamType,
    Result,
    SetpointKind,
    SetpointStream,
    decode_custom_mode,
    encode_custom_mode,
    respawn_text,
)

GROUND_Z = 0.12
DT = 0.02


class FakeVehicle:
    """A kinematic quadrotor: flies the commanded velocity exactly, falls at 2 m/s with motors off."""

    def __init__(self, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        self.pos = [x, y, GROUND_Z]
        self.vel = [0.0, 0.0, 0.0]
        self.yaw = yaw

    def obs(self) -> Observation:
        return Observation(
            (self.pos[0], self.pos[1], self.pos[2]),
            (self.vel[0], self.vel[1], self.vel[2]),
            self.yaw,
            self.pos[2] <= GROUND_Z + 1e-6,
        )

    def step(self, control: Control, dt: float) -> None:
        if control.motors_armed:
            c = control.command
            ve, vn, vu = level_frd_to_enu(c.forward_m_s, c.right_m_s, c.down_m_s, self.yaw)
            self.yaw = math.remainder(self.yaw - math.radians(c.yawspeed_deg_s) * dt, 2 * math.pi)
        else:
            ve, vn, vu = 0.0, 0.0, (-2.0 if self.pos[2] > GROUND_Z else 0.0)
        self.vel = [ve, vn, vu]
        self.pos = [self.pos[0] + ve * dt, self.pos[1] + vn * dt, max(GROUND_Z, self.pos[2] + vu * dt)]
        if self.pos[2] <= GROUND_Z:
            self.vel[2] = 0.0


class Sim:
    """Commander + fake vehicle + fake clock."""

    def __init__(self, **params: float) -> None:
        self.clock = FakeClock()
        self.vehicle = FakeVehicle()
        store = ParamStore()
        # the avoidance flight's take-off altitude and PX4's slower indoor speeds, unless a test says otherwise
        for k, v in {"MIS_TAKEOFF_ALT": 1.2, "MPC_TKO_SPEED": 1.0, "MPC_LAND_SPEED": 0.5, **params}.items():
            assert store.set(k, v)
        self.cmd = Commander(store, CommanderConfig(arming_delay_s=0.0))  # the boot delay: its own test
        self.cmd.reset(self.clock.now(), self.vehicle.obs())
        self.texts: list[str] = []
        self.setpoint: OffboardSetpoint | None = None
        self.setpoint_rate_hz = 20.0
        self._next_sp = 0.0

    @property
    def now(self) -> float:
        return self.clock.now()

    def run(self, seconds: float) -> None:
        end = self.now + seconds
        while self.now < end - 1e-9:
            if self.setpoint is not None and self.now >= self._next_sp - 1e-9:
                self.cmd.setpoint(self.now, self.setpoint)
                self._next_sp = self.now + 1.0 / self.setpoint_rate_hz
            control = self.cmd.update(self.now, self.vehicle.obs())
            self.vehicle.step(control, DT)
            self.clock.advance(DT)
        self.texts += [e.text for e in self.cmd.drain_events()]

    def stream(self, forward: float = 0.0, right: float = 0.0, down: float = 0.0, yaw_rate: float = 0.0) -> None:
        self.setpoint = OffboardSetpoint(SetpointKind.BODY_VELOCITY, (forward, right, down), yaw_rate)
        self._next_sp = self.now

    def airborne(self, altitude: float | None = None) -> None:
        assert self.cmd.arm(self.now) is Result.ACCEPTED
        assert self.cmd.takeoff(self.now, altitude) is Result.ACCEPTED
        self.run(4.0)
        assert self.cmd.mode is FlightMode.HOLD and not self.cmd.landed

    def offboard(self, forward: float = 1.0) -> None:
        self.stream(forward)
        self.run(0.6)
        assert self.cmd.set_mode(self.now, FlightMode.OFFBOARD) is Result.ACCEPTED


# ---- modes ---------------------------------------------------------------------------------------
def test_custom_mode_encoding_is_px4s() -> None:
    assert encode_custom_mode(6, 0) == 6 << 16
    assert FlightMode.OFFBOARD.custom_mode == 0x00060000
    assert FlightMode.POSCTL.custom_mode == 0x00030000
    assert FlightMode.TAKEOFF.custom_mode == (4 << 16) | (2 << 24)
    assert FlightMode.HOLD.custom_mode == (4 << 16) | (3 << 24)
    assert FlightMode.RTL.custom_mode == (4 << 16) | (5 << 24)
    assert FlightMode.LAND.custom_mode == (4 << 16) | (6 << 24)
    for mode in FlightMode:
        assert FlightMode.from_px4(*decode_custom_mode(mode.custom_mode)) is mode
    assert FlightMode.from_px4(4, 4) is None  # AUTO.MISSION is not flown here
    assert FlightMode.from_px4(1, 0) is None  # MANUAL
    assert FlightMode.from_px4(6, 9) is FlightMode.OFFBOARD  # sub mode ignored outside AUTO
    assert FlightMode.HOLD.px4_name == "AUTO.LOITER"
    with pytest.raises(ValueError):
        encode_custom_mode(256, 0)


# ---- parameters ----------------------------------------------------------------------------------
def test_parameter_table_names_types_defaults() -> None:
    specs = {s.name: s for s in PARAMS}
    assert set(specs) >= {
        "MIS_TAKEOFF_ALT",
        "COM_OF_LOSS_T",
        "COM_OBL_RC_ACT",
        "COM_DISARM_LAND",
        "MPC_XY_VEL_MAX",
        "NAV_DLL_ACT",
        "COM_RCL_EXCEPT",
    }
    expected = {
        "MIS_TAKEOFF_ALT": (ParamType.REAL32, 2.5),  # PX4's defaults, as a stock PX4 starts
        "MPC_TKO_SPEED": (ParamType.REAL32, 1.5),
        "MPC_LAND_SPEED": (ParamType.REAL32, 0.7),
        "COM_OF_LOSS_T": (ParamType.REAL32, 1.0),
        "COM_OBL_RC_ACT": (ParamType.INT32, 0),
        "COM_DISARM_LAND": (ParamType.REAL32, 2.0),
        "COM_DISARM_PRFLT": (ParamType.REAL32, 10.0),
        "MPC_XY_VEL_MAX": (ParamType.REAL32, 12.0),
        "NAV_DLL_ACT": (ParamType.INT32, 0),
        "COM_RCL_EXCEPT": (ParamType.INT32, 0),
    }
    for name, (ptype, default) in expected.items():
        assert specs[name].type is ptype and specs[name].default == default, name
        assert len(name) <= 16 and specs[name].description


def test_param_store_clamps_refuses_and_encodes_bytewise() -> None:
    p = ParamStore()
    assert p.get("MIS_TAKEOFF_ALT") == pytest.approx(2.5)
    assert p.set("MIS_TAKEOFF_ALT", 1.5) and p.get("MIS_TAKEOFF_ALT") == 1.5
    assert p.set("MIS_TAKEOFF_ALT", 1e9) and p.get("MIS_TAKEOFF_ALT") == 10.0  # clamped
    assert not p.set("MIS_TAKEOFF_ALT", math.nan) and p.get("MIS_TAKEOFF_ALT") == 10.0
    assert not p.set("MIS_TAKEOFF_ALT", math.inf)
    assert not p.set("COM_OBL_RC_ACT", 4.5)  # not an integer
    assert not p.set("COM_OBL_RC_ACT", 8)  # not one of the values
    assert p.set("COM_OBL_RC_ACT", -1) and p.get_int("COM_OBL_RC_ACT") == -1
    assert not p.set("NAV_DLL_ACT", 4)  # 4 is not a PX4 value
    assert p.set("COM_RCL_EXCEPT", 99) and p.get_int("COM_RCL_EXCEPT") == 15  # clamped bitmask
    assert not p.set("NO_SUCH_PARAM", 1.0)
    # PX4 byte-wise encoding: the int's bytes travel in the float field
    spec = p.spec("COM_OBL_RC_ACT")
    wire = ParamStore.encode(spec, -1)
    assert struct.pack("<f", wire) == struct.pack("<i", -1)
    assert ParamStore.decode(ParamStore.encode(spec, 5), ParamType.INT32) == 5
    assert ParamStore.decode(1.25, ParamType.REAL32) == 1.25
    assert ParamStore.decode(1.0, 3) is None  # a type PX4 does not use
    p.reset()
    assert p.get_int("COM_OBL_RC_ACT") == 0


# ---- the offboard stream rule --------------------------------------------------------------------
def test_offboard_needs_more_than_2hz_for_half_a_second() -> None:
    s = SetpointStream()
    assert not s.healthy(0.0)
    s.record(0.0)
    assert not s.healthy(0.0)
    t = 0.0
    while t < 0.45:
        t += 0.05
        s.record(t)
    assert not s.healthy(t)  # streaming, but not yet for 0.5 s
    s.record(0.55)
    assert s.healthy(0.55)
    assert not s.healthy(1.1)  # stale: nothing for > 0.5 s
    s.record(1.2)  # after a gap the stream starts over
    assert not s.healthy(1.2)
    for i in range(1, 12):
        s.record(1.2 + 0.45 * i / 11 * 1.2)
    assert s.healthy(1.2 + 0.54)
    # a 1 Hz stream is never healthy
    slow = SetpointStream()
    for i in range(5):
        slow.record(float(i))
        assert not slow.healthy(float(i))


def test_land_detector_hysteresis() -> None:
    d = LandDetector(land_time_s=0.3, takeoff_time_s=0.1)
    assert d.landed
    assert d.update(0.0, False, 0.5) is None
    assert d.update(0.05, True, 0.0) is None  # a bounce resets
    assert d.update(0.10, False, 0.5) is None
    assert d.update(0.21, False, 0.5) == "takeoff" and not d.landed
    assert d.update(1.0, True, -1.0) is None  # touching but still moving fast
    assert d.update(1.1, True, 0.1) is None
    assert d.update(1.45, True, 0.1) == "landing" and d.landed


def test_frames_and_yaw_sign() -> None:
    # facing north (ENU yaw 90 deg): forward is +y, right is +x (east)
    ve, vn, vu = level_frd_to_enu(1.0, 0.0, 0.0, math.pi / 2)
    assert (ve, vn, vu) == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    ve, vn, vu = level_frd_to_enu(0.0, 1.0, 0.5, math.pi / 2)
    assert (ve, vn, vu) == pytest.approx((1.0, 0.0, -0.5), abs=1e-12)
    for yaw in (-2.0, 0.3, 3.0):
        assert enu_to_level_frd(*level_frd_to_enu(0.3, -0.7, 0.2, yaw), yaw) == pytest.approx(
            (0.3, -0.7, 0.2)
        )


# ---- the commander -------------------------------------------------------------------------------
def test_arm_takeoff_hold_land_and_auto_disarm() -> None:
    sim = Sim()
    assert sim.cmd.mode is FlightMode.HOLD and sim.cmd.landed_state is LandedState.ON_GROUND
    assert sim.cmd.takeoff(sim.now) is Result.DENIED  # disarmed
    sim.airborne()
    assert sim.vehicle.pos[2] == pytest.approx(GROUND_Z + 1.2, abs=0.1)  # MIS_TAKEOFF_ALT above home (where it stood)
    assert "Armed by external command" in sim.texts and "Takeoff detected" in sim.texts
    assert sim.cmd.landed_state is LandedState.IN_AIR
    sim.run(3.0)  # hold keeps the position
    assert sim.vehicle.pos[2] == pytest.approx(GROUND_Z + 1.2, abs=0.1)
    assert math.hypot(sim.vehicle.pos[0], sim.vehicle.pos[1]) < 0.05
    assert sim.cmd.disarm(sim.now) is Result.DENIED  # in the air
    assert sim.cmd.land(sim.now) is Result.ACCEPTED
    sim.run(0.5)
    assert sim.cmd.landed_state is LandedState.LANDING
    sim.run(2.5)  # 1.08 m at 0.5 m/s
    assert sim.cmd.landed and sim.cmd.armed and "Landing detected" in sim.texts
    sim.run(2.1)  # COM_DISARM_LAND = 2 s
    assert not sim.cmd.armed and "Auto-disarmed after landing" in sim.texts
    assert sim.cmd.mode is FlightMode.HOLD  # ready to arm again


def test_takeoff_altitude_follows_the_parameter() -> None:
    sim = Sim(MIS_TAKEOFF_ALT=2.0)
    sim.airborne()
    sim.run(1.0)
    assert sim.vehicle.pos[2] == pytest.approx(GROUND_Z + 2.0, abs=0.1)


def test_preflight_auto_disarm_after_10_s_on_the_ground() -> None:
    sim = Sim()
    assert sim.cmd.arm(sim.now) is Result.ACCEPTED
    sim.run(9.8)
    assert sim.cmd.armed
    sim.run(0.4)
    assert not sim.cmd.armed and "Auto-disarmed: no takeoff" in sim.texts


def test_offboard_refused_without_stream_then_flies_the_setpoints() -> None:
    sim = Sim()
    sim.airborne()
    assert sim.cmd.set_mode(sim.now, FlightMode.OFFBOARD) is Result.DENIED
    sim.run(0.0)
    assert any("Offboard denied" in t for t in sim.texts)
    sim.stream(1.0)
    sim.run(0.2)
    assert sim.cmd.set_mode(sim.now, FlightMode.OFFBOARD) is Result.DENIED  # too short a stream
    sim.run(0.4)
    assert sim.cmd.set_mode(sim.now, FlightMode.OFFBOARD) is Result.ACCEPTED
    x0 = sim.vehicle.pos[0]
    sim.run(2.0)
    assert sim.vehicle.pos[0] - x0 == pytest.approx(2.0, abs=0.05)  # yaw 0: forward is +x (east)
    # turning right (clockwise, positive yaw speed) lowers the ENU yaw
    sim.stream(0.0, yaw_rate=math.radians(45.0))
    sim.run(1.0)
    assert sim.vehicle.yaw == pytest.approx(-math.radians(45.0), abs=0.03)


def test_bad_setpoints_are_ignored_or_clamped() -> None:
    sim = Sim(MPC_XY_VEL_MAX=3.0)
    sim.airborne()
    nan = OffboardSetpoint(SetpointKind.BODY_VELOCITY, (math.nan, 0.0, 0.0), 0.0)
    assert not sim.cmd.setpoint(sim.now, nan)
    assert not sim.cmd.setpoint(sim.now, OffboardSetpoint(SetpointKind.BODY_VELOCITY, (0.0, 0.0, 0.0), math.inf))
    assert sim.cmd.stream.count == 0
    sim.offboard(forward=1e30)
    control = sim.cmd.update(sim.now, sim.vehicle.obs())
    assert math.hypot(control.command.forward_m_s, control.command.right_m_s) == pytest.approx(3.0)


def test_offboard_loss_holds_then_lands_then_disarms() -> None:
    sim = Sim()
    sim.airborne()
    sim.offboard(forward=0.5)
    sim.run(1.0)
    sim.setpoint = None  # the client stops sending
    sim.run(0.9)
    assert sim.cmd.mode is FlightMode.OFFBOARD  # COM_OF_LOSS_T = 1 s not yet over
    sim.run(0.3)
    assert sim.cmd.mode is FlightMode.HOLD and sim.cmd.failsafe == "offboard lost"
    assert "Failsafe: offboard lost, Hold" in sim.texts
    x_hold = sim.vehicle.pos[0]
    sim.run(4.5)
    assert sim.cmd.mode is FlightMode.HOLD and abs(sim.vehicle.pos[0] - x_hold) < 0.2
    sim.run(0.7)  # failsafe_land_delay_s = 5 s
    assert sim.cmd.mode is FlightMode.LAND and "Failsafe: offboard lost, landing" in sim.texts
    sim.run(6.0)
    assert sim.cmd.landed and not sim.cmd.armed


@pytest.mark.parametrize(("action", "mode"), [(4, FlightMode.LAND), (3, FlightMode.RTL), (0, FlightMode.HOLD)])
def test_offboard_loss_action_follows_com_obl_rc_act(action: int, mode: FlightMode) -> None:
    sim = Sim(COM_OBL_RC_ACT=action)
    sim.airborne()
    sim.offboard(forward=0.5)
    sim.run(1.0)
    sim.setpoint = None
    sim.run(1.2)
    assert sim.cmd.mode is mode


def test_offboard_loss_terminate_cuts_the_motors() -> None:
    sim = Sim(COM_OBL_RC_ACT=6)
    sim.airborne()
    sim.offboard()
    sim.setpoint = None
    sim.run(1.2)
    assert not sim.cmd.armed
    sim.run(1.0)
    assert sim.vehicle.pos[2] == pytest.approx(GROUND_Z)


def test_rtl_flies_home_and_lands() -> None:
    sim = Sim()
    sim.airborne()
    sim.offboard(forward=1.0)
    sim.run(3.0)
    assert sim.vehicle.pos[0] > 2.5
    assert sim.cmd.return_to_launch(sim.now) is Result.ACCEPTED
    sim.run(6.0)
    assert math.hypot(sim.vehicle.pos[0], sim.vehicle.pos[1]) < 0.3
    sim.run(4.0)
    assert sim.cmd.landed and not sim.cmd.armed


def test_data_link_loss_action() -> None:
    sim = Sim(NAV_DLL_ACT=3)  # land
    sim.airborne()
    sim.cmd.link_heartbeat(sim.now)
    sim.run(9.0)
    assert sim.cmd.mode is FlightMode.HOLD
    sim.run(1.5)  # COM_DL_LOSS_T = 10 s
    assert sim.cmd.mode is FlightMode.LAND and "Failsafe: data link lost, Land" in sim.texts


def test_disarm_in_air_only_forced() -> None:
    sim = Sim()
    sim.airborne()
    assert sim.cmd.disarm(sim.now) is Result.DENIED
    assert sim.cmd.disarm(sim.now, force=True) is Result.ACCEPTED
    sim.run(1.0)
    assert sim.vehicle.pos[2] == pytest.approx(GROUND_Z)


def test_collision_is_announced_once_and_blocks_arming_until_reboot() -> None:
    sim = Sim()
    sim.airborne()
    assert sim.cmd.collision(sim.now)
    assert not sim.cmd.collision(sim.now)  # still the same crash
    sim.run(1.0)
    assert sim.texts.count(COLLISION_TEXT) == 1
    assert sim.cmd.crashed and not sim.cmd.armed and sim.cmd.collisions == 1
    assert sim.vehicle.pos[2] == pytest.approx(GROUND_Z)  # motors off: it fell
    assert sim.cmd.arm(sim.now) is Result.DENIED
    assert sim.cmd.set_mode(sim.now, FlightMode.OFFBOARD) is Result.DENIED
    assert not sim.cmd.armable(sim.now)
    assert sim.cmd.reboot(sim.now) is Result.ACCEPTED
    sim.cmd.reset(sim.now, sim.vehicle.obs())
    assert sim.cmd.arm(sim.now) is Result.ACCEPTED and sim.cmd.collisions == 1


def test_respawn_counts_the_collision_and_keeps_flying_offboard_from_the_new_pose() -> None:
    sim = Sim()
    sim.airborne()
    sim.offboard(forward=1.0)
    sim.run(1.0)
    sim.vehicle.pos, sim.vehicle.vel = [-3.0, 2.0, 1.2], [0.0, 0.0, 0.0]  # the simulation put it back
    sim.cmd.respawn(sim.now, sim.vehicle.obs())
    sim.run(1.0)
    assert sim.texts.count(respawn_text(1)) == 1 and COLLISION_TEXT not in sim.texts
    assert respawn_text(1) != COLLISION_TEXT  # what uav-oa fly ends a flight on
    assert sim.cmd.collisions == 1 and sim.cmd.respawns == 1
    assert sim.cmd.armed and not sim.cmd.crashed and sim.cmd.mode is FlightMode.OFFBOARD
    assert sim.vehicle.pos[0] == pytest.approx(-2.0, abs=0.05)  # 1 m/s forward (east) on from where it was put
    assert sim.cmd.set_mode(sim.now, FlightMode.HOLD) is Result.ACCEPTED
    sim.vehicle.pos, sim.vehicle.vel = [5.0, 5.0, 1.2], [0.0, 0.0, 0.0]
    sim.cmd.respawn(sim.now, sim.vehicle.obs())
    sim.run(2.0)
    assert sim.texts.count(respawn_text(2)) == 1 and sim.cmd.collisions == 2
    assert math.hypot(sim.vehicle.pos[0] - 5.0, sim.vehicle.pos[1] - 5.0) < 0.05  # Hold holds the new point


def test_posctl_holds_like_hold() -> None:
    sim = Sim()
    sim.airborne()
    assert sim.cmd.set_mode(sim.now, FlightMode.POSCTL) is Result.ACCEPTED
    z = sim.vehicle.pos[2]
    sim.run(2.0)
    assert sim.vehicle.pos[2] == pytest.approx(z, abs=0.05)


def test_yaw_hold_turns_the_short_way() -> None:
    sim = Sim()
    sim.airborne()
    obs = sim.vehicle.obs()
    # target heading 30 deg counter-clockwise (ENU) of the current one: turn left = negative yaw speed
    sp = OffboardSetpoint(
        SetpointKind.LOCAL_POSITION,
        (obs.position[1], obs.position[0], -obs.position[2]),
        None,
        math.pi / 2 - (obs.yaw + math.radians(30.0)),
    )
    sim.setpoint = sp
    sim.run(0.6)
    assert sim.cmd.set_mode(sim.now, FlightMode.OFFBOARD) is Result.ACCEPTED
    control = sim.cmd.update(sim.now, sim.vehicle.obs())
    assert control.command.yawspeed_deg_s < 0.0
    sim.run(3.0)
    assert sim.vehicle.yaw == pytest.approx(obs.yaw + math.radians(30.0), abs=0.02)


# ---- clocks --------------------------------------------------------------------------------------
def test_sim_clock_speedup_and_slip() -> None:
    wall = FakeClock(100.0)
    clock = SimClock(4.0, wall=wall.now)
    assert clock.now() == 0.0
    wall.advance(0.5)
    assert clock.now() == pytest.approx(2.0)
    assert clock.wall_time_of(4.0) == pytest.approx(101.0)
    clock.slip_to(1.5)  # the physics is at 1.5 s: the clock falls back
    assert clock.now() == pytest.approx(1.5) and clock.slipped_s == pytest.approx(0.5)
    wall.advance(0.25)
    assert clock.now() == pytest.approx(2.5)
    with pytest.raises(ValueError):
        SimClock(0.0)
    fake = FakeClock()
    fake.advance(1.0)
    with pytest.raises(ValueError):
        fake.advance(-0.1)
    assert fake.now() == 1.0


def test_velocity_command_zero_when_disarmed() -> None:
    sim = Sim()
    control = sim.cmd.update(sim.now, sim.vehicle.obs())
    assert control == Control(VelocityCommand.zero(), False)


def test_arming_is_refused_with_px4s_text_until_the_estimator_settles() -> None:
    """A stock PX4 refuses arming for ~35 s after boot ("Preflight Fail: ..."), and reports the pre-arm
    check failing meanwhile; the commander does the same for ``arming_delay_s``."""
    from sim.sitl.px4 import PREFLIGHT_UNSTABLE_TEXT

    cmd = Commander(ParamStore(), CommanderConfig(arming_delay_s=35.0))
    assert not cmd.armable(10.0)
    assert cmd.arm(10.0) is Result.TEMPORARILY_REJECTED
    assert any(e.text == PREFLIGHT_UNSTABLE_TEXT for e in cmd.drain_events())
    assert cmd.armable(35.0)
