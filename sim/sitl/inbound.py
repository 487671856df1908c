"""How the SITL vehicle answers what its clients send, as PX4 does.

Commands (COMMAND_LONG and COMMAND_INT, each answered by COMMAND_ACK)
=====================================================================
COMPONENT_ARM_DISARM (param1 exactly 0 or 1; param2 21196 forces), NAV_TAKEOFF (param7 AMSL, NaN =
``MIS_TAKEOFF_ALT``), NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_LOITER_UNLIM (hold), DO_SET_MODE (PX4
main/sub modes of :class:`sim.sitl.px4.FlightMode`), SET_MESSAGE_INTERVAL, REQUEST_MESSAGE,
REQUEST_AUTOPILOT_CAPABILITIES and PREFLIGHT_REBOOT_SHUTDOWN (param1 = 1: re-place the vehicle at its
start, clear a crash).  Malformed parameters are DENIED, every other command UNSUPPORTED.  The
SET_MODE message is honoured too.  Commands addressed to another system or component are ignored.

Offboard setpoints: SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_BODY_NED / BODY_OFFSET_NED
(velocity + yaw rate, type_mask 0x05C7 as ``set_velocity_body`` sends) and MAV_FRAME_LOCAL_NED
(velocity, or position, with yaw or yaw rate).  A setpoint with a NaN/inf in a used field is ignored;
values are clamped to +-1e4 first, then horizontal speed to ``MPC_XY_VEL_MAX`` and the airframe's
limits (:class:`sim.dynamics.DynamicsConfig`: 5 m/s horizontal, 3 up, 1.5 down, 120 deg/s yaw).

Parameters: PARAM_REQUEST_LIST, PARAM_REQUEST_READ (by name or index) and PARAM_SET over the table of
:mod:`sim.sitl.params`, encoded byte-wise; a refused PARAM_SET is announced and answered with the value
kept.  MAVLink FTP is not served: every request gets a NAK at once.  A client's HEARTBEAT feeds the
data-link loss rule; the commander decides everything else (:mod:`sim.sitl.px4`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from sim.sitl.config import SitlConfig
from sim.sitl.links import Link
from sim.sitl.params import ParamStore
from sim.sitl.px4 import (
    DISARM_FORCE_MAGIC,
    Commander,
    Event,
    FlightMode,
    OffboardSetpoint,
    Result,
    SetpointKind,
    Severity,
)
from sim.sitl.streams import MAX_STREAM_RATE_HZ, MIN_STREAM_RATE_HZ, STREAM_IDS
from sim.sitl.telemetry import REQUESTABLE

__all__ = ["FTP_ERR_FILE_NOT_FOUND", "FTP_ERR_UNKNOWN_COMMAND", "FTP_NAK", "FTP_OPEN_OPCODES", "Inbound"]

M = mavlink2

FTP_NAK = 129
FTP_OPEN_OPCODES = (4, 6, 7)
"""MAVLink FTP OpenFileRO, CreateFile, OpenFileWO."""
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_ERR_FILE_NOT_FOUND = 10


def _finite(v: Any) -> bool:
    """A real number (a MAVLink float field may carry NaN or inf)."""
    return isinstance(v, int | float) and math.isfinite(v)


def _as_int(v: Any, lo: int, hi: int) -> int | None:
    """``v`` as an integer in [lo, hi] if it is exactly one, else None."""
    if not _finite(v) or v != int(v):
        return None
    i = int(v)
    return i if lo <= i <= hi else None


class Inbound:
    """The handlers of every message the vehicle takes: commands, mode changes, setpoints, parameters, FTP.

    ``after_change`` (announce the commander's events, refresh the snapshot) runs before a command's ACK,
    so the snapshot shows its effect first; ``announce`` sends the events alone; ``send_message`` sends one
    telemetry message on a link (REQUEST_MESSAGE).  A reboot command is only recorded here: the vehicle
    re-places itself at its next physics step (:meth:`take_reboot`).
    """

    def __init__(
        self,
        config: SitlConfig,
        commander: Commander,
        params: ParamStore,
        stats: dict[str, int],
        after_change: Callable[[], None],
        announce: Callable[[], None],
        send_message: Callable[[Link, int], None],
    ) -> None:
        self.config = config
        self._commander = commander
        self._params = params
        self.stats = stats
        """The vehicle's counters: ``commands``, ``setpoints`` and ``setpoints_rejected`` are kept here."""
        self._after_change = after_change
        self._announce = announce
        self._send_message = send_message
        self._reboot_pending = False

    def take_reboot(self) -> bool:
        """True once after an accepted PREFLIGHT_REBOOT_SHUTDOWN (param1 = 1)."""
        pending, self._reboot_pending = self._reboot_pending, False
        return pending

    # ---- receiving ------------------------------------------------------------------------
    def _for_us(self, target_system: int, target_component: int | None) -> bool:
        if target_system not in (0, self.config.system_id):
            return False
        return target_component is None or target_component in (0, 1)

    def handle(self, link: Link, m: Any, now: float) -> None:
        """Answer ``m``, received on ``link`` at simulated time ``now`` (nothing for what is not for us)."""
        sysid = m.get_srcSystem()
        if sysid == self.config.system_id and m.get_srcComponent() == 1:
            return  # our own echo
        mid = m.get_msgId()
        if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
            if m.type != M.MAV_TYPE_QUADROTOR or m.autopilot == M.MAV_AUTOPILOT_INVALID:
                self._commander.link_heartbeat(now)
        elif mid in (M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT):
            if self._for_us(m.target_system, m.target_component):
                self.stats["commands"] += 1
                self._command(link, m, mid == M.MAVLINK_MSG_ID_COMMAND_INT, now)
        elif mid == M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            if self._for_us(m.target_system, m.target_component):
                if self._setpoint(m, now):
                    self.stats["setpoints"] += 1
                else:
                    self.stats["setpoints_rejected"] += 1
        elif mid == M.MAVLINK_MSG_ID_SET_MODE:
            if self._for_us(m.target_system, None):
                result = self._set_mode(m.base_mode, m.custom_mode >> 16 & 0xFF, m.custom_mode >> 24 & 0xFF, now)
                self._after_change()
                self._ack(link, M.MAVLINK_MSG_ID_SET_MODE, result, m)
        elif mid == M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL:
            if self._for_us(m.target_system, m.target_component):
                self._ftp_nak(link, m)
        elif mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
            if self._for_us(m.target_system, m.target_component):
                for i in range(len(self._params)):
                    self._send_param(link, i)
        elif mid == M.MAVLINK_MSG_ID_PARAM_REQUEST_READ:
            if self._for_us(m.target_system, m.target_component):
                self._param_read(link, m)
        elif mid == M.MAVLINK_MSG_ID_PARAM_SET and self._for_us(m.target_system, m.target_component):
            self._param_set(link, m, now)

    def _ftp_nak(self, link: Link, m: Any) -> None:
        """MAVLink FTP is not served: every request gets a NAK at once (FileNotFound for an open, as PX4
        answers for a file it lacks; UnknownCommand otherwise), so a ground station falls back to
        PARAM_REQUEST_LIST at once instead of waiting ~11 s for replies that never come."""
        req = bytes(m.payload)
        seq = int.from_bytes(req[0:2], "little")
        session, opcode = req[2], req[3]
        error = FTP_ERR_FILE_NOT_FOUND if opcode in FTP_OPEN_OPCODES else FTP_ERR_UNKNOWN_COMMAND
        reply = bytearray(251)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2], reply[3], reply[4], reply[5] = session, FTP_NAK, 1, opcode
        reply[12] = error
        link.send(link.mav.file_transfer_protocol_encode(0, m.get_srcSystem() & 0xFF, m.get_srcComponent() & 0xFF,
                                                          list(reply)))

    # ---- commands -------------------------------------------------------------------------
    def _ack(self, link: Link, command: int, result: Result, m: Any) -> None:
        link.send(
            link.mav.command_ack_encode(
                command & 0xFFFF, int(result), 0, 0, m.get_srcSystem() & 0xFF, m.get_srcComponent() & 0xFF
            )
        )

    def _command(self, link: Link, m: Any, is_int: bool, now: float) -> None:
        cmd = int(m.command)
        p = (m.param1, m.param2, m.param3, m.param4)
        p7 = m.z if is_int else m.param7
        after: Callable[[], None] | None = None
        c = self._commander
        result: Result
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = _as_int(p[0], 0, 1)
            if arm is None:
                result = Result.DENIED
            elif arm == 1:
                result = c.arm(now)
            else:
                result = c.disarm(now, force=_finite(p[1]) and int(p[1]) == DISARM_FORCE_MAGIC)
        elif cmd == M.MAV_CMD_NAV_TAKEOFF:
            alt = None
            if _finite(p7):
                relative = is_int and int(m.frame) in (
                    M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                )
                # COMMAND_LONG's param7 is AMSL (PX4): height above home = AMSL - (floor AMSL + home's height)
                alt = float(p7) if relative else float(p7) - self.config.origin_alt_m - c.home[2]
            result = c.takeoff(now, alt)
        elif cmd == M.MAV_CMD_NAV_LAND:
            result = c.land(now)
        elif cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = c.return_to_launch(now)
        elif cmd == M.MAV_CMD_NAV_LOITER_UNLIM:
            result = c.hold(now)
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            base = _as_int(p[0], 0, 255)
            main = _as_int(p[1], 0, 255)
            sub = _as_int(p[2], 0, 255) if _finite(p[2]) else 0
            ok = base is not None and main is not None and sub is not None
            result = self._set_mode(base or 0, main or 0, sub or 0, now) if ok else Result.DENIED
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(link, p[0], p[1])
        elif cmd == M.MAV_CMD_REQUEST_MESSAGE:
            msg_id = _as_int(p[0], 0, 0xFFFFFF)
            if msg_id is None:
                result = Result.DENIED
            elif msg_id in REQUESTABLE:
                result = Result.ACCEPTED
                after = lambda: self._send_message(link, msg_id)  # noqa: E731
            else:
                result = Result.UNSUPPORTED
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            if _as_int(p[0], 1, 1) is None:
                result = Result.DENIED
            else:
                result = Result.ACCEPTED
                after = lambda: self._send_message(link, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)  # noqa: E731
        elif cmd == M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            what = _as_int(p[0], 0, 3)
            if what == 1:
                result = c.reboot(now)
                if result is Result.ACCEPTED:
                    self._reboot_pending = True
            elif what == 0:
                result = Result.ACCEPTED
            else:
                result = Result.DENIED
        else:
            result = Result.UNSUPPORTED
        self._after_change()  # the snapshot shows the command's effect before the client sees the ACK
        self._ack(link, cmd, result, m)
        if after is not None:
            after()

    def _set_mode(self, base_mode: int, main: int, sub: int, now: float) -> Result:
        if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Result.DENIED
        mode = FlightMode.from_px4(main, sub)
        if mode is None:
            self._commander.events.append(Event(now, Severity.WARNING, f"Mode {main}/{sub} not available in SITL"))
            return Result.DENIED
        return self._commander.set_mode(now, mode)

    def _set_interval(self, link: Link, p1: Any, p2: Any) -> Result:
        msg_id = _as_int(p1, 0, 0xFFFFFF)
        if msg_id is None or not _finite(p2):
            return Result.DENIED
        if msg_id not in STREAM_IDS.values():
            return Result.UNSUPPORTED
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return Result.DENIED
        us = float(p2)
        if us == -1.0:
            link.set_interval(msg_id, math.inf)
        elif us == 0.0:
            link.set_interval(msg_id, None)
        elif us > 0.0:
            interval = min(1.0 / MIN_STREAM_RATE_HZ, max(1.0 / MAX_STREAM_RATE_HZ, us * 1e-6))
            link.set_interval(msg_id, interval)
        else:
            return Result.DENIED
        return Result.ACCEPTED

    def _setpoint(self, m: Any, now: float) -> bool:
        tm = int(m.type_mask)
        frame = int(m.coordinate_frame)
        pos_used = (tm & 0b111) == 0
        vel_used = (tm & 0b111000) == 0
        if (tm & 0b111) not in (0, 0b111) or (tm & 0b111000) not in (0, 0b111000):
            return False  # per-axis masks: not supported
        yaw = None if tm & 0x400 else float(m.yaw)
        yaw_rate = None if tm & 0x800 else float(m.yaw_rate)
        if frame in (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            if not vel_used or pos_used:
                return False
            sp = OffboardSetpoint(SetpointKind.BODY_VELOCITY, (m.vx, m.vy, m.vz), yaw_rate, None)
        elif frame == M.MAV_FRAME_LOCAL_NED:
            if pos_used:
                sp = OffboardSetpoint(SetpointKind.LOCAL_POSITION, (m.x, m.y, m.z), yaw_rate, yaw)
            elif vel_used:
                sp = OffboardSetpoint(SetpointKind.LOCAL_VELOCITY, (m.vx, m.vy, m.vz), yaw_rate, yaw)
            else:
                return False
        else:
            return False
        return self._commander.setpoint(now, sp)

    # ---- parameters -----------------------------------------------------------------------
    def _send_param(self, link: Link, index: int) -> None:
        spec = self._params.by_index(index)
        if spec is None:
            return
        value = ParamStore.encode(spec, self._params.get(spec.name))
        link.send(link.mav.param_value_encode(spec.name.encode(), value, int(spec.type), len(self._params), index))

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, bytes | bytearray):
            raw = raw.decode("ascii", "replace")
        return str(raw).split("\x00", 1)[0].strip()

    def _param_read(self, link: Link, m: Any) -> None:
        idx = int(m.param_index)
        if idx >= 0:
            self._send_param(link, idx)
            return
        name = self._param_name(m.param_id)
        if name in self._params:
            self._send_param(link, self._params.index(name))

    def _param_set(self, link: Link, m: Any, now: float) -> None:
        name = self._param_name(m.param_id)
        if name not in self._params:
            return
        spec = self._params.spec(name)
        value = ParamStore.decode(m.param_value, int(m.param_type))
        if int(m.param_type) != int(spec.type) or value is None or not self._params.set(name, value):
            self._commander.events.append(Event(now, Severity.WARNING, f"Param {name}: value refused"))
        elif name == "MIS_TAKEOFF_ALT" and self._commander.mode is not FlightMode.TAKEOFF:
            self._commander.takeoff_target_z = self._commander.home[2] + self._params.get(name)
        self._send_param(link, self._params.index(name))
        self._announce()
