"""The JSBSim quadrotor and its in-model PX4-like controller (sim/dynamics.py, sim/aircraft/uavoa_quad)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import pytest

from flight.actions import VelocityCommand
from flight.errors import ConfigError
from sim.dynamics import (
    AIR_DENSITY_KG_M3,
    AVIONICS_POWER_W,
    GROUND_CG_HEIGHT_M,
    ROTOR_DISC_AREA_M2,
    ROTOR_EFFICIENCY,
    VEHICLE_MASS_KG,
    DynamicsConfig,
    QuadrotorDynamics,
    VehicleState,
)
from sim.errors import SimError

G0 = 9.80665
LBF_PER_N = 0.2248089


@pytest.fixture(scope="module")
def dyn() -> Iterator[QuadrotorDynamics]:
    with QuadrotorDynamics() as d:
        yield d


def level_velocity(s: VehicleState) -> tuple[float, float, float]:
    """Velocity in the heading-aligned level frame (forward, right, down), from ENU velocity and yaw."""
    ve, vn, vu = s.velocity
    c, sn = math.cos(s.yaw), math.sin(s.yaw)
    return ve * c + vn * sn, ve * sn - vn * c, -vu


def fly(
    d: QuadrotorDynamics, cmd: VelocityCommand, seconds: float, every: float | None = None
) -> list[VehicleState]:
    """Step ``cmd`` for ``seconds``, sampling the state every ``every`` s (default: every substep)."""
    dt = every if every is not None else d.config.dt_s
    out = []
    for _ in range(round(seconds / dt)):
        d.step(cmd, dt)
        out.append(d.state)
    return out


def momentum_theory_power_w(thrust_per_rotor_n: float) -> float:
    ideal = thrust_per_rotor_n**1.5 / math.sqrt(2.0 * AIR_DENSITY_KG_M3 * ROTOR_DISC_AREA_M2)
    return 4.0 * ideal / ROTOR_EFFICIENCY + AVIONICS_POWER_W


# ---------------------------------------------------------------------------------------------- load


def test_loading_prints_nothing(capfd: pytest.CaptureFixture[str]) -> None:
    capfd.readouterr()
    with QuadrotorDynamics() as d:
        d.step(VelocityCommand.zero(), 0.2)
        d.reset(1.0, 2.0, 1.5, 0.3)
        d.reset(1.0, 2.0, 0.0, 0.3, airborne=False)
    out, err = capfd.readouterr()
    assert out == ""
    assert err == ""


def test_opens_hovering_at_the_configured_altitude() -> None:
    with QuadrotorDynamics(DynamicsConfig(initial_altitude_m=2.0)) as d:
        s = d.state
        assert s.position == pytest.approx((0.0, 0.0, 2.0), abs=1e-6)
        assert s.armed and not s.on_ground
        assert s.time_s == 0.0
        assert s.energy_wh == 0.0


def test_close_is_idempotent_and_final() -> None:
    d = QuadrotorDynamics()
    d.close()
    d.close()
    assert d.closed
    with pytest.raises(SimError):
        d.step(VelocityCommand.zero(), 0.2)
    with pytest.raises(SimError):
        _ = d.state
    with pytest.raises(SimError):
        d.reset(0.0, 0.0, 1.0, 0.0)


def test_config_validation() -> None:
    for bad in (
        {"rate_hz": 50.0},
        {"rate_hz": math.nan},
        {"max_tilt_deg": 60.0},
        {"max_horizontal_speed_m_s": -1.0},
        {"initial_altitude_m": 0.0},
    ):
        with pytest.raises(ConfigError):
            DynamicsConfig(**bad)


def test_reset_validation(dyn: QuadrotorDynamics) -> None:
    with pytest.raises(ValueError):
        dyn.reset(math.nan, 0.0, 1.0, 0.0)
    with pytest.raises(ValueError):
        dyn.reset(0.0, 0.0, 0.05, 0.0)
    with pytest.raises(ValueError):
        dyn.step(VelocityCommand.zero(), math.inf)
    with pytest.raises(ValueError):
        dyn.step(VelocityCommand.zero(), -0.1)


# ------------------------------------------------------------------------------- properties


def test_every_written_property_reads_back(dyn: QuadrotorDynamics) -> None:
    cfg = dyn.config
    dyn.reset(12.5, -7.25, 1.7, 2.0)
    fdm = dyn.fdm
    lat = fdm["ic/lat-geod-rad"]
    assert lat != 0.0 and fdm["ic/long-gc-rad"] != 0.0
    assert fdm["ic/h-agl-ft"] * 0.3048 == pytest.approx(1.7, abs=1e-9)
    assert fdm["ic/psi-true-rad"] == pytest.approx((math.pi / 2 - 2.0) % (2 * math.pi), abs=1e-12)
    for name in ("ic/phi-rad", "ic/theta-rad", "ic/u-fps", "ic/v-fps", "ic/w-fps"):
        assert fdm[name] == 0.0
    assert dyn.read_property(QuadrotorDynamics.TILT_MAX) == pytest.approx(math.radians(cfg.max_tilt_deg))
    assert 9.77 < dyn.read_property(QuadrotorDynamics.GRAVITY) == dyn.gravity_m_s2 < 9.79
    assert dyn.read_property(QuadrotorDynamics.ARMED) == 1.0

    cmd = VelocityCommand(0.8, -0.3, -0.2, 30.0)
    dyn.step(cmd, 0.2)
    expected = dyn.clamp_command(cmd)
    assert expected == pytest.approx((0.8, -0.3, -0.2, math.radians(30.0)))
    names = (
        QuadrotorDynamics.CMD_FORWARD,
        QuadrotorDynamics.CMD_RIGHT,
        QuadrotorDynamics.CMD_DOWN,
        QuadrotorDynamics.CMD_YAWRATE,
    )
    assert tuple(dyn.read_property(n) for n in names) == expected

    dyn.set_armed(False)
    assert dyn.read_property(QuadrotorDynamics.ARMED) == 0.0
    dyn.set_armed(True)
    assert dyn.read_property(QuadrotorDynamics.ARMED) == 1.0
    # the ground reset writes them all again (JSBSim restores declared properties on reset)
    dyn.reset(0.0, 0.0, 0.0, 0.0, airborne=False)
    assert dyn.read_property(QuadrotorDynamics.ARMED) == 0.0
    assert dyn.read_property(QuadrotorDynamics.GRAVITY) == dyn.gravity_m_s2
    assert dyn.read_property(QuadrotorDynamics.TILT_MAX) == pytest.approx(math.radians(cfg.max_tilt_deg))

    with pytest.raises(KeyError):
        dyn.read_property("fcs/no-such-property")


def test_controller_outputs_reach_the_forces(dyn: QuadrotorDynamics) -> None:
    """The XML writes the rotor forces (lbf) and the yaw moment (lbf*ft) JSBSim applies."""
    dyn.reset(0.0, 0.0, 2.0, 0.0)
    dyn.step(VelocityCommand(0.0, 0.0, 0.0, 45.0), 0.1)
    s = dyn.state
    for i, t in enumerate(s.rotor_thrusts_n):
        assert dyn.read_property(f"external_reactions/rotor{i}/magnitude") == pytest.approx(t * LBF_PER_N)
    t0, t1, t2, t3 = s.rotor_thrusts_n
    moment = dyn.read_property("external_reactions/rotor_yaw/magnitude-lbsft")
    assert moment == pytest.approx(0.016 * (t0 + t1 - t2 - t3) * 0.7375621, rel=1e-5)
    assert moment > 0.0  # CCW rotors 0, 1 speed up to yaw clockwise
    assert dyn.read_property("forces/fbz-external-lbs") == pytest.approx(-sum(s.rotor_thrusts_n) * LBF_PER_N)
    assert dyn.read_property("moments/n-external-lbsft") == pytest.approx(moment, rel=1e-6)


def test_model_figures(dyn: QuadrotorDynamics) -> None:
    assert dyn.mass_kg == pytest.approx(VEHICLE_MASS_KG, rel=1e-6)
    kgm2 = 1.3558179
    assert dyn.read_property("inertia/ixx-slugs_ft2") * kgm2 == pytest.approx(0.015, rel=1e-4)
    assert dyn.read_property("inertia/izz-slugs_ft2") * kgm2 == pytest.approx(0.026, rel=1e-4)
    # the XML's power is exactly momentum theory of the four rotor thrusts plus the avionics
    dyn.reset(0.0, 0.0, 1.5, 0.0)
    fly(dyn, VelocityCommand(1.0, 0.5, -0.3, 20.0), 0.5, every=0.1)
    s = dyn.state
    k = 1.0 / (math.sqrt(2.0 * AIR_DENSITY_KG_M3 * ROTOR_DISC_AREA_M2) * ROTOR_EFFICIENCY)
    expected = k * sum(t**1.5 for t in s.rotor_thrusts_n) + AVIONICS_POWER_W
    assert s.power_w == pytest.approx(expected, rel=1e-5)


def test_the_cascade_runs_inside_jsbsim(dyn: QuadrotorDynamics) -> None:
    """Writing the setpoint property and calling only FGFDMExec.run() flies the vehicle."""
    dyn.reset(0.0, 0.0, 2.0, 0.0)
    fdm = dyn.fdm
    fdm[QuadrotorDynamics.CMD_FORWARD] = 1.0
    for _ in range(round(3.0 * dyn.config.rate_hz)):
        fdm.run()
    fwd, right, down = level_velocity(dyn.state)
    assert fwd == pytest.approx(1.0, abs=0.05)
    assert abs(right) < 0.02 and abs(down) < 0.02


# ---------------------------------------------------------------------------------- flying


def test_hover_holds_altitude_for_10_s(dyn: QuadrotorDynamics) -> None:
    dyn.reset(3.0, -4.0, 1.2, 0.7)
    states = fly(dyn, VelocityCommand.zero(), 10.0, every=0.2)
    assert len(states) == 50
    assert states[-1].time_s == pytest.approx(10.0)
    assert max(abs(s.position[2] - 1.2) for s in states) < 0.05
    assert max(math.hypot(s.position[0] - 3.0, s.position[1] + 4.0) for s in states) < 0.05
    assert max(abs(s.yaw - 0.7) for s in states) < math.radians(1.0)
    assert states[-1].speed_m_s < 0.01


def test_reset_is_at_rest_in_hover(dyn: QuadrotorDynamics) -> None:
    dyn.reset(-20.0, 15.0, 1.2, -2.5)
    s = dyn.state
    assert s.position == pytest.approx((-20.0, 15.0, 1.2), abs=1e-6)
    assert s.yaw == pytest.approx(-2.5, abs=1e-9)
    assert s.velocity == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    hover = dyn.mass_kg * dyn.gravity_m_s2 / 4.0
    assert s.rotor_thrusts_n == pytest.approx((hover,) * 4, rel=1e-9)
    dyn.step(VelocityCommand.zero(), 0.2)
    s = dyn.state
    assert abs(s.position[2] - 1.2) < 1e-3 and s.speed_m_s < 1e-3


def test_forward_step_response(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 1.5, 0.4)
    states = fly(dyn, VelocityCommand(1.0, 0.0, 0.0, 0.0), 3.0)
    fwd = [level_velocity(s)[0] for s in states]
    t90 = next(s.time_s for s, v in zip(states, fwd, strict=True) if v >= 0.9)
    assert t90 <= 1.5
    assert max(fwd) < 1.15  # mild overshoot only
    # nose DOWN (pitch < 0, nose-up positive) while accelerating forward
    accelerating = [s for s in states if s.time_s <= 0.6]
    assert all(s.pitch <= 1e-9 for s in accelerating)
    assert min(s.pitch for s in accelerating) < math.radians(-5.0)
    assert max(abs(s.pitch) for s in accelerating) < math.radians(26.0)
    # moving along the ENU heading, without side slip, at constant altitude and yaw
    s = states[-1]
    assert s.velocity[0] == pytest.approx(math.cos(0.4), abs=0.05)
    assert s.velocity[1] == pytest.approx(math.sin(0.4), abs=0.05)
    assert s.body_velocity[0] == pytest.approx(1.0, abs=0.05)
    assert abs(level_velocity(s)[1]) < 0.02
    assert abs(s.position[2] - 1.5) < 0.05
    assert abs(s.yaw - 0.4) < math.radians(1.0)


def test_right_step_response(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 1.5, 1.2)
    states = fly(dyn, VelocityCommand(0.0, 1.0, 0.0, 0.0), 3.0)
    right = [level_velocity(s)[1] for s in states]
    t90 = next(s.time_s for s, v in zip(states, right, strict=True) if v >= 0.9)
    assert t90 <= 1.5
    accelerating = [s for s in states if s.time_s <= 0.6]
    assert min(s.roll for s in accelerating) >= -1e-9
    assert max(s.roll for s in accelerating) > math.radians(5.0)  # right wing down
    s = states[-1]
    # right of heading 1.2 rad (ENU) is the direction 1.2 - pi/2
    assert s.velocity[0] == pytest.approx(math.cos(1.2 - math.pi / 2), abs=0.05)
    assert s.velocity[1] == pytest.approx(math.sin(1.2 - math.pi / 2), abs=0.05)
    assert abs(level_velocity(s)[0]) < 0.02


@pytest.mark.parametrize("yawspeed_deg_s", [45.0, -45.0])
def test_yaw_rate_step(dyn: QuadrotorDynamics, yawspeed_deg_s: float) -> None:
    dyn.reset(0.0, 0.0, 1.5, 0.0)
    states = fly(dyn, VelocityCommand(0.0, 0.0, 0.0, yawspeed_deg_s), 3.0)
    rate = math.radians(yawspeed_deg_s)
    settled = [s for s in states if s.time_s >= 1.0]
    for s in settled:  # body r: positive = clockwise
        assert s.body_rates[2] == pytest.approx(rate, rel=0.10)
    # ENU yaw over the last 2 s: a positive (clockwise) yaw speed makes the ENU yaw DEcrease
    first, last = settled[0], settled[-1]
    enu_rate = math.remainder(last.yaw - first.yaw, 2.0 * math.pi) / (last.time_s - first.time_s)
    assert enu_rate == pytest.approx(-rate, rel=0.10)
    assert max(math.hypot(*s.position[:2]) for s in states) < 0.05
    assert max(abs(s.position[2] - 1.5) for s in states) < 0.05


def test_turning_while_flying_forward(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 1.5, 0.0)
    states = fly(dyn, VelocityCommand(1.0, 0.0, 0.0, -45.0), 4.0, every=0.2)
    s = states[-1]
    assert s.body_rates[2] == pytest.approx(math.radians(-45.0), rel=0.1)
    assert level_velocity(s)[0] == pytest.approx(1.0, abs=0.1)
    assert abs(s.position[2] - 1.5) < 0.05
    assert s.position[1] > 0.5  # a left (counter-clockwise) turn from east curves north


def test_altitude_change_with_down_velocity(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 1.5, 0.0)
    climb = fly(dyn, VelocityCommand(0.0, 0.0, -1.0, 0.0), 3.0, every=0.1)
    assert level_velocity(climb[-1])[2] == pytest.approx(-1.0, abs=0.05)
    assert climb[-1].position[2] == pytest.approx(1.5 + 3.0 - 0.25, abs=0.3)
    top = climb[-1].position[2]
    descend = fly(dyn, VelocityCommand(0.0, 0.0, 0.5, 0.0), 2.0, every=0.1)
    assert level_velocity(descend[-1])[2] == pytest.approx(0.5, abs=0.05)
    assert descend[-1].position[2] == pytest.approx(top - 1.0 + 0.1, abs=0.2)
    assert max(abs(math.hypot(*s.position[:2])) for s in climb + descend) < 0.05


# ----------------------------------------------------------------------------- power, energy


def test_hover_power_matches_momentum_theory(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 1.2, 0.0)
    fly(dyn, VelocityCommand.zero(), 2.0, every=0.2)
    s = dyn.state
    expected = momentum_theory_power_w(VEHICLE_MASS_KG * G0 / 4.0)
    assert s.power_w == pytest.approx(expected, rel=0.05)
    assert 150.0 <= s.power_w <= 250.0


def test_energy_is_the_integral_of_power(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 1.5, 0.0)
    s0 = dyn.state
    assert s0.energy_wh == 0.0
    dt = dyn.config.dt_s
    powers = [s0.power_w]
    plan: list[tuple[VelocityCommand, float]] = [
        (VelocityCommand(1.5, 0.0, -0.5, 0.0), 1.0),
        (VelocityCommand(0.0, -1.0, 0.5, 60.0), 1.0),
        (VelocityCommand.zero(), 1.0),
    ]
    for cmd, seconds in plan:
        powers += [s.power_w for s in fly(dyn, cmd, seconds)]
    trapezoid_wh = sum(0.5 * (a + b) * dt for a, b in itertools.pairwise(powers)) / 3600.0
    assert dyn.state.energy_wh == pytest.approx(trapezoid_wh, rel=1e-4)
    assert max(powers) > min(powers) + 5.0  # the plan really varied the power


# -------------------------------------------------------------------------- ground handling


def test_disarmed_on_the_ground_stays_put(dyn: QuadrotorDynamics) -> None:
    dyn.reset(2.0, 3.0, 5.0, 1.0, airborne=False)
    s0 = dyn.state
    assert s0.on_ground and not s0.armed
    assert s0.time_s == 0.0 and s0.energy_wh == 0.0
    assert s0.position[:2] == pytest.approx((2.0, 3.0), abs=1e-3)
    assert 0.9 * GROUND_CG_HEIGHT_M < s0.position[2] <= GROUND_CG_HEIGHT_M
    assert s0.rotor_thrusts_n == pytest.approx((0.0,) * 4, abs=1e-6)
    states = fly(dyn, VelocityCommand(2.0, 1.0, -1.0, 45.0), 10.0, every=0.2)  # ignored: disarmed
    for s in states:
        assert s.on_ground
        assert math.dist(s.position, s0.position) < 1e-3
        assert abs(s.yaw - s0.yaw) < 1e-4
        assert s.power_w == pytest.approx(AVIONICS_POWER_W)
    assert states[-1].energy_wh == pytest.approx(AVIONICS_POWER_W * 10.0 / 3600.0, rel=1e-3)


def test_arm_take_off_and_land(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 0.0, 0.0, airborne=False)
    dyn.set_armed(True)
    assert dyn.state.armed
    climb = fly(dyn, VelocityCommand(0.0, 0.0, -1.0, 0.0), 2.5, every=0.1)
    assert not climb[-1].on_ground
    assert climb[-1].position[2] > 1.8
    hold = fly(dyn, VelocityCommand.zero(), 1.0, every=0.1)
    z = hold[-1].position[2]
    land = fly(dyn, VelocityCommand(0.0, 0.0, 0.7, 0.0), z / 0.7 + 2.0, every=0.1)
    s = land[-1]
    assert s.on_ground
    assert s.position[2] == pytest.approx(GROUND_CG_HEIGHT_M, abs=0.02)
    assert s.speed_m_s < 0.02
    assert abs(s.roll) < math.radians(2.0) and abs(s.pitch) < math.radians(2.0)
    assert math.hypot(*s.position[:2]) < 0.05
    dyn.set_armed(False)
    fly(dyn, VelocityCommand.zero(), 0.5, every=0.1)
    s = dyn.state
    assert s.rotor_thrusts_n == pytest.approx((0.0,) * 4, abs=1e-3)
    assert s.on_ground and s.power_w == pytest.approx(AVIONICS_POWER_W, abs=0.01)


def test_disarming_in_the_air_drops_the_vehicle(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 2.0, 0.0)
    dyn.set_armed(False)
    states = fly(dyn, VelocityCommand.zero(), 2.0, every=0.05)
    assert states[3].position[2] < 2.0 - 0.01
    assert states[-1].on_ground
    for s in states:
        assert all(math.isfinite(v) for v in (*s.position, *s.velocity, s.roll, s.pitch, s.yaw))
    assert states[-1].position[2] == pytest.approx(GROUND_CG_HEIGHT_M, abs=0.03)


# ------------------------------------------------------------------------- robustness


def test_nan_and_huge_commands_stay_finite(dyn: QuadrotorDynamics) -> None:
    cfg = dyn.config
    nan, inf = math.nan, math.inf
    assert dyn.clamp_command(VelocityCommand(nan, nan, nan, nan)) == (0.0, 0.0, 0.0, 0.0)
    fwd, right, down, yaw = dyn.clamp_command(VelocityCommand(inf, -inf, -inf, 1e9))
    assert math.hypot(fwd, right) == pytest.approx(cfg.max_horizontal_speed_m_s)
    assert down == -cfg.max_up_speed_m_s
    assert yaw == pytest.approx(math.radians(cfg.max_yawrate_deg_s))
    dyn.reset(0.0, 0.0, 3.0, 0.0)
    commands = [
        VelocityCommand(nan, 0.0, 0.0, 0.0),
        VelocityCommand(1e12, -1e12, 1e12, -1e12),
        VelocityCommand(inf, nan, -inf, inf),
        VelocityCommand(-1e300, 1e300, nan, -inf),
    ]
    for cmd in commands:
        for s in fly(dyn, cmd, 1.0, every=0.2):
            values = (*s.position, *s.velocity, *s.body_velocity, *s.body_rates, s.roll, s.pitch, s.yaw)
            assert all(math.isfinite(v) for v in values)
            assert all(math.isfinite(t) and 0.0 <= t <= 8.0 for t in s.rotor_thrusts_n)
            assert math.isfinite(s.power_w) and math.isfinite(s.energy_wh)
            assert math.hypot(s.velocity[0], s.velocity[1]) < cfg.max_horizontal_speed_m_s * 1.3
            assert abs(s.roll) < math.radians(35.0) and abs(s.pitch) < math.radians(35.0)


def test_deterministic(dyn: QuadrotorDynamics) -> None:
    plan = [VelocityCommand(1.0, 0.0, 0.0, 0.0)] * 5 + [VelocityCommand(1.0, 0.2, -0.3, 45.0)] * 5
    plan += [VelocityCommand(0.0, 0.0, 0.4, -45.0)] * 5

    def run(d: QuadrotorDynamics, airborne: bool) -> list[VehicleState]:
        d.reset(1.0, -2.0, 1.2, 0.5, airborne=airborne)
        if not airborne:
            d.set_armed(True)
        out = []
        for cmd in plan:
            d.step(cmd, 0.2)
            out.append(d.state)
        return out

    first = run(dyn, True)
    assert run(dyn, True) == first  # same instance, after a reset
    with QuadrotorDynamics() as other:
        assert run(other, True) == first  # a fresh instance
        ground = run(other, False)
    assert run(dyn, False) == ground


def test_local_metres_are_accurate(dyn: QuadrotorDynamics) -> None:
    for x, y in ((100.0, -100.0), (-100.0, 100.0), (0.123, 99.877)):
        dyn.reset(x, y, 1.2, 0.0)
        assert dyn.state.position[:2] == pytest.approx((x, y), abs=1e-4)
    # flying: the position change equals the integral of the velocity (to well under a millimetre)
    dyn.reset(-50.0, -40.0, 1.2, math.radians(35.0))
    states = [dyn.state]
    states += fly(dyn, VelocityCommand(4.0, 0.0, 0.0, 0.0), 20.0)
    dt = dyn.config.dt_s
    for axis in (0, 1):
        integral = sum(
            0.5 * (a.velocity[axis] + b.velocity[axis]) * dt for a, b in itertools.pairwise(states)
        )
        moved = states[-1].position[axis] - states[0].position[axis]
        assert abs(moved) > 30.0
        assert moved == pytest.approx(integral, abs=1e-3)


def test_step_timing_carries_fractions(dyn: QuadrotorDynamics) -> None:
    dyn.reset(0.0, 0.0, 1.2, 0.0)
    for _ in range(30):
        dyn.step(VelocityCommand.zero(), 0.01)  # 1.2 substeps each at 120 Hz
    assert dyn.state.time_s == pytest.approx(0.3, abs=1e-9)
    dyn.step(VelocityCommand.zero(), 0.0)
    assert dyn.state.time_s == pytest.approx(0.3, abs=1e-9)


def test_other_rates_fly_too() -> None:
    with QuadrotorDynamics(DynamicsConfig(rate_hz=100.0)) as d:
        d.reset(0.0, 0.0, 1.2, 0.0)
        states = fly(d, VelocityCommand(1.0, 0.0, 0.0, 0.0), 2.0, every=0.2)
        assert level_velocity(states[-1])[0] == pytest.approx(1.0, abs=0.05)
        assert abs(states[-1].position[2] - 1.2) < 0.05


