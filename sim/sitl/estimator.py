"""The estimator's view of the position: PX4's local frame is not the world's, as measured on a stock
PX4 v1.15.3 SITL (SIH): its origin is not the floor, its z drifts while the vehicle stands on the ground
(by up to +1.7 m before arming), and before the estimator settles (the first ~35 s, while arming is
refused) the position can jump. A companion that takes height from the local origin, or path length
from connect, is wrong on the real firmware; this model makes it wrong here too. Pure logic.

The offset is added to the true position in every local-frame message (LOCAL_POSITION_NED,
HOME_POSITION's local part) and to the AMSL altitudes. Horizontal jumps end when the estimator has
settled (so a top-down map of a flight still lies on its world); the z offset and its ground drift
stay from arming on, and in flight the estimated height drifts away from the true one as SIH's did, by
default: on 2026-12-21 it rose 0.9 m above the truth within 5 s of straight flight in one flight, and in
another fell 0.44 m below it in 15 s of flight and 2.1 m more in the 14 s of PX4's landing (2.55 m at the
disarm; the bag's rangefinder against its odometry and PX4's ULog agreed within 3 cm). So each flight's
drift goes up or down (drawn at arming) at ``flight_drift_m_s`` until ``max_flight_drift_m``, and stays
after landing. PX4 flies on its estimate, so the drift moves the vehicle: its take-off ends at the estimated
altitude (on SIH once with the vehicle still on the floor), its Hold holds the estimated height, and a
vertical velocity setpoint is tracked against the estimated velocity, which carries the drift's rate
(:func:`flown_command`). The simulated commander is given the same view
(:meth:`EstimatorOffset.observed_height`). A companion that holds its height on the estimate flies into the
floor or the ceiling here as on the real firmware.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from flight.actions import VelocityCommand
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
    flight_drift_m_s: float = 0.2
    """Rate at which the estimated height leaves the true one while airborne (m/s). PX4 SIH's, measured
    2026-12-21: about 0.18 m/s over 5 s of straight flight, 0.15 m/s through a landing; 0 turns it off."""
    max_flight_drift_m: float = 2.6
    """Bound of the in-flight drift (m): SIH's reached 2.55 m by the end of a 39 s flight."""
    flight_drift_direction: Literal["random", "up", "down"] = "random"
    """``up``: the estimate reads higher than the truth (a hold on it descends); ``random``: up or down,
    drawn at each arming (SIH's went either way)."""

    def __post_init__(self) -> None:
        for name in ("origin_z_m", "ground_drift_m_s", "max_drift_m", "settle_s", "jump_m", "jump_every_s",
                     "flight_drift_m_s", "max_flight_drift_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise ConfigError(f"EstimatorConfig.{name} must be a finite number, got {v!r}")
        if (self.jump_every_s <= 0 or self.ground_drift_m_s < 0 or self.max_drift_m < 0 or self.settle_s < 0
                or self.flight_drift_m_s < 0 or self.max_flight_drift_m < 0):
            raise ConfigError("EstimatorConfig: rates, bounds and times must be >= 0 (jump_every_s > 0)")
        if self.flight_drift_direction not in ("random", "up", "down"):
            raise ConfigError(f"EstimatorConfig.flight_drift_direction must be random, up or down, "
                              f"got {self.flight_drift_direction!r}")

    @classmethod
    def exact(cls) -> EstimatorConfig:
        """The local frame is the world's (for tests of the physics itself)."""
        return cls(origin_z_m=0.0, ground_drift_m_s=0.0, max_drift_m=0.0, settle_s=0.0, jump_m=0.0,
                   flight_drift_m_s=0.0)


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
        self._flight_rate = 0.0
        self._flight_sign = 1.0
        self._armed = False
        self._jump = (0.0, 0.0)
        self._next_jump = boot_time_s

    def step(self, now: float, dt: float, on_ground: bool, armed: bool) -> None:
        cfg = self.config
        if on_ground and not armed and cfg.ground_drift_m_s > 0:
            self._drift += cfg.ground_drift_m_s * math.sqrt(dt) * float(self._rng.standard_normal()) + \
                0.1 * cfg.ground_drift_m_s * dt  # a walk with an upward trend, as measured
            self._drift = max(-cfg.max_drift_m, min(cfg.max_drift_m, self._drift))
        if armed and not self._armed:  # each flight drifts its own way
            up = cfg.flight_drift_direction == "up" or (cfg.flight_drift_direction == "random"
                                                         and bool(self._rng.random() < 0.5))
            self._flight_sign = 1.0 if up else -1.0
        self._armed = armed
        before = self._flight_drift
        if armed and not on_ground and cfg.flight_drift_m_s > 0:
            bound = cfg.max_flight_drift_m
            drift = self._flight_drift + self._flight_sign * cfg.flight_drift_m_s * dt
            self._flight_drift = max(-bound, min(bound, drift))
        self._flight_rate = (self._flight_drift - before) / dt if dt > 0 else 0.0
        if now - self._boot < cfg.settle_s:
            if now >= self._next_jump:
                self._next_jump = now + cfg.jump_every_s
                a = float(self._rng.uniform(-math.pi, math.pi))
                self._jump = (cfg.jump_m * math.cos(a), cfg.jump_m * math.sin(a))
        else:
            self._jump = (0.0, 0.0)

    @property
    def flight_drift_m(self) -> float:
        """How far the estimated height has drifted in flight since boot (m, positive: it reads high)."""
        return self._flight_drift

    @property
    def flight_drift_rate_m_s(self) -> float:
        """How fast it drifts now (m/s, up positive): the error of the estimated vertical velocity."""
        return self._flight_rate

    def observed_height(self, z_m: float, up_m_s: float) -> tuple[float, float]:
        """A true height and vertical velocity (ENU, the world's frame) as the autopilot's controllers see
        them: with the flight drift and its rate (the constant origin offset changes no control loop)."""
        return z_m + self._flight_drift, up_m_s + self._flight_rate

    @property
    def offset_enu(self) -> tuple[float, float, float]:
        """Estimated minus true position (x east, y north, z up): the floor reads z = -(origin + drift); in
        flight the estimate reads the flight drift higher (or lower)."""
        return (self._jump[0], self._jump[1], -(self.config.origin_z_m + self._drift) + self._flight_drift)


def flown_command(command: VelocityCommand, drift_rate_up_m_s: float) -> VelocityCommand:
    """The velocity the vehicle really flies for a setpoint PX4 tracks against its estimate: where the estimated
    vertical velocity reads ``drift_rate_up_m_s`` too high, the true one settles that much below the setpoint
    (``down`` is positive down, so it grows by the rate)."""
    if drift_rate_up_m_s == 0.0:
        return command
    return command._replace(down_m_s=command.down_m_s + drift_rate_up_m_s)
