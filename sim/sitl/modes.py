"""PX4's flight modes as the SITL vehicle flies them, and their MAVLink encoding (pure).

Modes
=====
PX4 puts its mode in HEARTBEAT ``custom_mode = main_mode << 16 | sub_mode << 24``
(:func:`encode_custom_mode`).  The modes this vehicle flies (:class:`FlightMode`):

=================  ==========  =========  ==============================================================
mode               main_mode   sub_mode   behaviour here
=================  ==========  =========  ==============================================================
POSCTL             3 POSCTL    0          no RC exists, so it holds position like AUTO.LOITER
AUTO.TAKEOFF       4 AUTO      2          climb to ``MIS_TAKEOFF_ALT`` at ``MPC_TKO_SPEED``, then HOLD
AUTO.LOITER        4 AUTO      3          "Hold": P loop on the position/yaw captured on entry
AUTO.RTL           4 AUTO      5          fly home at ``rtl_speed_m_s`` (1 m/s) at the current height
                                          (at least ``rtl_min_altitude_m``), then land there
AUTO.LAND          4 AUTO      6          descend at ``MPC_LAND_SPEED`` (0.5 m/s) until landed
OFFBOARD           6 OFFBOARD 0           fly the streamed setpoints (:class:`sim.sitl.offboard.OffboardSetpoint`)
=================  ==========  =========  ==============================================================
"""

from __future__ import annotations

import enum


class MainMode(enum.IntEnum):
    """PX4_CUSTOM_MAIN_MODE."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class AutoSubMode(enum.IntEnum):
    """PX4_CUSTOM_SUB_MODE_AUTO."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class FlightMode(enum.Enum):
    """The modes this vehicle flies; the value is PX4's (main_mode, sub_mode)."""

    POSCTL = (MainMode.POSCTL, 0)
    TAKEOFF = (MainMode.AUTO, AutoSubMode.TAKEOFF)
    HOLD = (MainMode.AUTO, AutoSubMode.LOITER)
    RTL = (MainMode.AUTO, AutoSubMode.RTL)
    LAND = (MainMode.AUTO, AutoSubMode.LAND)
    OFFBOARD = (MainMode.OFFBOARD, 0)

    @property
    def main_mode(self) -> int:
        return int(self.value[0])

    @property
    def sub_mode(self) -> int:
        return int(self.value[1])

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT ``custom_mode``."""
        return encode_custom_mode(self.main_mode, self.sub_mode)

    @property
    def px4_name(self) -> str:
        """PX4's name: ``POSCTL``, ``AUTO.LOITER``, ``OFFBOARD`` ..."""
        return _PX4_NAMES[self]

    @property
    def label(self) -> str:
        """PX4's word for the mode in its STATUSTEXT: ``Hold``, ``Offboard`` ..."""
        return _MODE_LABELS[self]

    @property
    def is_auto(self) -> bool:
        return self.main_mode == MainMode.AUTO

    @classmethod
    def from_px4(cls, main_mode: int, sub_mode: int) -> FlightMode | None:
        """The mode for a (main, sub) pair, or None when this vehicle does not fly it.

        A sub mode of 0 with POSCTL or OFFBOARD is the mode itself (PX4 ignores it there).
        """
        for mode in cls:
            if mode.main_mode == main_mode and (mode.sub_mode == sub_mode or not mode.is_auto):
                return mode
        return None


_PX4_NAMES = {
    FlightMode.POSCTL: "POSCTL",
    FlightMode.TAKEOFF: "AUTO.TAKEOFF",
    FlightMode.HOLD: "AUTO.LOITER",
    FlightMode.RTL: "AUTO.RTL",
    FlightMode.LAND: "AUTO.LAND",
    FlightMode.OFFBOARD: "OFFBOARD",
}
_MODE_LABELS = {
    FlightMode.POSCTL: "Position",
    FlightMode.TAKEOFF: "Takeoff",
    FlightMode.HOLD: "Hold",
    FlightMode.RTL: "Return",
    FlightMode.LAND: "Land",
    FlightMode.OFFBOARD: "Offboard",
}


def encode_custom_mode(main_mode: int, sub_mode: int) -> int:
    """PX4's ``custom_mode``: ``main_mode << 16 | sub_mode << 24`` (each 0..255)."""
    if not (0 <= main_mode <= 255 and 0 <= sub_mode <= 255):
        raise ValueError(f"main/sub mode must be 0..255, got {main_mode!r}/{sub_mode!r}")
    return (int(main_mode) << 16) | (int(sub_mode) << 24)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main_mode, sub_mode) of a PX4 ``custom_mode``."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF
