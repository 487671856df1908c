"""The vehicle link: MAVSDK 4 (``mavsdk.asyncio``) to one PX4 autopilot, wrapped as our own API.

* Connects with any MAVSDK URL (``udpin://0.0.0.0:14540`` by default, serial, tcp, udp) and locks
  onto one autopilot: the first seen, or the one with ``sysid``. Other systems MAVSDK discovers are
  logged and never commanded.
* Keeps the newest telemetry in a thread-safe :class:`TelemetrySnapshot` (position, velocity,
  attitude, heading, armed, flight mode, landed state, battery, health, status texts).
* Sends velocity setpoints from any thread with :meth:`VehicleLink.send_velocity`: the supervisor
  thread must be able to command a hover even when the asyncio loop is frozen. Offboard therefore
  goes through MAVSDK's synchronous plugin (``mavsdk.plugins.offboard.Offboard``, the class
  ``OffboardAsync`` wraps), one instance for setpoints, start and stop: MAVSDK keeps the setpoint per
  plugin instance, so ``start()`` on another instance would answer NO_SETPOINT_SET.
* Every MAVSDK failure surfaces as :class:`gcs_plugin.errors.LinkError` with the cause chained.
* Heights are above the take-off point: the estimator's z at arming (the median over the last second on
  the ground), not PX4's local origin, which is not the floor and drifts on the ground.
* The pilot wins: every mode command is judged by :class:`flight.authority.ModeAuthority` against the mode
  telemetry (PX4's 1 Hz HEARTBEAT). Once someone else changes the mode, the link sends nothing any more:
  velocity setpoints are dropped and every command raises :class:`gcs_plugin.errors.PilotTookOverError`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from collections import deque
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field, replace
from typing import Any

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Offboard, VelocityBodyYawspeed

from flight.actions import VelocityCommand
from flight.authority import MODE_GRACE_S, Authority, ModeAuthority
from flight.height import HoldHeight, RangeReading, hold_height, is_downward
from gcs_plugin.errors import LinkError, PilotTookOverError

log = logging.getLogger(__name__)

DEFAULT_URL = "udpin://0.0.0.0:14540"
URL_SCHEMES = ("udpin", "udpout", "tcpin", "tcpout", "serial", "serial_flowcontrol", "udp", "tcp")
"""The connection schemes MAVSDK 4 accepts (``udp://`` and ``tcp://`` are its older spellings)."""


def check_connection_url(url: object) -> str:
    """``url`` if it has the shape of a MAVSDK connection URL, else a :class:`LinkError` naming it.

    Only the shape (a known scheme and something after ``://``) is checked here, so a typo fails before
    the video is opened or anything flies; MAVSDK itself stays the judge of the rest (it rejects
    ``udpin://:14540``, for one) when the link opens.
    """
    if not isinstance(url, str):
        raise LinkError(f"the MAVLink connection URL must be a string, got {type(url).__name__}")
    scheme, sep, rest = url.partition("://")
    if not sep or scheme not in URL_SCHEMES or not rest.strip():
        raise LinkError(f"{url!r} is not a MAVSDK connection URL: expected <scheme>://<address> with a scheme "
                        f"of {', '.join(URL_SCHEMES)} (e.g. {DEFAULT_URL}, serial:///dev/ttyACM0:57600, "
                        "tcpout://127.0.0.1:5760)")
    return url


@dataclass(frozen=True)
class TelemetrySnapshot:
    """The newest telemetry; ``time`` fields are ``time.monotonic()`` of reception."""

    position_ned: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    velocity_ned: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    roll_deg: float = math.nan
    pitch_deg: float = math.nan
    yaw_deg: float = math.nan
    heading_deg: float = math.nan
    armed: bool = False
    flight_mode: str = "UNKNOWN"
    landed_state: str = "UNKNOWN"
    battery_remaining: float | None = None
    """0..1 (MAVSDK reports percent)."""
    battery_voltage_v: float | None = None
    battery_current_a: float | None = None
    health_ok: bool = False
    armable: bool = False
    home_ok: bool = False
    position_time: float | None = None
    status_texts: tuple[str, ...] = ()
    """The last status texts the autopilot sent (newest last)."""
    ground_z_m: float | None = None
    """The estimator's z (NED, down) of the take-off point: the median over the last second on the ground
    before arming. None before the first arming."""
    rangefinder: RangeReading | None = None
    """The newest downward rangefinder reading (None: the vehicle reports none)."""

    @property
    def altitude_m(self) -> float:
        """Height above the take-off point (m, up); above the estimator's origin before the first arming."""
        ground = 0.0 if self.ground_z_m is None else self.ground_z_m
        return ground - self.position_ned[2]

    def hold_height(self, now: float | None = None) -> HoldHeight:
        """The height the altitude hold follows (:mod:`flight.height`): the rangefinder's where fresh."""
        return hold_height(self.altitude_m, self.rangefinder, self.roll_deg, self.pitch_deg,
                           time.monotonic() if now is None else now)


@dataclass(frozen=True)
class LinkConfig:
    """How to reach the vehicle."""

    url: str = DEFAULT_URL
    """Any MAVSDK connection URL."""
    sysid: int | None = None
    """Autopilot system id to lock onto (None: the first one seen)."""
    connect_timeout_s: float = 15.0
    """How long to wait for the autopilot's first heartbeat."""
    lost_after_s: float = 5.0
    """Telemetry silent this long, after it once flowed, means the vehicle is lost: every
    :meth:`VehicleLink.wait_until` then fails at once instead of waiting out its timeout."""
    mode_grace_s: float = MODE_GRACE_S
    """After a mode command, how long telemetry may take to show the new mode before PX4 counts as having
    refused it (PX4 reports the mode in its 1 Hz HEARTBEAT)."""
    ground_window_s: float = 1.0
    """The take-off point's z is the median of the position telemetry over this long before arming."""

    def __post_init__(self) -> None:
        check_connection_url(self.url)
        if self.sysid is not None and not (isinstance(self.sysid, int) and 1 <= self.sysid <= 255):
            raise LinkError(f"LinkConfig.sysid must be a MAVLink system id 1-255, got {self.sysid!r}")
        for name in ("connect_timeout_s", "lost_after_s", "ground_window_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise LinkError(f"LinkConfig.{name} must be a number of seconds > 0, got {value!r}")


@dataclass
class _State:
    snap: TelemetrySnapshot = field(default_factory=TelemetrySnapshot)
    texts: deque[str] = field(default_factory=lambda: deque(maxlen=50))


def _notify(listeners: list[Callable[..., None]], kind: str, *args: Any, failed: set[int] | None = None) -> None:
    """Call every listener; one that raises is logged (once per listener where ``failed`` is kept) and never
    reaches the telemetry stream or the flight that called it: a recorder problem costs the bag, not the link."""
    for listener in list(listeners):
        try:
            listener(*args)
        except Exception as err:
            if failed is None or id(listener) not in failed:
                if failed is not None:
                    failed.add(id(listener))
                log.warning("link: %s listener %r failed%s: %s", kind, listener,
                            "" if failed is None else " (logged once)", err)


class VehicleLink:
    """An async context manager: ``async with VehicleLink(cfg) as link: ...``."""

    def __init__(self, config: LinkConfig | None = None) -> None:
        self.config = config or LinkConfig()
        self._sdk: Any = None
        self._system: Any = None
        self.telemetry: Any = None
        self.action: Any = None
        self.param: Any = None
        self._offboard_sync: Any = None
        self._action_sync: Any = None
        self._send_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._state = _State()
        self._tasks: list[asyncio.Task[None]] = []
        self.sysid: int | None = None
        self.text_listeners: list[Callable[[str], None]] = []
        """Called (on the event loop) with every status text the autopilot sends."""
        self.authority = ModeAuthority(self.config.mode_grace_s)
        """The plugin's hold on the vehicle (judged on the event loop and the supervisor thread)."""
        self._authority_lock = threading.Lock()
        self._ground: deque[tuple[float, float]] = deque(maxlen=500)
        self._silenced_logged = False
        self.authority_listeners: list[Callable[[Authority, str], None]] = []
        """Called with the new state and its reason whenever :attr:`authority` changes state."""
        self.ground_listeners: list[Callable[[float, int], None]] = []
        """Called with the take-off point's z and the number of samples it is the median of, at arming."""
        self.telemetry_listeners: list[Callable[[TelemetrySnapshot], None]] = []
        """Called (on the event loop) with the new snapshot at every position update (PX4: 30-50 Hz), from
        connect to close: the flight recorder's odometry covers take-off and landing too. A listener that
        raises is logged, never propagated."""

    # ---- life cycle ---------------------------------------------------------------------------
    async def __aenter__(self) -> VehicleLink:
        await self.open()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    async def open(self) -> None:
        """Connect and lock onto the autopilot; raises LinkError naming the URL on failure."""
        cfg = self.config
        try:
            self._sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
            await self._sdk.add_any_connection(cfg.url)
        except Exception as err:
            await self.close()
            raise LinkError(f"cannot open the MAVLink connection {cfg.url!r}: {err}") from err
        try:
            self._system = await self._pick_system(cfg)
        except Exception:
            await self.close()
            raise
        system = self._system
        self.sysid = int(await system.get_system_id())
        self.telemetry = TelemetryAsync(system)
        self.action = ActionAsync(system)
        self.param = ParamAsync(system)
        # the synchronous plugin OffboardAsync wraps (built the same way), usable from any thread
        self._offboard_sync = Offboard(system._system)
        self._action_sync = Action(system._system)
        self._start_subscriptions()
        log.info("link: locked onto autopilot sysid %s on %s", self.sysid, cfg.url)

    async def _pick_system(self, cfg: LinkConfig) -> Any:
        deadline = time.monotonic() + cfg.connect_timeout_s
        if cfg.sysid is None:
            system = await self._sdk.first_autopilot(timeout_s=cfg.connect_timeout_s)
            if system is None:
                raise LinkError(f"no autopilot heard on {cfg.url} within {cfg.connect_timeout_s:g} s")
            return system
        while time.monotonic() < deadline:
            for system in await self._sdk.get_systems():
                sid = int(await system.get_system_id())
                if sid == cfg.sysid and await system.has_autopilot():
                    return system
                log.warning("link: ignoring system %s (waiting for sysid %s)", sid, cfg.sysid)
            await asyncio.sleep(0.2)
        raise LinkError(f"no autopilot with sysid {cfg.sysid} on {cfg.url} within {cfg.connect_timeout_s:g} s")

    async def close(self) -> None:
        """Stop the telemetry tasks and release MAVSDK (idempotent)."""
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._tasks.clear()
        if self._sdk is not None:
            try:
                self._sdk.destroy()
            except Exception as err:  # pragma: no cover - best effort at shutdown
                log.debug("link: destroy failed: %s", err)
            self._sdk = None

    # ---- telemetry ----------------------------------------------------------------------------
    def _update(self, **changes: Any) -> None:
        with self._state_lock:
            self._state.snap = replace(self._state.snap, **changes)

    @property
    def snapshot(self) -> TelemetrySnapshot:
        """The newest telemetry (thread-safe)."""
        with self._state_lock:
            return self._state.snap

    def _start_subscriptions(self) -> None:
        t = self.telemetry

        async def each(stream: Callable[[], AsyncIterator[Any]], apply: Callable[[Any], None]) -> None:
            try:
                async for item in stream():
                    apply(item)
            except asyncio.CancelledError:
                raise
            except Exception as err:
                log.warning("link: telemetry stream %s ended: %s", getattr(stream, "__name__", stream), err)

        failed: set[int] = set()

        def pv(item: Any) -> None:
            p, v = item.position, item.velocity
            now = time.monotonic()
            self._update(position_ned=(p.north_m, p.east_m, p.down_m),
                         velocity_ned=(v.north_m_s, v.east_m_s, v.down_m_s), position_time=now)
            snap = self.snapshot
            if not snap.armed and math.isfinite(p.down_m):
                self._ground.append((now, float(p.down_m)))
            _notify(self.telemetry_listeners, "telemetry", snap, failed=failed)

        def battery(item: Any) -> None:
            pct = item.remaining_percent
            self._update(battery_remaining=None if not math.isfinite(pct) else pct / 100.0,
                         battery_voltage_v=item.voltage_v, battery_current_a=item.current_battery_a)

        def health(item: Any) -> None:
            ok = bool(item.is_local_position_ok and item.is_home_position_ok and item.is_global_position_ok)
            self._update(health_ok=ok, armable=bool(item.is_armable), home_ok=bool(item.is_home_position_ok))

        def text(item: Any) -> None:
            msg = str(item.text)
            with self._state_lock:
                self._state.texts.append(msg)
                self._state.snap = replace(self._state.snap, status_texts=tuple(self._state.texts))
            log.info("vehicle: %s", msg)
            _notify(self.text_listeners, "status text", msg, failed=failed)

        def distance(item: Any) -> None:
            if is_downward(item.orientation.roll_deg, item.orientation.pitch_deg):
                self._update(rangefinder=RangeReading(float(item.current_distance_m), float(item.minimum_distance_m),
                                                      float(item.maximum_distance_m), time.monotonic()))

        subs: list[tuple[Callable[[], AsyncIterator[Any]], Callable[[Any], None]]] = [
            (t.subscribe_position_velocity_ned, pv),
            (t.subscribe_attitude_euler,
             lambda e: self._update(roll_deg=e.roll_deg, pitch_deg=e.pitch_deg, yaw_deg=e.yaw_deg)),
            (t.subscribe_heading, lambda h: self._update(heading_deg=h.heading_deg)),
            (t.subscribe_armed, self._on_armed),
            (t.subscribe_flight_mode, self._on_mode),
            (t.subscribe_landed_state, lambda s: self._update(landed_state=s.name)),
            (t.subscribe_battery, battery),
            (t.subscribe_health, health),
            (t.subscribe_status_text, text),
            (t.subscribe_distance_sensor, distance),
        ]
        loop = asyncio.get_running_loop()
        self._tasks = [loop.create_task(each(stream, apply)) for stream, apply in subs]

    def _on_armed(self, armed: Any) -> None:
        was = self.snapshot.armed
        if bool(armed) and not was and self.snapshot.ground_z_m is None:  # armed by someone else
            self.take_ground_reference()
        self._update(armed=bool(armed))

    def _on_mode(self, mode: Any) -> None:
        self._update(flight_mode=str(mode.name))
        self.poll_authority()

    def take_ground_reference(self, now: float | None = None) -> float | None:
        """Fix the take-off point's z: the median of the z telemetry over ``ground_window_s`` up to now."""
        t = time.monotonic() if now is None else now
        recent = [z for (ts, z) in self._ground if t - ts <= self.config.ground_window_s]
        if not recent:
            return self.snapshot.ground_z_m
        recent.sort()
        mid = len(recent) // 2
        z = recent[mid] if len(recent) % 2 else 0.5 * (recent[mid - 1] + recent[mid])
        self._update(ground_z_m=z)
        log.info("link: take-off point at estimator z %.2f m (median of %d samples)", z, len(recent))
        _notify(self.ground_listeners, "ground", z, len(recent))
        return z

    # ---- authority ----------------------------------------------------------------------------
    def poll_authority(self, now: float | None = None) -> Authority:
        """Judge the newest mode telemetry (the supervisor calls it every tick to end grace periods)."""
        t = time.monotonic() if now is None else now
        with self._authority_lock:
            before = self.authority.state
            snap = self.snapshot
            after = self.authority.observe(t, snap.flight_mode, snap.armed)
            reason = self.authority.reason
        if after is not before:
            (log.warning if after in (Authority.TAKEN, Authority.REFUSED) else log.info)("link: %s", reason)
            _notify(self.authority_listeners, "authority", after, reason)
        return after

    @property
    def pilot_has_it(self) -> bool:
        """True once the pilot or PX4 changed the mode: the plugin commands nothing any more."""
        return self.authority.taken

    def _may_command(self, what: str) -> None:
        if self.authority.taken:
            raise PilotTookOverError(f"{what} not sent: {self.authority.reason}")

    def _mode_commanded(self, what: str, targets: set[str], allowed: set[str] | None = None) -> None:
        with self._authority_lock:
            self.authority.commanded(time.monotonic(), what, targets, allowed or set())
            reason = self.authority.reason
        _notify(self.authority_listeners, "authority", Authority.PENDING, reason)

    def telemetry_age(self, now: float | None = None) -> float | None:
        """Seconds since the newest position telemetry (None before the first)."""
        t = self.snapshot.position_time
        return None if t is None else (time.monotonic() if now is None else now) - t

    async def wait_until(self, predicate: Callable[[TelemetrySnapshot], bool], timeout_s: float,
                         what: str, progress: Callable[[str], None] | None = None,
                         pilot_ok: bool = False) -> TelemetrySnapshot:
        """Poll the snapshot until ``predicate`` holds; LinkError naming ``what`` on timeout, or at once
        when the vehicle is lost (telemetry silent for ``LinkConfig.lost_after_s``); PilotTookOverError at once
        when the pilot takes the vehicle, unless ``pilot_ok`` (waiting for the pilot's landing)."""
        deadline = time.monotonic() + timeout_s
        last_note = 0.0
        while True:
            snap = self.snapshot
            if predicate(snap):
                return snap
            now = time.monotonic()
            if self.poll_authority(now) is Authority.TAKEN and not pilot_ok:
                raise PilotTookOverError(f"stopped waiting for {what}: {self.authority.reason}")
            age = self.telemetry_age(now)
            if age is not None and age > self.config.lost_after_s:
                raise LinkError(f"vehicle lost: no telemetry for {age:.1f} s while waiting for {what} (last seen: "
                                f"mode {snap.flight_mode}, landed {snap.landed_state}, armed {snap.armed})")
            if now >= deadline:
                raise LinkError(f"timed out after {timeout_s:g} s waiting for {what} (mode {snap.flight_mode}, "
                                f"landed {snap.landed_state}, armed {snap.armed})")
            if progress is not None and now - last_note >= 5.0:
                progress(f"waiting for {what} ({deadline - now:.0f} s left)")
                last_note = now
            await asyncio.sleep(0.05)

    # ---- commands -----------------------------------------------------------------------------
    async def _call(self, what: str, coro: Any) -> Any:
        try:
            self._may_command(what)
            return await coro
        except PilotTookOverError:
            if asyncio.iscoroutine(coro):
                coro.close()
            raise
        except Exception as err:
            raise LinkError(f"{what} failed: {err}") from err

    async def arm(self) -> None:
        """Arm; the take-off point is fixed from the ground telemetry just before."""
        self._may_command("arm")
        self.take_ground_reference()
        await self._call("arm", self.action.arm())
        # PX4 reports arming in its 1 Hz HEARTBEAT: until telemetry shows it, "disarmed" means nothing
        await self.wait_until(lambda s: s.armed, self.config.mode_grace_s, "telemetry to show the vehicle armed")

    async def disarm(self) -> None:
        await self._call("disarm", self.action.disarm())

    async def set_takeoff_altitude(self, altitude_m: float) -> None:
        await self._call("set takeoff altitude", self.action.set_takeoff_altitude(float(altitude_m)))

    async def takeoff(self) -> None:
        self._may_command("takeoff")
        self._mode_commanded("takeoff", {"TAKEOFF"}, {"HOLD"})
        await self._call("takeoff", self.action.takeoff())

    async def land(self) -> None:
        self._may_command("land")
        self._mode_commanded("land", {"LAND"})
        await self._call("land", self.action.land())

    async def hold(self) -> None:
        self._may_command("hold")
        self._mode_commanded("hold", {"HOLD"})
        await self._call("hold", self.action.hold())

    async def return_to_launch(self) -> None:
        self._may_command("return to launch")
        self._mode_commanded("return to launch", {"RETURN_TO_LAUNCH"}, {"LAND"})
        await self._call("return to launch", self.action.return_to_launch())

    async def start_offboard(self) -> None:
        """Switch to OFFBOARD (a setpoint must have been sent with :meth:`send_velocity`)."""
        self._may_command("offboard start")
        self._mode_commanded("offboard", {"OFFBOARD"})
        await self._call("offboard start", asyncio.to_thread(self._offboard().start))

    async def stop_offboard(self) -> None:
        """Leave OFFBOARD for Hold."""
        self._may_command("offboard stop")
        self._mode_commanded("offboard stop (hold)", {"HOLD"})
        await self._call("offboard stop", asyncio.to_thread(self._offboard().stop))

    def stop_offboard_blocking(self) -> None:
        """:meth:`stop_offboard` for threads (the supervisor); raises LinkError."""
        self._may_command("offboard stop")
        self._mode_commanded("offboard stop (hold)", {"HOLD"})
        try:
            self._offboard().stop()
        except Exception as err:
            raise LinkError(f"offboard stop failed: {err}") from err

    def land_blocking(self) -> None:
        """Land, callable from any thread (the supervisor); raises LinkError."""
        if self._action_sync is None:
            raise LinkError("the link is not open")
        self._may_command("land")
        self._mode_commanded("land", {"LAND"})
        try:
            self._action_sync.land()
        except Exception as err:
            raise LinkError(f"land failed: {err}") from err

    def return_to_launch_blocking(self) -> None:
        """Return to launch, callable from any thread (the supervisor); raises LinkError."""
        if self._action_sync is None:
            raise LinkError("the link is not open")
        self._may_command("return to launch")
        self._mode_commanded("return to launch", {"RETURN_TO_LAUNCH"}, {"LAND"})
        try:
            self._action_sync.return_to_launch()
        except Exception as err:
            raise LinkError(f"return to launch failed: {err}") from err

    def _offboard(self) -> Any:
        if self._offboard_sync is None:
            raise LinkError("the link is not open")
        return self._offboard_sync

    async def get_param(self, name: str) -> float | int:
        """A parameter's value (tries float, then int)."""
        try:
            return float(await self.param.get_param_float(name))
        except Exception:
            return int(await self._call(f"read parameter {name}", self.param.get_param_int(name)))

    def send_velocity(self, cmd: VelocityCommand) -> None:
        """Set the body-velocity setpoint MAVSDK streams at 20 Hz (thread-safe, loop-independent).

        Non-finite commands are refused: a vehicle never receives NaN from us. Once the pilot has the
        vehicle nothing is sent (MAVSDK would restart its setpoint stream on any ``set_*`` call).
        """
        if self.authority.taken:
            if not self._silenced_logged:
                self._silenced_logged = True
                log.warning("link: setpoints are no longer sent: %s", self.authority.reason)
            return

        if not cmd.is_finite():
            raise LinkError(f"refusing a non-finite velocity command {cmd}")
        offboard = self._offboard()
        sp = VelocityBodyYawspeed(cmd.forward_m_s, cmd.right_m_s, cmd.down_m_s, cmd.yawspeed_deg_s)
        with self._send_lock:
            try:
                offboard.set_velocity_body(sp)
            except Exception as err:
                raise LinkError(f"offboard set_velocity_body failed: {err}") from err
