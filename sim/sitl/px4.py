"""What makes the SITL vehicle behave like PX4: modes and the commander's rules (its parameter table, read
by those rules: :mod:`sim.sitl.params`).

Pure logic, no sockets and no clock of its own: every method takes the simulated time ``now``
(seconds) explicitly, so the whole state machine is unit-testable with a fake clock
(:class:`sim.sitl.clock.FakeClock`) and a fake vehicle (:class:`Observation`).

The modes (:class:`sim.sitl.modes.FlightMode`, with PX4's numbers and what each does here) are
:mod:`sim.sitl.modes`; the MAVLink enums :mod:`sim.sitl.mavlink_enums`; the offboard setpoint and its stream
rule :mod:`sim.sitl.offboard`; the landing detector :mod:`sim.sitl.land_detector`. Their names stay importable
from here.

A fresh vehicle is on the ground, disarmed, in AUTO.LOITER (a PX4 without RC ends up in Hold too).
After any disarm, a vehicle left in TAKEOFF/LAND/RTL returns to Hold, so it can be armed again.

Rules (PX4's, with the figures used here)
=========================================
* **Offboard entry**: refused unless setpoints have streamed at > 2 Hz for the last 0.5 s
  (:class:`SetpointStream`: no gap over 0.5 s, the unbroken stream at least 0.5 s old).
* **Offboard loss**: in OFFBOARD, no setpoint for ``COM_OF_LOSS_T`` -> ``COM_OBL_RC_ACT``
  (Hold by default); a failsafe Hold lands after a further ``failsafe_land_delay_s`` (5 s).
* **Data-link loss**: with ``NAV_DLL_ACT != 0``, no HEARTBEAT from any client for ``COM_DL_LOSS_T``
  while flying -> that action.
* **Auto-disarm**: landed for ``COM_DISARM_LAND`` after a flight, or for ``COM_DISARM_PRFLT``
  (10 s) after arming without taking off.
* **Arming**: refused after a crash (until reboot, ``MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN`` /
  ``action.reboot()``, or a restart), when falling disarmed, or in OFFBOARD without a stream.
  Disarming in the air is refused unless forced (``param2 = 21196``); a forced disarm cuts the motors.
* **Collision** (:meth:`Commander.collision`): the vehicle announces :data:`COLLISION_TEXT`
  once, cuts its motors (it falls to the floor) and stays crashed.  A simulation can put the vehicle
  back in the air instead (:meth:`Commander.respawn`, ``uav-oa sitl --on-collision respawn``): counted
  as a collision, announced as :func:`respawn_text`, still armed and in its mode.

Every event goes to :attr:`Commander.events` as an :class:`Event` that the vehicle sends as
STATUSTEXT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flight.actions import VelocityCommand
from flight.frames import enu_to_level_frd, wrap_pi
from sim.sitl.land_detector import LandDetector
from sim.sitl.mavlink_enums import LandedState, Result, Severity
from sim.sitl.modes import AutoSubMode, FlightMode, MainMode, decode_custom_mode, encode_custom_mode
from sim.sitl.offboard import OffboardSetpoint, SetpointKind, SetpointStream

# the parameter table has a module of its own; these names stay importable from here
from sim.sitl.params import PARAMS, ParamSpec, ParamStore, ParamType, default_params

__all__ = [
    "COLLISION_TEXT",
    "DISARM_FORCE_MAGIC",
    "PARAMS",
    "AutoSubMode",
    "Commander",
    "CommanderConfig",
    "Control",
    "Event",
    "FlightMode",
    "LandDetector",
    "LandedState",
    "MainMode",
    "Observation",
    "OffboardSetpoint",
    "ParamSpec",
    "ParamStore",
    "ParamType",
    "Result",
    "SetpointKind",
    "SetpointStream",
    "Severity",
    "decode_custom_mode",
    "default_params",
    "encode_custom_mode",
    "respawn_text",
]

COLLISION_TEXT = "Collision detected: vehicle crashed"
"""The one STATUSTEXT a collision produces (the plugin counts collisions by this exact text)."""


def respawn_text(collision: int) -> str:
    """The STATUSTEXT of a respawn after the ``collision``-th collision: deliberately not :data:`COLLISION_TEXT`,
    so a client that ends its flight on a crash (``uav-oa fly``) flies on; no real PX4 sends it."""
    return f"Respawned after collision {collision} (simulation)"


DISARM_FORCE_MAGIC = 21196
"""``COMPONENT_ARM_DISARM`` param2 that forces a disarm in the air (as in PX4)."""


@dataclass(frozen=True)
class Event:
    """Something the vehicle announces (as STATUSTEXT)."""

    time_s: float
    severity: Severity
    text: str


@dataclass(frozen=True)
class Observation:
    """What the commander sees of the vehicle (world ENU frame, see :mod:`sim.dynamics`)."""

    position: tuple[float, float, float]
    """CG position (m), z above the floor."""
    velocity: tuple[float, float, float]
    """Velocity ENU (m/s)."""
    yaw: float
    """Yaw ENU (rad), counter-clockwise from east."""
    on_ground: bool
    """Legs touching the floor."""


@dataclass(frozen=True)
class Control:
    """What the commander wants flown this step."""

    command: VelocityCommand
    motors_armed: bool


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def _limit_norm(x: float, y: float, limit: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    if n > limit:
        k = limit / n if n > 0.0 else 0.0
        return x * k, y * k
    return x, y


PREFLIGHT_UNSTABLE_TEXT = "Preflight Fail: vertical velocity unstable"
"""PX4 v1.15's refusal while its estimator settles after boot."""


@dataclass(frozen=True)
class CommanderConfig:
    """Gains and figures of the modes the commander flies itself (not PX4 parameters)."""

    hold_gain_xy_per_s: float = 1.0
    """Horizontal speed per metre of position error in Hold/Takeoff/Land/RTL (1/s)."""
    hold_gain_z_per_s: float = 1.0
    """Vertical speed per metre of height error (1/s)."""
    hold_max_xy_m_s: float = 1.0
    """Largest horizontal correction speed in Hold (m/s)."""
    hold_max_z_m_s: float = 0.5
    """Largest vertical correction speed in Hold (m/s)."""
    yaw_gain_per_s: float = 2.0
    """Yaw rate per radian of heading error (1/s)."""
    max_yaw_correction_deg_s: float = 60.0
    """Largest yaw rate of the heading hold (deg/s)."""
    braking_time_s: float = 0.3
    """Hold captures ``position + velocity x braking_time_s`` (a short stopping distance)."""
    takeoff_accept_m: float = 0.08
    """Takeoff is complete within this height of the target (m)."""
    rtl_speed_m_s: float = 1.0
    """Horizontal speed of the return leg of RTL (m/s)."""
    rtl_accept_radius_m: float = 0.25
    """RTL starts landing within this distance of home (m)."""
    rtl_min_altitude_m: float = 0.5
    """RTL returns at the current height but at least this high (m above the floor)."""
    ground_idle_down_m_s: float = 0.3
    """Down speed commanded while armed and landed (keeps the vehicle on its legs)."""
    failsafe_land_delay_s: float = 5.0
    """A failsafe Hold (offboard or data-link loss) lands after this many seconds."""
    land_detect_s: float = 0.3
    """Time on the legs, slowly, before "landed"."""
    arming_delay_s: float = 2.0
    """After boot, arming is refused this long with PX4's preflight text, and SYS_STATUS reports the
    pre-arm check failing (a stock PX4 SITL: about 35 s while its estimator settles)."""


