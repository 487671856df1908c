"""The estimator's view of the position: PX4's local frame is not the world's, as measured on a stock
PX4 v1.15.3 SITL (SIH): its origin is not the floor, its z drifts while the vehicle stands on the ground
(by up to +1.7 m before arming), and before the estimator settles (the first ~35 s, while arming is
refused) the position can jump. A companion that takes height from the local origin, or path length
from connect, is wrong on the real firmware; this model makes it wrong here too. Pure logic.

The offset is added to the true position in every local-frame message (LOCAL_POSITION_NED,
HOME_POSITION's local part) and to the AMSL altitudes. Horizontal jumps end when the estimator has
settled (so a top-down map of a flight still lies on its world); the z offset and its ground drift
stay, frozen from arming to landing, unless ``flight_drift_m_s`` lets the height drift in flight as SIH's
did (2026-12-21: the estimate rose 0.9 m above the truth within 5 s of straight flight at 1 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flight.errors import ConfigError


@dataclass(frozen=True)
class EstimatorConfig:
    """How far the estimator's frame is from the world's."""

    origin_z_m: float = 0.6
    """Height of the local origin above the floor at boot (m): the floor reads z = +0.6 m (NED)."""
    ground_drift_m_s: float = 0.02
    """Rate of the z random walk while disarmed on the ground (m/s, per sqrt(s))."""
    max_drift_m: float = 1.7
    """Bound of the ground drift (m)."""
    settle_s: float = 2.0
    """Before this (simulated seconds since boot) the horizontal position jumps."""
    jump_m: float = 5.0
    """Size of those jumps (m)."""
    jump_every_s: float = 0.5
    """How often they come."""
    flight_drift_m_s: float = 0.0
    """Rate at which the estimated height rises above the true one while airborne (m/s; bounded by
    ``max_drift_m``). PX4 SIH's, measured 2026-12-21: about 0.2 m/s over 4 s of straight flight."""

    def __post_init__(self) -> None:
        for name in ("origin_z_m", "ground_drift_m_s", "max_drift_m", "settle_s", "jump_m", "jump_every_s",
                     "flight_drift_m_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ConfigError(f"EstimatorConfig.{name} must be a finite number, got {v!r}")
        if (self.jump_every_s <= 0 or self.ground_drift_m_s < 0 or self.max_drift_m < 0 or self.settle_s < 0
                or self.flight_drift_m_s < 0):
            raise ConfigError("EstimatorConfig: rates, bounds and times must be >= 0 (jump_every_s > 0)")

    @classmethod
    def exact(cls) -> EstimatorConfig:
        """The local frame is the world's (for tests of the physics itself)."""
        return cls(origin_z_m=0.0, ground_drift_m_s=0.0, max_drift_m=0.0, settle_s=0.0, jump_m=0.0)


class EstimatorOffset:
    """The offset (ENU metres) between the estimated and the true position, advanced every physics step."""

    def __init__(self, config: EstimatorConfig, seed: int = 0) -> None:
        self.config = config
        self._rng = np.random.default_rng(seed + 7919)
        self.reset(0.0)

    def reset(self, boot_time_s: float) -> None:
        """At boot (and reboot): the origin offset, no drift, jumps until settled."""
        self._boot = boot_time_s
        self._drift = 0.0
        self._flight_drift = 0.0
        self._jump = (0.0, 0.0)
        self._next_jump = boot_time_s

    def step(self, now: float, dt: float, on_ground: bool, armed: bool) -> None:
        cfg = self.config
        if on_ground and not armed and cfg.ground_drift_m_s > 0:
            self._drift += cfg.ground_drift_m_s * math.sqrt(dt) * float(self._rng.standard_normal()) + \
                0.1 * cfg.ground_drift_m_s * dt  # a walk with an upward trend, as measured
            self._drift = max(-cfg.max_drift_m, min(cfg.max_drift_m, self._drift))
        if armed and not on_ground and cfg.flight_drift_m_s > 0:
            self._flight_drift = min(cfg.max_drift_m, self._flight_drift + cfg.flight_drift_m_s * dt)
        if now - self._boot < cfg.settle_s:
            if now >= self._next_jump:
                self._next_jump = now + cfg.jump_every_s
                a = float(self._rng.uniform(-math.pi, math.pi))
                self._jump = (cfg.jump_m * math.cos(a), cfg.jump_m * math.sin(a))
        else:
            self._jump = (0.0, 0.0)

    @property
    def offset_enu(self) -> tuple[float, float, float]:
        """Estimated minus true position (x east, y north, z up): the floor reads z = -(origin + drift); in
        flight the estimate reads the flight drift higher."""
        return (self._jump[0], self._jump[1], -(self.config.origin_z_m + self._drift) + self._flight_drift)
