"""PX4's parameters as this vehicle has them: names, types, defaults, ranges, and their wire encoding.

The table (:data:`PARAMS`, in PARAM_REQUEST_LIST order) is what PARAM_REQUEST_LIST/READ/SET serve
(:mod:`sim.sitl.inbound`) and what the commander's rules read (:mod:`sim.sitl.px4`); ``uav-oa sitl``'s
start values go over its defaults (``SitlConfig.params``).  :class:`ParamStore` keeps the current values
and encodes them byte-wise, as PX4 does (an INT32's four bytes travel in PARAM_VALUE's float field).
Pure logic.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass

__all__ = ["PARAMS", "ParamSpec", "ParamStore", "ParamType", "default_params"]


class ParamType(enum.IntEnum):
    """MAV_PARAM_TYPE of the two types PX4 uses."""

    INT32 = 6
    REAL32 = 9



@dataclass(frozen=True)
class ParamSpec:
    """One PX4 parameter as this vehicle has it."""

    name: str
    type: ParamType
    default: float
    minimum: float
    maximum: float
    unit: str
    description: str
    values: tuple[int, ...] = ()
    """For enumerated INT32 parameters: the only values accepted (others are refused)."""

    def accept(self, value: float) -> float | None:
        """The value stored for a requested ``value``: clamped to [minimum, maximum] (INT32:
        rounded), or None when it is refused (non-finite, not an integer for INT32, not one of
        :attr:`values`)."""
        if not isinstance(value, int | float) or not math.isfinite(value):
            return None
        if self.type is ParamType.INT32:
            if value != int(value):
                return None
            v = int(value)
            if self.values:
                return float(v) if v in self.values else None
            return float(min(int(self.maximum), max(int(self.minimum), v)))
        v32 = struct.unpack("<f", struct.pack("<f", min(self.maximum, max(self.minimum, float(value)))))[0]
        return float(v32)


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "MIS_TAKEOFF_ALT",
        ParamType.REAL32,
        2.5,
        0.3,
        10.0,
        "m",
        "Take-off altitude above home (where the vehicle stood at arming); PX4's default. uav-oa fly sets its "
        "avoidance altitude (1.2 m) here with action.set_takeoff_altitude.",
    ),
    ParamSpec(
        "MPC_TKO_SPEED",
        ParamType.REAL32,
        1.5,
        0.5,
        3.0,
        "m/s",
        "Climb rate of AUTO.TAKEOFF (PX4's default).",
    ),
    ParamSpec(
        "MPC_LAND_SPEED",
        ParamType.REAL32,
        0.7,
        0.2,
        1.5,
        "m/s",
        "Descent rate of AUTO.LAND and of the landing phase of RTL (PX4's default).",
    ),
    ParamSpec(
        "MPC_XY_VEL_MAX",
        ParamType.REAL32,
        12.0,
        0.0,
        20.0,
        "m/s",
        "Largest horizontal speed of any setpoint (PX4 default 12). The airframe's own limit "
        "(DynamicsConfig.max_horizontal_speed_m_s, 5 m/s) clamps further.",
    ),
    ParamSpec(
        "COM_OF_LOSS_T",
        ParamType.REAL32,
        1.0,
        0.0,
        60.0,
        "s",
        "Offboard loss timeout: in OFFBOARD, this long without a setpoint triggers COM_OBL_RC_ACT.",
    ),
    ParamSpec(
        "COM_OBL_RC_ACT",
        ParamType.INT32,
        0,
        -1,
        7,
        "",
        "Offboard loss failsafe action: -1 disabled (hover), 0 Position, 1 Altitude, 2 Manual, 3 Return, "
        "4 Land, 5 Hold, 6 Terminate, 7 Disarm; PX4's default 0. There is no RC here, so 0-2 act as Hold "
        "(Position without sticks holds); 6 and 7 cut the motors. A failsafe Hold lands after a further delay.",
        values=(-1, 0, 1, 2, 3, 4, 5, 6, 7),
    ),
    ParamSpec(
        "COM_DISARM_LAND",
        ParamType.REAL32,
        2.0,
        -1.0,
        20.0,
        "s",
        "Auto-disarm this long after landing (<= 0 disables).",
    ),
    ParamSpec(
        "COM_DISARM_PRFLT",
        ParamType.REAL32,
        10.0,
        -1.0,
        60.0,
        "s",
        "Auto-disarm when armed on the ground this long without taking off (<= 0 disables).",
    ),
    ParamSpec(
        "NAV_DLL_ACT",
        ParamType.INT32,
        0,
        0,
        6,
        "",
        "Data-link loss failsafe action: 0 disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm.",
        values=(0, 1, 2, 3, 5, 6),
    ),
    ParamSpec(
        "COM_DL_LOSS_T",
        ParamType.INT32,
        10,
        5,
        300,
        "s",
        "Data-link loss timeout: no HEARTBEAT from any client this long triggers NAV_DLL_ACT.",
    ),
    ParamSpec(
        "COM_RCL_EXCEPT",
        ParamType.INT32,
        0,
        0,
        15,
        "",
        "RC-loss exceptions bitmask (bit 0 Mission, 1 Hold, 2 Offboard, 3 External). Stored and reported "
        "only: this vehicle simulates no RC, so the RC-loss failsafe never fires.",
    ),
)
"""The parameter table, in PARAM_REQUEST_LIST order."""


class ParamStore:
    """Current values of :data:`PARAMS` and their MAVLink (PX4 byte-wise) encoding."""

    def __init__(self, specs: Iterable[ParamSpec] = PARAMS) -> None:
        self.specs: tuple[ParamSpec, ...] = tuple(specs)
        self._by_name = {s.name: s for s in self.specs}
        self._index = {s.name: i for i, s in enumerate(self.specs)}
        self._values = {s.name: float(s.default) for s in self.specs}

    def __len__(self) -> int:
        return len(self.specs)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def spec(self, name: str) -> ParamSpec:
        return self._by_name[name]

    def index(self, name: str) -> int:
        return self._index[name]

    def by_index(self, index: int) -> ParamSpec | None:
        return self.specs[index] if 0 <= index < len(self.specs) else None

    def get(self, name: str) -> float:
        """The value (INT32 values are whole floats)."""
        return self._values[name]

    def get_int(self, name: str) -> int:
        return int(self._values[name])

    def set(self, name: str, value: float) -> bool:
        """Store ``value`` (clamped as :meth:`ParamSpec.accept` says). False when refused or unknown."""
        spec = self._by_name.get(name)
        if spec is None:
            return False
        accepted = spec.accept(value)
        if accepted is None:
            return False
        self._values[name] = accepted
        return True

    def reset(self) -> None:
        """Every parameter back to its default."""
        self._values = {s.name: float(s.default) for s in self.specs}

    def as_dict(self) -> dict[str, float]:
        return dict(self._values)

    # PX4 encodes parameters byte-wise: an INT32's four bytes travel in the float field.
    @staticmethod
    def encode(spec: ParamSpec, value: float) -> float:
        """The float to put in PARAM_VALUE.param_value for ``value``."""
        if spec.type is ParamType.INT32:
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return float(value)

    @staticmethod
    def decode(wire_value: float, wire_type: int) -> float | None:
        """The value a PARAM_SET carries (byte-wise), or None for a type PX4 does not use."""
        try:
            raw = struct.pack("<f", wire_value)
        except (OverflowError, struct.error, TypeError):
            return None
        if wire_type == ParamType.INT32:
            return float(struct.unpack("<i", raw)[0])
        if wire_type == ParamType.REAL32:
            return float(struct.unpack("<f", raw)[0])
        return None


def default_params() -> dict[str, float]:
    """Parameter name -> default value (documentation and tests)."""
    return {s.name: float(s.default) for s in PARAMS}
