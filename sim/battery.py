"""A 4S LiPo pack: open-circuit voltage vs state of charge, internal resistance, charge counting.

Pure Python, no JSBSim: feed it the electrical power the vehicle draws (``VehicleState.power_w``)
once per decision step.  The terminal voltage is ``V = Voc(soc) - I R``, and the current solves
``P = V I``, i.e. ``R I^2 - Voc I + P = 0`` (the smaller root).  A load beyond what the pack can deliver
(``Voc^2 / 4R``) is capped at that maximum (``Battery.power_limited`` tells).
"""

from __future__ import annotations

import itertools
import math
from bisect import bisect_right
from dataclasses import dataclass, field

from flight.errors import ConfigError

__all__ = ["LIPO_CELL_OCV", "Battery", "BatteryConfig"]

LIPO_CELL_OCV: tuple[tuple[float, float], ...] = (
    (0.00, 3.27),
    (0.05, 3.61),
    (0.10, 3.69),
    (0.15, 3.71),
    (0.20, 3.73),
    (0.25, 3.75),
    (0.30, 3.77),
    (0.35, 3.79),
    (0.40, 3.80),
    (0.45, 3.82),
    (0.50, 3.84),
    (0.55, 3.85),
    (0.60, 3.87),
    (0.65, 3.91),
    (0.70, 3.95),
    (0.75, 3.98),
    (0.80, 4.02),
    (0.85, 4.08),
    (0.90, 4.11),
    (0.95, 4.15),
    (1.00, 4.20),
)
"""Resting voltage of one LiPo cell (V) against state of charge (0..1), a common hobby-pack curve."""


@dataclass(frozen=True)
class BatteryConfig:
    """A series LiPo pack."""

    cells: int = 4
    """Cells in series (4S)."""
    capacity_ah: float = 5.0
    """Rated capacity (Ah)."""
    internal_resistance_ohm: float = 0.02
    """Pack internal resistance (ohm), cells and wiring."""
    nominal_cell_v: float = 3.7
    """Nominal cell voltage (V): 14.8 V for 4S."""
    initial_soc: float = 1.0
    """State of charge at (re)start, 0..1 (1 = full, 16.8 V at rest for 4S)."""
    cell_ocv: tuple[tuple[float, float], ...] = field(default=LIPO_CELL_OCV)
    """(soc, volts) points of one cell's open-circuit voltage, soc strictly increasing from 0 to 1."""

    def __post_init__(self) -> None:
        if not isinstance(self.cells, int) or not 1 <= self.cells <= 14:
            raise ConfigError(f"BatteryConfig.cells must be an int in [1, 14], got {self.cells!r}")
        for name, value, lo, hi in (
            ("capacity_ah", self.capacity_ah, 1e-3, 1000.0),
            ("internal_resistance_ohm", self.internal_resistance_ohm, 1e-5, 10.0),
            ("nominal_cell_v", self.nominal_cell_v, 1.0, 5.0),
            ("initial_soc", self.initial_soc, 0.0, 1.0),
        ):
            if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
                raise ConfigError(f"BatteryConfig.{name} must be in [{lo}, {hi}], got {value!r}")
        pts = self.cell_ocv
        if len(pts) < 2 or pts[0][0] != 0.0 or pts[-1][0] != 1.0:
            raise ConfigError("BatteryConfig.cell_ocv must run from soc 0 to soc 1")
        for (s0, v0), (s1, v1) in itertools.pairwise(pts):
            if not s1 > s0:
                raise ConfigError("BatteryConfig.cell_ocv soc values must increase strictly")
            if not (0.0 < v0 <= v1):
                raise ConfigError("BatteryConfig.cell_ocv voltages must be positive and non-decreasing")

    @property
    def nominal_voltage_v(self) -> float:
        """Nominal pack voltage (V)."""
        return self.cells * self.nominal_cell_v

    @property
    def full_voltage_v(self) -> float:
        """Resting voltage of a full pack (V)."""
        return self.cells * self.cell_ocv[-1][1]

    @property
    def capacity_wh(self) -> float:
        """Rated energy at the nominal voltage (Wh)."""
        return self.capacity_ah * self.nominal_voltage_v

    def open_circuit_voltage(self, soc: float) -> float:
        """Pack resting voltage (V) at a state of charge (clamped to 0..1), linear interpolation."""
        s = min(1.0, max(0.0, soc))
        pts = self.cell_ocv
        i = min(len(pts) - 2, max(0, bisect_right([p[0] for p in pts], s) - 1))
        (s0, v0), (s1, v1) = pts[i], pts[i + 1]
        return self.cells * (v0 + (v1 - v0) * (s - s0) / (s1 - s0))


class Battery:
    """Charge and energy bookkeeping of one pack."""

    def __init__(self, config: BatteryConfig | None = None) -> None:
        self.config = config if config is not None else BatteryConfig()
        self.reset()

    def reset(self) -> None:
        """Back to ``initial_soc`` with no current flowing."""
        self._consumed_ah = 0.0
        self._energy_wh = 0.0
        self._current_a = 0.0
        self._power_limited = False
        self._voltage_v = self.config.open_circuit_voltage(self.config.initial_soc)

    # ---- the model ------------------------------------------------------------------------
    def draw(self, power_w: float, dt_s: float) -> None:
        """Deliver ``power_w`` (W, >= 0, at the terminals) for ``dt_s`` seconds.

        The current is solved at the state of charge at the start of the interval.
        """
        if not (math.isfinite(power_w) and power_w >= 0.0):
            raise ValueError(f"power_w must be finite and >= 0, got {power_w!r}")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
        r = self.config.internal_resistance_ohm
        voc = self.open_circuit_voltage_v
        disc = voc * voc - 4.0 * r * power_w
        self._power_limited = disc < 0.0
        if self._power_limited:
            current = voc / (2.0 * r)  # the most power the pack can deliver
            power_w = current * (voc - current * r)
        else:
            current = 2.0 * power_w / (voc + math.sqrt(disc))  # = (voc - sqrt(disc)) / 2r, stable
        self._current_a = current
        self._voltage_v = voc - current * r
        self._consumed_ah += current * dt_s / 3600.0
        self._energy_wh += power_w * dt_s / 3600.0

    # ---- read-outs ------------------------------------------------------------------------
    @property
    def soc(self) -> float:
        """State of charge, 0..1 (same as :attr:`remaining`)."""
        return min(1.0, max(0.0, self.config.initial_soc - self._consumed_ah / self.config.capacity_ah))

    @property
    def remaining(self) -> float:
        """Fraction of the rated capacity left, 0..1."""
        return self.soc

    @property
    def depleted(self) -> bool:
        """True once the charge is used up."""
        return self.soc <= 0.0

    @property
    def open_circuit_voltage_v(self) -> float:
        """Resting voltage at the present state of charge (V)."""
        return self.config.open_circuit_voltage(self.soc)

    @property
    def current_a(self) -> float:
        """Current of the last :meth:`draw` (A)."""
        return self._current_a

    @property
    def voltage_v(self) -> float:
        """Terminal voltage during the last :meth:`draw` (V): ``Voc - I R``, so ``P = V I``.

        Before any draw (or after :meth:`reset`), the resting voltage.
        """
        return self._voltage_v

    @property
    def consumed_ah(self) -> float:
        """Charge drawn since the reset (Ah)."""
        return self._consumed_ah

    @property
    def energy_wh(self) -> float:
        """Energy delivered at the terminals since the reset (Wh)."""
        return self._energy_wh

    @property
    def power_limited(self) -> bool:
        """True when the last :meth:`draw` asked for more than the pack can deliver."""
        return self._power_limited
