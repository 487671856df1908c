"""Landed or airborne, as PX4's land detector decides it: from the legs' contact and the vertical speed,
with hysteresis (pure)."""

from __future__ import annotations


class LandDetector:
    """Landed / airborne with hysteresis from the legs' contact and the vertical speed."""

    def __init__(self, land_time_s: float = 0.3, takeoff_time_s: float = 0.1, max_land_speed_m_s: float = 0.5):
        self.land_time_s = land_time_s
        self.takeoff_time_s = takeoff_time_s
        self.max_land_speed_m_s = max_land_speed_m_s
        self.landed = True
        self._since: float | None = None

    def reset(self, landed: bool) -> None:
        self.landed = landed
        self._since = None

    def update(self, now: float, on_ground: bool, vertical_speed_m_s: float) -> str | None:
        """Feed one observation; returns ``"takeoff"`` or ``"landing"`` on a transition, else None."""
        if self.landed:
            candidate = not on_ground
            hold = self.takeoff_time_s
        else:
            candidate = on_ground and abs(vertical_speed_m_s) < self.max_land_speed_m_s
            hold = self.land_time_s
        if not candidate:
            self._since = None
            return None
        if self._since is None:
            self._since = now
        if now - self._since >= hold:
            self.landed = not self.landed
            self._since = None
            return "landing" if self.landed else "takeoff"
        return None