class Commander:
    """The PX4-like commander: arming, modes, failsafes and the commands it flies itself.

    Drive it with :meth:`update` once per physics step; the vehicle forwards MAVLink commands to
    :meth:`arm`, :meth:`disarm`, :meth:`takeoff`, :meth:`land`, :meth:`set_mode` ... and offboard
    setpoints to :meth:`setpoint`.  New events accumulate in :attr:`events` (the caller drains them).
    """

    def __init__(self, params: ParamStore | None = None, config: CommanderConfig | None = None) -> None:
        self.params = params if params is not None else ParamStore()
        self.config = config if config is not None else CommanderConfig()
        self.events: list[Event] = []
        self.stream = SetpointStream()
        self.detector = LandDetector(land_time_s=self.config.land_detect_s)
        self.collisions = 0
        """Collisions since the vehicle started (a reboot does not clear the count)."""
        self.respawns = 0
        """Collisions the vehicle was put back in the air after (:meth:`respawn`), since it started."""
        self.reset(0.0, None)

    # ---- lifecycle ----------------------------------------------------------------------
    def reset(self, now: float, obs: Observation | None) -> None:
        """Back to power-on: disarmed, Hold, landed (if on the ground), no crash, no failsafe."""
        self.mode = FlightMode.HOLD
        self.ready_at = now + self.config.arming_delay_s
        self.armed = False
        self.crashed = False
        self.has_flown = False
        self.armed_at: float | None = None
        self.failsafe: str | None = None
        self.failsafe_since: float | None = None
        self.offboard_setpoint: OffboardSetpoint | None = None
        self.stream.reset()
        self.last_link_heartbeat_s: float | None = None
        self.link_lost = False
        self.takeoff_target_z = self.params.get("MIS_TAKEOFF_ALT")
        self._rtl_landing = False
        self._hold: tuple[float, float, float, float] | None = None
        self._last_obs = obs
        landed = True if obs is None else obs.on_ground
        self.detector.reset(landed)
        self._landed_since: float | None = now if landed else None
        self.home: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        if obs is not None:
            self.set_home(obs)

    def set_home(self, obs: Observation) -> None:
        """Home = where the vehicle stands, with its heading, as PX4 sets it on arming: take-off climbs
        ``MIS_TAKEOFF_ALT`` above it (above the vehicle on its legs, not above the floor)."""
        self.home = (obs.position[0], obs.position[1], obs.position[2] if obs.on_ground else 0.0, obs.yaw)

    def _event(self, now: float, text: str, severity: Severity = Severity.INFO) -> None:
        self.events.append(Event(now, severity, text))

    def drain_events(self) -> list[Event]:
        out, self.events = self.events, []
        return out

    # ---- read-outs ----------------------------------------------------------------------
    @property
    def landed(self) -> bool:
        return self.detector.landed

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            if self.armed and self.mode is FlightMode.TAKEOFF:
                return LandedState.TAKEOFF
            return LandedState.ON_GROUND
        if self.mode is FlightMode.TAKEOFF:
            return LandedState.TAKEOFF
        if self.mode is FlightMode.LAND or (self.mode is FlightMode.RTL and self._rtl_landing):
            return LandedState.LANDING
        return LandedState.IN_AIR

    def armable(self, now: float) -> bool:
        """What SYS_STATUS reports as the pre-arm check."""
        return (not self.crashed and now >= self.ready_at
                and (self.mode is not FlightMode.OFFBOARD or self.stream.healthy(now)))

    # ---- commands -----------------------------------------------------------------------
    def arm(self, now: float) -> Result:
        if self.armed:
            return Result.ACCEPTED
        if self.crashed:
            self._event(now, "Arming denied: vehicle crashed, reboot first", Severity.CRITICAL)
            return Result.DENIED
        if now < self.ready_at:
            self._event(now, PREFLIGHT_UNSTABLE_TEXT, Severity.CRITICAL)
            return Result.TEMPORARILY_REJECTED
        if not self.landed:
            self._event(now, "Arming denied: not landed", Severity.CRITICAL)
            return Result.DENIED
        if self.mode is FlightMode.OFFBOARD and not self.stream.healthy(now):
            self._event(now, "Arming denied: no offboard setpoints", Severity.CRITICAL)
            return Result.DENIED
        self.armed = True
        self.armed_at = now
        self.has_flown = False
        self._landed_since = now
        self.failsafe = None
        self.link_lost = False
        if self._last_obs is not None:
            self.set_home(self._last_obs)
            self._capture_hold(self._last_obs)
        self._event(now, "Armed by external command")
        return Result.ACCEPTED

    def disarm(self, now: float, force: bool = False) -> Result:
        if not self.armed:
            return Result.ACCEPTED
        if not self.landed and not force:
            self._event(now, "Disarming denied: not landed", Severity.CRITICAL)
            return Result.DENIED
        self._disarm(now, "Disarmed by external command" if not force else "Forced disarm: motors off")
        return Result.ACCEPTED

    def _disarm(self, now: float, text: str, severity: Severity = Severity.INFO) -> None:
        self.armed = False
        self.armed_at = None
        self.failsafe = None
        self._rtl_landing = False
        if self.mode in (FlightMode.TAKEOFF, FlightMode.LAND, FlightMode.RTL):
            self.mode = FlightMode.HOLD
        self._event(now, text, severity)

    def takeoff(self, now: float, altitude_m: float | None = None) -> Result:
        """AUTO.TAKEOFF to ``altitude_m`` above home (None/NaN: ``MIS_TAKEOFF_ALT``)."""
        if self.crashed:
            return Result.DENIED
        if not self.armed:
            self._event(now, "Takeoff denied: vehicle disarmed", Severity.CRITICAL)
            return Result.DENIED
        spec = self.params.spec("MIS_TAKEOFF_ALT")
        if altitude_m is None or not math.isfinite(altitude_m) or altitude_m <= 0.0:
            # PX4 takes a take-off altitude at or below the vehicle (MAVProxy's "takeoff 1.5" is 1.5 m AMSL) as
            # "the default": MIS_TAKEOFF_ALT above home
            alt = self.params.get("MIS_TAKEOFF_ALT")
        else:
            alt = _clamp(float(altitude_m), spec.minimum, spec.maximum)
        self.takeoff_target_z = self.home[2] + alt
        if self.landed:
            self._landed_since = now  # the pre-flight disarm timer restarts with the take-off command
        self._enter(now, FlightMode.TAKEOFF)
        self._event(now, f"Takeoff to {alt:.2f} m")
        return Result.ACCEPTED

    def land(self, now: float) -> Result:
        if self.crashed:
            return Result.DENIED
        self._enter(now, FlightMode.LAND)
        if self.armed and not self.landed:
            self._event(now, "Landing at current position")
        return Result.ACCEPTED

    def return_to_launch(self, now: float) -> Result:
        if self.crashed:
            return Result.DENIED
        self._enter(now, FlightMode.RTL)
        if self.armed:
            self._event(now, "Returning to home")
        return Result.ACCEPTED

    def hold(self, now: float) -> Result:
        return self.set_mode(now, FlightMode.HOLD)

    def set_mode(self, now: float, mode: FlightMode) -> Result:
        """DO_SET_MODE to one of :class:`FlightMode`."""
        if self.crashed:
            self._event(now, "Mode change denied: vehicle crashed", Severity.CRITICAL)
            return Result.DENIED
        if mode is FlightMode.TAKEOFF:
            return self.takeoff(now, None)
        if mode is FlightMode.LAND:
            return self.land(now)
        if mode is FlightMode.RTL:
            return self.return_to_launch(now)
        if mode is FlightMode.OFFBOARD:
            if not self.stream.healthy(now):
                self._event(now, "Offboard denied: no setpoint stream (>2 Hz)", Severity.CRITICAL)
                return Result.DENIED
            if self.mode is not FlightMode.OFFBOARD:
                self._enter(now, mode)
            return Result.ACCEPTED
        if mode is not self.mode or self.failsafe is not None:
            self._enter(now, mode)
        return Result.ACCEPTED

    def _enter(self, now: float, mode: FlightMode, failsafe: str | None = None) -> None:
        previous = self.mode
        self.mode = mode
        self.failsafe = failsafe
        self.failsafe_since = now if failsafe is not None else None
        self._rtl_landing = False
        if self._last_obs is not None:
            self._capture_hold(self._last_obs)
        if mode is not previous and failsafe is None and self.armed:
            self._event(now, f"{mode.label} mode")

    def _capture_hold(self, obs: Observation) -> None:
        bt = self.config.braking_time_s
        x, y, z = obs.position
        ve, vn, vu = obs.velocity
        self._hold = (x + ve * bt, y + vn * bt, z + vu * bt, obs.yaw)

    def setpoint(self, now: float, sp: OffboardSetpoint) -> bool:
        """An offboard setpoint arrived.  False (ignored) when any value is not finite."""
        vals = [*sp.values]
        if sp.yaw_rate_rad_s is not None:
            vals.append(sp.yaw_rate_rad_s)
        if sp.yaw_ned_rad is not None:
            vals.append(sp.yaw_ned_rad)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in vals):
            return False
        big = 1.0e4
        clamped = tuple(_clamp(float(v), -big, big) for v in sp.values)
        yaw_rate = None if sp.yaw_rate_rad_s is None else _clamp(float(sp.yaw_rate_rad_s), -big, big)
        yaw = None if sp.yaw_ned_rad is None else wrap_pi(_clamp(float(sp.yaw_ned_rad), -big, big))
        self.offboard_setpoint = OffboardSetpoint(sp.kind, (clamped[0], clamped[1], clamped[2]), yaw_rate, yaw)
        self.stream.record(now)
        return True

    def link_heartbeat(self, now: float) -> None:
        """A HEARTBEAT from a client (ground station / API) arrived."""
        self.last_link_heartbeat_s = now
        if self.link_lost:
            self.link_lost = False
            self._event(now, "Data link regained")

    def collision(self, now: float) -> bool:
        """The vehicle hit something.  Announces :data:`COLLISION_TEXT` once; True if it was new."""
        if self.crashed:
            return False
        self.crashed = True
        self.collisions += 1
        self._event(now, COLLISION_TEXT, Severity.CRITICAL)
        self.armed = False
        self.armed_at = None
        self.failsafe = None
        return True

    def respawn(self, now: float, obs: Observation) -> None:
        """The vehicle hit something and the simulation has put it back at ``obs`` (in the air, at rest): the
        collision is counted and announced as :func:`respawn_text`; it stays armed, in its mode (offboard keeps
        flying the streamed setpoints), with its home; Hold, Land and RTL re-capture their point there."""
        self.collisions += 1
        self.respawns += 1
        self._last_obs = obs
        self._capture_hold(obs)
        self._event(now, respawn_text(self.collisions), Severity.WARNING)

    def reboot(self, now: float) -> Result:
        """PREFLIGHT_REBOOT: allowed only disarmed; the caller re-places the vehicle and calls :meth:`reset`."""
        if self.armed:
            self._event(now, "Reboot denied: vehicle armed", Severity.CRITICAL)
            return Result.DENIED
        return Result.ACCEPTED

    # ---- the step -----------------------------------------------------------------------
    def update(self, now: float, obs: Observation) -> Control:
        """Advance the rules to ``now`` with the vehicle as ``obs``; the command to fly next."""
        self._last_obs = obs
        p = self.params
        transition = self.detector.update(now, obs.on_ground, obs.velocity[2])
        if transition == "takeoff":
            self._landed_since = None
            if self.armed:
                self.has_flown = True
                self._event(now, "Takeoff detected")
        elif transition == "landing":
            self._landed_since = now
            if self.armed:
                self._event(now, "Landing detected")
                if self.mode is FlightMode.TAKEOFF:
                    self._enter(now, FlightMode.HOLD)

        if self.armed:
            self._auto_disarm(now)
        if self.armed:
            self._offboard_loss(now)
            self._link_loss(now)
            self._failsafe_escalation(now)
        elif self.mode is FlightMode.OFFBOARD and self.stream.age(now) > p.get("COM_OF_LOSS_T"):
            self.mode = FlightMode.HOLD
            self._event(now, "Offboard signal lost")

        if not self.armed or self.crashed:
            return Control(VelocityCommand.zero(), False)
        return Control(self._fly(now, obs), True)

    def _auto_disarm(self, now: float) -> None:
        if not self.landed or self._landed_since is None:
            return
        if self.has_flown:
            timeout = self.params.get("COM_DISARM_LAND")
            text = "Auto-disarmed after landing"
        else:
            timeout = self.params.get("COM_DISARM_PRFLT")
            text = "Auto-disarmed: no takeoff"
        if timeout <= 0.0:
            return
        since = self._landed_since if self.armed_at is None else max(self._landed_since, self.armed_at)
        if now - since >= timeout:
            self._disarm(now, text)

    def _failsafe_action(self, now: float, action: str, reason: str) -> None:
        """Apply one failsafe action: hold / rtl / land / kill."""
        if action == "kill":
            self._disarm(now, f"Failsafe: {reason}, motors off", Severity.CRITICAL)
            return
        mode = {"hold": FlightMode.HOLD, "rtl": FlightMode.RTL, "land": FlightMode.LAND}[action]
        self._enter(now, mode, failsafe=reason)
        self._event(now, f"Failsafe: {reason}, {mode.label}", Severity.CRITICAL)

    def _offboard_loss(self, now: float) -> None:
        if self.mode is not FlightMode.OFFBOARD:
            return
        if self.stream.age(now) <= self.params.get("COM_OF_LOSS_T"):
            return
        act = self.params.get_int("COM_OBL_RC_ACT")
        if act == -1:
            return  # disabled: keep flying the last setpoint... PX4 would too
        action = {3: "rtl", 4: "land", 6: "kill", 7: "kill"}.get(act, "hold")
        if self.landed and action in ("hold", "rtl", "land"):
            self._enter(now, FlightMode.HOLD)
            self._event(now, "Offboard signal lost")
            return
        self._failsafe_action(now, action, "offboard lost")

    def _link_loss(self, now: float) -> None:
        act = self.params.get_int("NAV_DLL_ACT")
        if act == 0 or self.link_lost or self.landed or self.last_link_heartbeat_s is None:
            return
        if now - self.last_link_heartbeat_s <= self.params.get("COM_DL_LOSS_T"):
            return
        self.link_lost = True
        action = {1: "hold", 2: "rtl", 3: "land", 5: "kill", 6: "kill"}.get(act, "hold")
        self._failsafe_action(now, action, "data link lost")

    def _failsafe_escalation(self, now: float) -> None:
        if (
            self.failsafe is not None
            and self.mode is FlightMode.HOLD
            and self.failsafe_since is not None
            and not self.landed
            and now - self.failsafe_since >= self.config.failsafe_land_delay_s
        ):
            reason = self.failsafe
            self._enter(now, FlightMode.LAND, failsafe=reason)
            self._event(now, f"Failsafe: {reason}, landing", Severity.CRITICAL)

    # ---- the controllers the commander flies itself ---------------------------------------
    def _fly(self, now: float, obs: Observation) -> VelocityCommand:
        cfg = self.config
        mode = self.mode
        if mode is FlightMode.OFFBOARD:
            return self._fly_offboard(obs)
        if self._hold is None:
            self._capture_hold(obs)
        assert self._hold is not None
        hx, hy, hz, hyaw = self._hold
        if mode is FlightMode.TAKEOFF:
            target_z = self.takeoff_target_z
            if obs.position[2] >= target_z - cfg.takeoff_accept_m:
                self._enter(now, FlightMode.HOLD)
                self._hold = (hx, hy, target_z, hyaw)
                self._hold = (hx, hy, target_z, hyaw)
                return self._track(obs, hx, hy, target_z, hyaw)
            climb = self.params.get("MPC_TKO_SPEED")
            return self._track(obs, hx, hy, target_z, hyaw, max_up=climb)
        if mode is FlightMode.LAND or (mode is FlightMode.RTL and self._rtl_landing):
            return self._descend(obs, hx, hy, hyaw)
        if mode is FlightMode.RTL:
            home_x, home_y = self.home[0], self.home[1]
            z = max(hz, self.home[2] + cfg.rtl_min_altitude_m)
            if math.hypot(obs.position[0] - home_x, obs.position[1] - home_y) <= cfg.rtl_accept_radius_m:
                self._rtl_landing = True
                self._hold = (home_x, home_y, z, hyaw)
                self._event(now, "RTL: landing at home")
                return self._descend(obs, home_x, home_y, hyaw)
            return self._track(obs, home_x, home_y, z, hyaw, max_xy=cfg.rtl_speed_m_s)
        # HOLD / POSCTL
        if self.landed:
            return VelocityCommand(0.0, 0.0, cfg.ground_idle_down_m_s, 0.0)
        return self._track(obs, hx, hy, hz, hyaw)

    def _descend(self, obs: Observation, x: float, y: float, yaw: float) -> VelocityCommand:
        land_speed = self.params.get("MPC_LAND_SPEED")
        if self.landed:
            return VelocityCommand(0.0, 0.0, land_speed, 0.0)
        cmd = self._track(obs, x, y, obs.position[2], yaw)
        return VelocityCommand(cmd.forward_m_s, cmd.right_m_s, land_speed, cmd.yawspeed_deg_s)

    def _xy_limit(self, wanted: float) -> float:
        return max(0.0, min(wanted, self.params.get("MPC_XY_VEL_MAX")))

    def _track(
        self,
        obs: Observation,
        x: float,
        y: float,
        z: float,
        yaw: float | None,
        max_xy: float | None = None,
        max_up: float | None = None,
    ) -> VelocityCommand:
        """P loop to a position (and heading, ENU yaw) -> body velocity command."""
        cfg = self.config
        px, py, pz = obs.position
        ve = cfg.hold_gain_xy_per_s * (x - px)
        vn = cfg.hold_gain_xy_per_s * (y - py)
        ve, vn = _limit_norm(ve, vn, self._xy_limit(cfg.hold_max_xy_m_s if max_xy is None else max_xy))
        up_limit = cfg.hold_max_z_m_s if max_up is None else max_up
        vu = _clamp(cfg.hold_gain_z_per_s * (z - pz), -cfg.hold_max_z_m_s, up_limit)
        fwd, right, down = enu_to_level_frd(ve, vn, vu, obs.yaw)
        return VelocityCommand(fwd, right, down, self._yaw_hold(obs.yaw, yaw))

    def _yaw_hold(self, yaw_now: float, yaw_target: float | None) -> float:
        if yaw_target is None:
            return 0.0
        cfg = self.config
        err = wrap_pi(yaw_target - yaw_now)  # ENU, counter-clockwise positive
        rate = -math.degrees(cfg.yaw_gain_per_s * err)  # clockwise positive
        return _clamp(rate, -cfg.max_yaw_correction_deg_s, cfg.max_yaw_correction_deg_s)

    def _fly_offboard(self, obs: Observation) -> VelocityCommand:
        sp = self.offboard_setpoint
        if sp is None:
            return VelocityCommand.zero()
        vmax = self._xy_limit(math.inf)
        yawspeed = 0.0 if sp.yaw_rate_rad_s is None else math.degrees(sp.yaw_rate_rad_s)
        if sp.yaw_ned_rad is not None and sp.yaw_rate_rad_s is None:
            yawspeed = self._yaw_hold(obs.yaw, math.pi / 2.0 - sp.yaw_ned_rad)
        if sp.kind is SetpointKind.BODY_VELOCITY:
            fwd, right = _limit_norm(sp.values[0], sp.values[1], vmax)
            return VelocityCommand(fwd, right, sp.values[2], yawspeed)
        if sp.kind is SetpointKind.LOCAL_VELOCITY:
            vn, ve, vd = sp.values
            ve, vn = _limit_norm(ve, vn, vmax)
            fwd, right, down = enu_to_level_frd(ve, vn, -vd, obs.yaw)
            return VelocityCommand(fwd, right, down, yawspeed)
        # LOCAL_POSITION: local NED position -> world ENU target
        n, e, d = sp.values
        target_yaw = None if sp.yaw_ned_rad is None else math.pi / 2.0 - sp.yaw_ned_rad
        cmd = self._track(obs, e, n, -d, target_yaw, max_xy=min(vmax, 3.0))
        if sp.yaw_rate_rad_s is not None and sp.yaw_ned_rad is None:
            return cmd._replace(yawspeed_deg_s=yawspeed)
        return cmd
