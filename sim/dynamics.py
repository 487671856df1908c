"""JSBSim quadrotor dynamics with a PX4-like velocity controller running *inside* JSBSim.

The vehicle is our own JSBSim model, ``sim/aircraft/uavoa_quad`` (1.5 kg, 450 mm X frame, 10 inch
propellers, four landing legs).  Its ``<system>`` files hold the whole PX4-like cascade (velocity PI
-> thrust vector / tilt limit -> attitude P -> body-rate PID -> quad-X mixer -> 30 ms motor lag ->
four rotor forces and the rotor-drag yaw moment) and the electrical power and energy, so they run at
every JSBSim integration step.  Python writes the setpoint once per :meth:`QuadrotorDynamics.step`
and then only calls ``FGFDMExec.run()`` per substep.

Setpoints follow MAVSDK's ``VelocityBodyYawspeed`` / PX4's ``MAV_FRAME_BODY_NED``: forward, right and
down velocities in the heading-aligned level frame (body FRD with roll and pitch removed) and a yaw
rate, positive clockwise seen from above.

Frames of :class:`VehicleState` (see :mod:`flight.camera`): world ENU (x east, y north, z up, z being
the height of the centre of gravity above the floor), roll positive right-wing-down, pitch positive
nose-up, yaw counter-clockwise from +x (east).  JSBSim flies on the WGS84 ellipsoid around latitude 0,
longitude 0; local metres are the arc lengths ``y = lat * M0`` and ``x = lon * a * cos(lat)``
(``M0`` the meridian radius of curvature at the equator, ``a`` the equatorial radius), exact to far
better than a millimetre over hundreds of metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import jsbsim

from flight.actions import VelocityCommand
from flight.errors import ConfigError
from flight.frames import wrap_pi
from sim.errors import SimError

__all__ = [
    "AIRCRAFT_DIR",
    "AIR_DENSITY_KG_M3",
    "AVIONICS_POWER_W",
    "GROUND_CG_HEIGHT_M",
    "HOVER_THRUST_PER_ROTOR_N",
    "MODEL_NAME",
    "ROTOR_DISC_AREA_M2",
    "ROTOR_EFFICIENCY",
    "VEHICLE_MASS_KG",
    "DynamicsConfig",
    "QuadrotorDynamics",
    "VehicleState",
]

AIRCRAFT_DIR = Path(__file__).resolve().parent / "aircraft"
"""Folder handed to ``FGFDMExec.set_aircraft_path`` (holds ``uavoa_quad/uavoa_quad.xml``)."""
MODEL_NAME = "uavoa_quad"
"""The JSBSim model name."""

# Figures of the model (they mirror sim/aircraft/uavoa_quad/*.xml; tests check them against JSBSim).
VEHICLE_MASS_KG = 1.5
"""Take-off mass."""
ROTOR_DISC_AREA_M2 = math.pi * 0.127**2
"""Disc area of one 10 inch propeller."""
ROTOR_EFFICIENCY = 0.5
"""Overall efficiency (figure of merit x motor x ESC) of the momentum-theory power model."""
AVIONICS_POWER_W = 5.0
"""Constant electrical draw of the avionics, armed or not."""
AIR_DENSITY_KG_M3 = 1.225
"""Air density used by the power model."""
HOVER_THRUST_PER_ROTOR_N = VEHICLE_MASS_KG * 9.80665 / 4.0
"""Nominal hover thrust of one rotor (standard gravity)."""
GROUND_CG_HEIGHT_M = 0.12
"""Height of the CG above the floor with the legs just touching (springs compress ~5 mm more)."""

_FT = 0.3048
_SLUG_KG = 14.593903
_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3
_M0 = _WGS84_A * (1.0 - _WGS84_E2)  # meridian radius of curvature at the equator
_IC_ZERO = (
    "ic/phi-rad",
    "ic/theta-rad",
    "ic/u-fps",
    "ic/v-fps",
    "ic/w-fps",
    "ic/p-rad_sec",
    "ic/q-rad_sec",
    "ic/r-rad_sec",
)


@dataclass(frozen=True)
class DynamicsConfig:
    """Settings of the JSBSim vehicle.  Speeds are limits applied to every command."""

    rate_hz: float = 120.0
    """JSBSim integration (and controller) rate, Hz; 100..1000.  A 0.2 s step is 24 substeps at 120 Hz."""
    initial_altitude_m: float = 1.2
    """Height of the CG above the floor of the hover the vehicle starts in when it is opened (m)."""
    max_horizontal_speed_m_s: float = 5.0
    """Largest horizontal speed setpoint (norm of forward and right), m/s."""
    max_up_speed_m_s: float = 3.0
    """Largest climb-rate setpoint (a negative down velocity), m/s (PX4 MPC_Z_VEL_MAX_UP)."""
    max_down_speed_m_s: float = 1.5
    """Largest descent-rate setpoint, m/s (PX4 MPC_Z_VEL_MAX_DN)."""
    max_yawrate_deg_s: float = 120.0
    """Largest yaw-rate setpoint magnitude, deg/s."""
    max_tilt_deg: float = 25.0
    """Tilt limit of the roll and pitch setpoints (deg), written to ``fcs/tilt-max-rad``.  The
    controller's 5 m/s^2 horizontal-acceleration limit caps the tilt near 27 deg in any case."""
    ground_settle_s: float = 0.5
    """Time a ground :meth:`QuadrotorDynamics.reset` lets the legs' springs settle (s)."""

    def __post_init__(self) -> None:
        checks: list[tuple[str, float, float, float]] = [
            ("rate_hz", self.rate_hz, 100.0, 1000.0),
            ("initial_altitude_m", self.initial_altitude_m, 0.3, 100.0),
            ("max_horizontal_speed_m_s", self.max_horizontal_speed_m_s, 0.0, 12.0),
            ("max_up_speed_m_s", self.max_up_speed_m_s, 0.0, 5.0),
            ("max_down_speed_m_s", self.max_down_speed_m_s, 0.0, 3.0),
            ("max_yawrate_deg_s", self.max_yawrate_deg_s, 0.0, 200.0),
            ("max_tilt_deg", self.max_tilt_deg, 5.0, 40.0),
            ("ground_settle_s", self.ground_settle_s, 0.1, 5.0),
        ]
        for name, value, lo, hi in checks:
            if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
                raise ConfigError(f"DynamicsConfig.{name} must be in [{lo}, {hi}], got {value!r}")

    @property
    def dt_s(self) -> float:
        """JSBSim time step (s)."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class VehicleState:
    """A snapshot of the vehicle (frames in the module docstring)."""

    time_s: float
    """Simulated time since the last reset (s)."""
    position: tuple[float, float, float]
    """CG position, world ENU (m); z is the height above the floor."""
    velocity: tuple[float, float, float]
    """Velocity, world ENU (m/s)."""
    body_velocity: tuple[float, float, float]
    """Velocity in the body frame FRD: forward, right, down (m/s)."""
    roll: float
    """Roll (rad), positive right wing down."""
    pitch: float
    """Pitch (rad), positive nose up."""
    yaw: float
    """Yaw (rad) in (-pi, pi], ENU: counter-clockwise from east (``yaw = pi/2 - heading``)."""
    body_rates: tuple[float, float, float]
    """Body rates p, q, r about the FRD axes (rad/s); r > 0 turns clockwise seen from above."""
    on_ground: bool
    """True while any landing leg touches the floor."""
    armed: bool
    """True while the motors may spin."""
    power_w: float
    """Electrical power drawn (W): rotors by momentum theory plus avionics."""
    energy_wh: float
    """Electrical energy drawn since the last reset (Wh)."""
    rotor_thrusts_n: tuple[float, float, float, float]
    """Thrust of rotors 0..3 (N), PX4 quad-X order: front-right, rear-left, front-left, rear-right."""

    @property
    def speed_m_s(self) -> float:
        """Norm of the velocity (m/s)."""
        return math.sqrt(sum(v * v for v in self.velocity))


def _clamp(value: float, lo: float, hi: float) -> float:
    if math.isnan(value):
        return 0.0
    return lo if value < lo else hi if value > hi else value


class QuadrotorDynamics:
    """The JSBSim quadrotor: reset it to a pose, step it with velocity setpoints, read its state.

    Use as a context manager or call :meth:`close`.  Construction loads the model fully (and leaves
    the vehicle hovering at ``(0, 0, initial_altitude_m)``, yaw 0) or releases JSBSim and raises.
    """

    #: Properties this class writes (all declared by the model; each write is read back at open).
    CMD_FORWARD = "fcs/cmd-forward-mps"
    CMD_RIGHT = "fcs/cmd-right-mps"
    CMD_DOWN = "fcs/cmd-down-mps"
    CMD_YAWRATE = "fcs/cmd-yawrate-rps"
    ARMED = "fcs/armed"
    TILT_MAX = "fcs/tilt-max-rad"
    GRAVITY = "fcs/gravity-mps2"
    ENERGY_RESET = "fcs/energy-wh/initial-integrator-value"
    #: Outputs of the model this class reads.
    POWER = "fcs/total-power-w"
    ENERGY = "fcs/energy-wh"
    ROTOR_THRUSTS = tuple(f"fcs/rotor{i}-thrust-n" for i in range(4))

    def __init__(self, config: DynamicsConfig | None = None) -> None:
        self.config = config if config is not None else DynamicsConfig()
        self._fdm: Any = None
        self._run: Any = None
        self._pending_steps = 0.0
        self._t0 = 0.0
        self._gravity_m_s2 = 9.80665
        self._mass_kg = VEHICLE_MASS_KG
        self._armed = True
        try:
            self._open()
        except BaseException:
            self.close()
            raise

    # ---- lifecycle ------------------------------------------------------------------------
    def _open(self) -> None:
        cfg = self.config
        jsbsim.FGJSBBase().debug_lvl = 0
        fdm = jsbsim.FGFDMExec(None)
        self._fdm = fdm
        fdm.set_debug_level(0)
        fdm.set_aircraft_path(str(AIRCRAFT_DIR))
        fdm.set_dt(cfg.dt_s)  # before loading: filters and PIDs keep the dt they are built with
        if not fdm.load_model(MODEL_NAME):
            raise SimError(f"JSBSim could not load {MODEL_NAME!r} from {AIRCRAFT_DIR}")
        pm = fdm.get_property_manager()

        def node(name: str) -> Any:
            n = pm.get_node(name)
            if n is None:
                raise SimError(f"JSBSim model {MODEL_NAME!r} has no property {name!r}")
            return n

        # inputs
        self._n_fwd = node(self.CMD_FORWARD)
        self._n_right = node(self.CMD_RIGHT)
        self._n_down = node(self.CMD_DOWN)
        self._n_yawrate = node(self.CMD_YAWRATE)
        self._n_armed = node(self.ARMED)
        self._n_tilt = node(self.TILT_MAX)
        self._n_gravity = node(self.GRAVITY)
        self._n_energy_reset = node(self.ENERGY_RESET)
        self._n_energy = node(self.ENERGY)
        self._n_lag_init = [node(f"{p}/initial-integrator-value") for p in self.ROTOR_THRUSTS]
        self._n_thrust = [node(p) for p in self.ROTOR_THRUSTS]
        self._mass_kg = node("inertia/mass-slugs").get_double_value() * _SLUG_KG
        # outputs (bound getters: the cheapest read the binding offers)
        self._g_lat = node("position/lat-geod-rad").get_double_value
        self._g_lon = node("position/long-gc-rad").get_double_value
        self._g_h = node("position/h-agl-ft").get_double_value
        self._g_vn = node("velocities/v-north-fps").get_double_value
        self._g_ve = node("velocities/v-east-fps").get_double_value
        self._g_vd = node("velocities/v-down-fps").get_double_value
        self._g_u = node("velocities/u-fps").get_double_value
        self._g_v = node("velocities/v-fps").get_double_value
        self._g_w = node("velocities/w-fps").get_double_value
        self._g_phi = node("attitude/phi-rad").get_double_value
        self._g_theta = node("attitude/theta-rad").get_double_value
        self._g_psi = node("attitude/psi-rad").get_double_value
        self._g_p = node("velocities/p-rad_sec").get_double_value
        self._g_q = node("velocities/q-rad_sec").get_double_value
        self._g_r = node("velocities/r-rad_sec").get_double_value
        self._g_power = node(self.POWER).get_double_value
        self._g_energy = node(self.ENERGY).get_double_value
        self._g_wow = [node(f"contact/unit[{i}]/WOW").get_double_value for i in range(4)]
        self._g_thrust = [n.get_double_value for n in self._n_thrust]
        self._run = fdm.run

        self._write_settings()
        self._write_command(0.0, 0.0, 0.0, 0.0)
        # Effective gravity (gravitation and the Earth's centrifugal term) for the thrust feed-forward:
        # one Euler step of free fall from rest.
        self._set_ic(0.0, 0.0, 10.0, 0.0)
        self._write(self._n_armed, 0.0)
        fdm.run_ic()
        self._run()
        g_eff = self._g_vd() * _FT / cfg.dt_s
        if not 9.7 < g_eff < 9.9:
            raise SimError(f"unexpected JSBSim gravity {g_eff!r} m/s^2")
        self._gravity_m_s2 = g_eff
        self._write_settings()
        self.reset(0.0, 0.0, cfg.initial_altitude_m, 0.0, airborne=True)

    def close(self) -> None:
        """Release JSBSim (idempotent)."""
        for key in [k for k in vars(self) if k.startswith(("_n_", "_g_"))]:
            delattr(self, key)
        self._run = None
        self._fdm = None

    def __enter__(self) -> QuadrotorDynamics:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        self._fdm = None

    @property
    def fdm(self) -> Any:
        """The underlying ``jsbsim.FGFDMExec`` (diagnostics and tests; don't keep it past close)."""
        return self._require_open()

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._fdm is None

    def _require_open(self) -> Any:
        if self._fdm is None:
            raise SimError("QuadrotorDynamics is closed")
        return self._fdm

    # ---- property helpers -----------------------------------------------------------------
    @staticmethod
    def _write(node: Any, value: float) -> None:
        """Write a property and read it back (JSBSim ignores writes it cannot honour)."""
        v = float(value)
        node.set_double_value(v)
        if node.get_double_value() != v:
            raise SimError(f"JSBSim did not accept {v!r} for {node.get_name()!r}")

    def _write_settings(self) -> None:
        self._write(self._n_tilt, math.radians(self.config.max_tilt_deg))
        self._write(self._n_gravity, self._gravity_m_s2)

    def _write_command(self, forward: float, right: float, down: float, yawrate_rps: float) -> None:
        self._n_fwd.set_double_value(forward)
        self._n_right.set_double_value(right)
        self._n_down.set_double_value(down)
        self._n_yawrate.set_double_value(yawrate_rps)

    def _set_ic(self, x: float, y: float, z: float, yaw: float) -> None:
        fdm = self._require_open()
        lat = y / _M0
        lon = x / (_WGS84_A * math.cos(lat))
        # Start from the same canonical point every time: the IC object converts each coordinate
        # using the others' current values, so the previous position would leak in as rounding.
        fdm["ic/lat-geod-rad"] = 0.0
        fdm["ic/long-gc-rad"] = 0.0
        fdm["ic/h-agl-ft"] = 10.0
        fdm["ic/lat-geod-rad"] = lat
        fdm["ic/long-gc-rad"] = lon
        fdm["ic/h-agl-ft"] = z / _FT
        fdm["ic/psi-true-rad"] = (math.pi / 2.0 - yaw) % (2.0 * math.pi)
        for name in _IC_ZERO:
            fdm[name] = 0.0
        expected = {
            "ic/lat-geod-rad": lat,
            "ic/long-gc-rad": lon,
            "ic/h-agl-ft": z / _FT,
            "ic/psi-true-rad": (math.pi / 2.0 - yaw) % (2.0 * math.pi),
        } | dict.fromkeys(_IC_ZERO, 0.0)
        for name, value in expected.items():
            got = fdm[name]
            tol = 1e-6 if name.endswith("-ft") or name.endswith("-fps") else 1e-12  # 0.3 um, 6 um
            if not abs(got - value) <= tol:
                raise SimError(f"JSBSim initial condition {name} reads back {got!r}, wrote {value!r}")

    # ---- public API -----------------------------------------------------------------------
    def reset(self, x: float, y: float, z: float, yaw: float, airborne: bool = True) -> None:
        """Put the vehicle at rest at a pose: hovering, armed, at height ``z`` (m, CG above the floor),
        or, with ``airborne=False``, sitting on its legs on the floor, disarmed (``z`` is ignored).

        The controller's integrators and filters restart; time and energy restart at 0.  An airborne
        reset starts the motors at hover thrust (no transient); a ground reset lets the legs'
        springs settle for ``ground_settle_s`` (time 0 is after the settling).
        """
        fdm = self._require_open()
        for name, v in (("x", x), ("y", y), ("z", z), ("yaw", yaw)):
            if not math.isfinite(v):
                raise ValueError(f"reset {name} must be finite, got {v!r}")
        if airborne and not 0.2 <= z <= 1000.0:
            raise ValueError(f"airborne reset needs 0.2 <= z <= 1000 m, got {z!r}")
        if abs(x) > 1.0e5 or abs(y) > 1.0e5:
            raise ValueError(f"reset position must be within 100 km of the origin, got ({x!r}, {y!r})")
        self._set_ic(x, y, z if airborne else GROUND_CG_HEIGHT_M, yaw)
        # Restarts every filter and integrator of the model, and puts the properties the model
        # declares back to their declared values: write ours again afterwards.
        fdm.reset_to_initial_conditions(0)
        self._write_settings()
        self._write_command(0.0, 0.0, 0.0, 0.0)
        self._armed = bool(airborne)
        self._write(self._n_armed, 1.0 if airborne else 0.0)
        if airborne:
            # Start the motor lags at hover thrust: with the derivatives recomputed by run_ic the
            # vehicle starts in equilibrium instead of with a free-fall transient.
            hover = self._mass_kg * self._gravity_m_s2 / 4.0
            for init, out in zip(self._n_lag_init, self._n_thrust, strict=True):
                init.set_double_value(hover)
                self._write(out, hover)
        fdm.run_ic()
        if not airborne:
            run = self._run
            for _ in range(max(1, round(self.config.ground_settle_s * self.config.rate_hz))):
                run()
        # restart the energy integrator (write-only hook) and its output property
        self._n_energy_reset.set_double_value(0.0)
        self._write(self._n_energy, 0.0)
        # JSBSim's Earth angle follows its clock: never rewind it, keep an offset instead
        self._t0 = fdm.get_sim_time()
        self._pending_steps = 0.0

    def set_armed(self, armed: bool) -> None:
        """Arm (motors follow the controller) or disarm (all thrusts 0, integrators reset)."""
        self._require_open()
        self._armed = bool(armed)
        self._write(self._n_armed, 1.0 if armed else 0.0)

    @property
    def armed(self) -> bool:
        """Whether the motors are armed."""
        return self._armed

    def clamp_command(self, cmd: VelocityCommand) -> tuple[float, float, float, float]:
        """The setpoint actually flown: (forward, right, down m/s, yaw rate rad/s).

        NaN components become 0; everything is clamped to the configured limits (the horizontal
        speed by its norm, keeping the direction).
        """
        cfg = self.config
        vmax = cfg.max_horizontal_speed_m_s
        fwd = _clamp(float(cmd.forward_m_s), -vmax, vmax)
        right = _clamp(float(cmd.right_m_s), -vmax, vmax)
        norm = math.hypot(fwd, right)
        if norm > vmax > 0.0:
            fwd, right = fwd * vmax / norm, right * vmax / norm
        down = _clamp(float(cmd.down_m_s), -cfg.max_up_speed_m_s, cfg.max_down_speed_m_s)
        ymax = cfg.max_yawrate_deg_s
        yawrate = math.radians(_clamp(float(cmd.yawspeed_deg_s), -ymax, ymax))
        return fwd, right, down, yawrate

    def step(self, cmd: VelocityCommand, duration_s: float) -> None:
        """Fly ``cmd`` for ``duration_s`` seconds of simulated time.

        The setpoint is written once; JSBSim then runs ``duration_s * rate_hz`` integration steps
        (fractions carry over to the next call, so the simulated clock never drifts).
        """
        self._require_open()
        if not (math.isfinite(duration_s) and 0.0 <= duration_s <= 3600.0):
            raise ValueError(f"duration_s must be in [0, 3600], got {duration_s!r}")
        self._write_command(*self.clamp_command(cmd))
        self._pending_steps += duration_s * self.config.rate_hz
        n = int(self._pending_steps + 1e-9)
        self._pending_steps -= n
        run = self._run
        for _ in range(n):
            run()
        if not math.isfinite(self._g_h() + self._g_vd() + self._g_psi()):
            raise SimError("JSBSim state became non-finite")

    @property
    def state(self) -> VehicleState:
        """The vehicle's state now."""
        fdm = self._require_open()
        lat = self._g_lat()
        x = self._g_lon() * _WGS84_A * math.cos(lat)
        y = lat * _M0
        z = self._g_h() * _FT
        phi, theta, psi = self._g_phi(), self._g_theta(), self._g_psi()
        t = self._g_thrust
        w = self._g_wow
        return VehicleState(
            time_s=fdm.get_sim_time() - self._t0,
            position=(x, y, z),
            velocity=(self._g_ve() * _FT, self._g_vn() * _FT, -self._g_vd() * _FT),
            body_velocity=(self._g_u() * _FT, self._g_v() * _FT, self._g_w() * _FT),
            roll=phi,
            pitch=theta,
            yaw=wrap_pi(math.pi / 2.0 - psi),
            body_rates=(self._g_p(), self._g_q(), self._g_r()),
            on_ground=bool(w[0]() or w[1]() or w[2]() or w[3]()),
            armed=self._armed,
            power_w=self._g_power(),
            energy_wh=self._g_energy(),
            rotor_thrusts_n=(t[0](), t[1](), t[2](), t[3]()),
        )

    def read_property(self, name: str) -> float:
        """Any JSBSim property's value (diagnostics and tests); raises for an unknown name."""
        fdm = self._require_open()
        node = fdm.get_property_manager().get_node(name)
        if node is None:
            raise KeyError(f"no JSBSim property {name!r}")
        return float(node.get_double_value())

    @property
    def gravity_m_s2(self) -> float:
        """Effective gravity of JSBSim's Earth at the origin (m/s^2), measured at open."""
        return self._gravity_m_s2

    @property
    def mass_kg(self) -> float:
        """Vehicle mass as JSBSim has it (kg)."""
        return self._mass_kg
