"""Flight metrics shared by evaluation and bag analysis: path length, Wh/m and the wobble count.

Wobble (the paper, "Results"): a long sequence of consecutive left and right turns that does not
displace the drone. Here a *wobble* is a maximal run of consecutive turn actions (no STRAIGHT in
between) that switches direction at least ``min_switches`` times and whose net horizontal
displacement from the start to the end of the run is at most ``max_displacement_m``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from flight.actions import Action


@dataclass(frozen=True)
class WobbleConfig:
    """Parameters of the wobble count."""

    min_switches: int = 3
    """Direction switches (LEFT<->RIGHT) a run needs to count; 3 means at least L R L R."""
    max_displacement_m: float = 0.5
    """Largest net horizontal displacement (m) over the run for it to count as 'no displacement'."""


@dataclass(frozen=True)
class FlightMetrics:
    """What one flight (or episode) measured."""

    steps: int
    path_length_m: float
    energy_wh: float | None
    energy_wh_per_m: float | None
    wobble_count: int


def path_length(positions: npt.ArrayLike) -> float:
    """Length (m) of the horizontal polyline through (N, 2+) positions; NaN rows are skipped."""
    pts = np.asarray(positions, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[0] < 2:
        return 0.0
    xy = pts[:, :2]
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if xy.shape[0] < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=1)))


def flown_distance(times_s: npt.ArrayLike, positions: npt.ArrayLike, max_speed_m_s: float) -> float:
    """Horizontal length (m) of a path sampled at ``times_s``, leaving out any step faster than ``max_speed_m_s``:
    such a step is a jump of the reported position (a simulated respawn, an estimator reset), not flight."""
    t = np.asarray(times_s, dtype=np.float64)
    xy = np.asarray(positions, dtype=np.float64)
    if xy.ndim != 2 or xy.shape[0] < 2 or t.shape != (xy.shape[0],):
        return 0.0
    keep = np.all(np.isfinite(xy[:, :2]), axis=1) & np.isfinite(t)
    t, xy = t[keep], xy[keep, :2]
    if xy.shape[0] < 2:
        return 0.0
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    dt = np.maximum(np.diff(t), 1e-3)
    return float(np.sum(steps[steps / dt <= max_speed_m_s]))


def energy_per_metre(energy_wh: float | None, distance_m: float) -> float | None:
    """Wh/m, or None when nothing was flown (or energy is unknown)."""
    if energy_wh is None or not math.isfinite(energy_wh) or distance_m <= 1e-6:
        return None
    return energy_wh / distance_m


def wobble_count(
    actions: Sequence[int],
    positions: npt.ArrayLike | None = None,
    config: WobbleConfig | None = None,
) -> int:
    """Number of wobbles in an action sequence.

    ``positions[i]`` is the position *before* action ``i``; with N actions, N or N + 1 rows may be
    given (the last row then being the position after the final action). Without positions only the
    switch count decides.
    """
    cfg = config or WobbleConfig()
    acts = [int(a) for a in actions]
    pts = None if positions is None else np.asarray(positions, dtype=np.float64)
    count = 0
    i = 0
    n = len(acts)
    while i < n:
        if acts[i] == Action.STRAIGHT:
            i += 1
            continue
        j = i
        switches = 0
        while j + 1 < n and acts[j + 1] != Action.STRAIGHT:
            if acts[j + 1] != acts[j]:
                switches += 1
            j += 1
        if switches >= cfg.min_switches and _displacement_ok(pts, i, j + 1, cfg.max_displacement_m):
            count += 1
        i = j + 1
    return count


def _displacement_ok(pts: npt.NDArray[np.float64] | None, start: int, end: int, limit: float) -> bool:
    if pts is None:
        return True
    end = min(end, pts.shape[0] - 1)
    a, b = pts[start, :2], pts[end, :2]
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return True
    return float(np.linalg.norm(b - a)) <= limit


def flight_metrics(
    actions: Sequence[int],
    positions: npt.ArrayLike,
    energy_wh: float | None,
    wobble: WobbleConfig | None = None,
) -> FlightMetrics:
    """All metrics of one flight at once: the single entry point for evaluation and bag analysis."""
    length = path_length(positions)
    return FlightMetrics(
        steps=len(actions),
        path_length_m=length,
        energy_wh=energy_wh,
        energy_wh_per_m=energy_per_metre(energy_wh, length),
        wobble_count=wobble_count(actions, positions, wobble),
    )
