"""Flight metrics from a bag's time series (pure: no I/O).

Path length, Wh/m and the wobble count come from :mod:`flight.metrics` (the same code the evaluation
uses). Everything is ``None`` where the bag cannot tell (no odometry, no battery, no depth, ...).

* flight window: from arming to disarm (our ``armed`` events, else a MAVROS ``mavros_msgs/State`` topic):
  path, speed, altitude and energy are measured inside it only, so the estimator's jumps on the ground
  before take-off and its drift after landing do not count (``flight_window_s``; what was left out is
  ``flight_window``); the whole bag where it records no arming;
* altitude: above the take-off point where the bag records it (``uav-oa fly``), else the odometry's z;
* rangefinder: its readings in the flight window (slant range, not corrected for tilt: at the 10-20 degrees
  of an avoiding quadrotor that reads 2-6 % long); the height disagreement is |altitude - rangefinder| at
  each reading (the altitude interpolated, never extrapolated): how far PX4's estimate drifted from what the
  altitude hold followed (``uav-oa fly`` holds the rangefinder's height, :mod:`flight.height`);
* duration: first to last log time of the bag;
* camera fps: frames / span of the camera topic; a *gap* is an interval longer than
  ``gap_factor`` x the median interval (and at least ``min_gap_s``);
* path length: horizontal polyline of the positions (odometry, else pose); ``path_length_3d_m`` the 3-D one;
* speed: horizontal norm of the world-frame velocity (3-D norm of a body-frame one), else from
  differentiated positions taken at least ``speed_window_s`` (0.1 s) apart, so bursts of samples
  microseconds apart (motion capture) do not turn position noise into hundreds of m/s;
* yaw rate: differentiated unwrapped yaw (the histogram's unit is deg/s; ROS sign: positive = left);
* actions: our action topic, else inferred from the commands' yaw rate
  (:func:`~gcs_plugin.analysis.series.action_from_twist`); the wobble count takes the position at
  each action time (interpolated);
* energy: the integral (trapezoid, over log time) of ``voltage x max(-current, 0)``: the ROS
  convention has current negative while discharging, and only discharge counts; Wh/m divides by the
  path length;
* minimum clearance: the smallest valid depth (finite, > 0) of any depth frame;
* collisions, failsafes: our events (``kind`` = collision / failsafe);
* latency: our commands' log time minus their ``header.stamp`` (the decision frame's receive time).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from bags import topics
from flight.actions import Action
from flight.metrics import WobbleConfig, energy_per_metre, path_length, wobble_count
from gcs_plugin.analysis.series import F64, I64, FlightData

YAW_RATE_EDGES_DEG_S = (-180.0, -90.0, -60.0, -30.0, -15.0, -5.0, 5.0, 15.0, 30.0, 60.0, 90.0, 180.0)


@dataclass(frozen=True)
class MetricsConfig:
    """Parameters of the bag metrics."""

    gap_factor: float = 2.0
    """A camera interval longer than this many median intervals is a gap."""
    min_gap_s: float = 0.05
    """... and longer than this (s)."""
    yaw_rate_edges_deg_s: tuple[float, ...] = YAW_RATE_EDGES_DEG_S
    """Bin edges of the yaw-rate histogram (deg/s); rates outside go to the outer bins."""
    wobble: WobbleConfig = field(default_factory=WobbleConfig)
    """The wobble definition of :mod:`flight.metrics`."""
    speed_window_s: float = 0.1
    """Speed from positions: the shortest time between the two positions of one difference (s)."""


@dataclass(frozen=True)
class Gap:
    """A camera gap: it starts ``t_s`` after the bag's start and lasts ``gap_s``."""

    t_s: float
    gap_s: float


@dataclass(frozen=True)
class BagMetrics:
    """What one bag measured; ``None`` where the bag cannot tell."""

    duration_s: float | None
    messages: int
    camera_frames: int | None
    camera_fps: float | None
    camera_gaps: int | None
    camera_max_gap_s: float | None
    gaps: tuple[Gap, ...]
    depth_frames: int | None
    commands: int | None
    command_rate_hz: float | None
    path_length_m: float | None
    speed_mean_m_s: float | None
    speed_max_m_s: float | None
    altitude_min_m: float | None
    altitude_mean_m: float | None
    altitude_max_m: float | None
    yaw_rate_histogram: dict[str, list[float]] | None
    action_histogram: dict[str, int] | None
    action_source: str | None
    wobble_count: int | None
    energy_wh: float | None
    energy_wh_per_m: float | None
    min_clearance_m: float | None
    min_clearance_t_s: float | None
    collisions: int | None
    failsafes: tuple[dict[str, Any], ...] | None
    latency_ms_p50: float | None
    latency_ms_p99: float | None
    latency_ms_mean: float | None
    latency_ms_max: float | None
    path_length_3d_m: float | None = None
    flight_window_s: tuple[float, float] | None = None
    """First arming to last disarm, in seconds from the bag's start; None where the bag records no arming."""
    flight_window: dict[str, Any] | None = None
    """The armed intervals, where the window came from, and what was left out (seconds, odometry messages)."""
    rangefinder_readings: int | None = None
    """Downward rangefinder readings in the flight window (None: the bag has no rangefinder topic)."""
    rangefinder_min_m: float | None = None
    rangefinder_median_m: float | None = None
    height_disagreement_p95_m: float | None = None
    """95th percentile of |altitude - rangefinder| over the readings (None without both)."""
    height_disagreement_max_m: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples as lists)."""
        out = asdict(self)
        out["gaps"] = [asdict(g) for g in self.gaps]
        out["failsafes"] = None if self.failsafes is None else list(self.failsafes)
        return out


def _span_rate(t: I64) -> float | None:
    if t.size < 2 or t[-1] <= t[0]:
        return None
    return float((t.size - 1) / ((t[-1] - t[0]) * 1e-9))


def camera_gaps(data: FlightData, config: MetricsConfig) -> tuple[Gap, ...]:
    """The camera's gaps (see :class:`MetricsConfig`)."""
    t = np.sort(data.camera_t)
    if t.size < 3:
        return ()
    dt = np.diff(t).astype(np.float64) * 1e-9
    limit = max(config.gap_factor * float(np.median(dt)), config.min_gap_s)
    rel = data.rel(t[:-1])
    return tuple(Gap(float(rel[i]), float(dt[i])) for i in np.flatnonzero(dt > limit))


def speeds(data: FlightData, window_s: float = 0.1) -> tuple[I64, F64]:
    """(times, horizontal speed m/s) as described in the module docstring (positions over >= ``window_s``)."""
    if data.velocity_t.size:
        v = data.velocity
        s = np.linalg.norm(v[:, :2] if data.velocity_world else v, axis=1)
        return data.velocity_t, s
    if data.position_t.size >= 2:
        keep = _spaced(data.position_t, round(window_s * 1e9))
        t, p = data.position_t[keep], data.position[keep, :2]
        dt = np.diff(t).astype(np.float64) * 1e-9
        d = np.linalg.norm(np.diff(p, axis=0), axis=1)
        ok = dt > 0
        return t[1:][ok], d[ok] / dt[ok]
    return np.zeros(0, np.int64), np.zeros(0)


def _spaced(t: I64, spacing_ns: int) -> I64:
    """Indices of samples at least ``spacing_ns`` apart (greedy from the first): positions a few microseconds
    apart (motion capture bursts) divide their noise by almost nothing, so speed is taken over a window."""
    keep = [0]
    while True:
        j = int(np.searchsorted(t, t[keep[-1]] + spacing_ns, side="left"))
        if j >= t.size:
            return np.asarray(keep, np.int64)
        keep.append(j)


def yaw_rates(data: FlightData) -> tuple[I64, F64]:
    """(times, yaw rate rad/s): differentiated unwrapped yaw, else the twists' ``angular.z``."""
    if data.yaw.size >= 2:
        dt = np.diff(data.position_t).astype(np.float64) * 1e-9
        dyaw = np.diff(np.unwrap(data.yaw))
        ok = dt > 0
        return data.position_t[1:][ok], dyaw[ok] / dt[ok]
    finite = np.isfinite(data.angular_z)
    return data.velocity_t[finite], data.angular_z[finite]


def energy_wh(data: FlightData) -> float | None:
    """Discharged energy (Wh): the integral of ``V x max(-I, 0)`` over log time; None without data."""
    if data.battery_t.size < 2:
        return None
    ok = np.isfinite(data.voltage) & np.isfinite(data.current)
    if ok.sum() < 2:
        return None
    t = data.battery_t[ok].astype(np.float64) * 1e-9
    power = data.voltage[ok] * np.maximum(-data.current[ok], 0.0)
    return float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)) / 3600.0)


def positions_at(data: FlightData, t_ns: I64) -> F64 | None:
    """Positions interpolated at the given times, or None without positions."""
    if data.position_t.size == 0:
        return None
    x = data.position_t.astype(np.float64)
    q = t_ns.astype(np.float64)
    return np.stack([np.interp(q, x, data.position[:, k]) for k in range(3)], axis=1)


def latencies_ms(data: FlightData) -> F64:
    """Frame -> command latencies (ms) of our commands (log time - header stamp)."""
    if data.kinds.get("command") != topics.CMD_VEL.name or data.command_t.size == 0:
        return np.zeros(0)
    ok = data.command_stamp > 0
    return (data.command_t[ok] - data.command_stamp[ok]).astype(np.float64) * 1e-6


def armed_intervals(data: FlightData) -> list[tuple[int, int]]:
    """(arm, disarm) log times of each armed stretch; one still armed at the end runs to the bag's end."""
    out: list[tuple[int, int]] = []
    start: int | None = None
    for t, armed in zip(data.armed_t.tolist(), data.armed.tolist(), strict=True):
        if armed and start is None:
            start = t
        elif not armed and start is not None:
            out.append((start, t))
            start = None
    if start is not None:
        out.append((start, max(start, data.end_ns if data.end_ns is not None else start)))
    return out


def _inside(t: I64, intervals: list[tuple[int, int]]) -> npt.NDArray[np.bool_]:
    mask = np.zeros(t.shape, bool)
    for a, b in intervals:
        mask |= (t >= a) & (t <= b)
    return mask


def in_flight_window(data: FlightData) -> tuple[FlightData, dict[str, Any] | None]:
    """``data`` with its motion, altitude and battery series cut to the armed intervals, and what was cut."""
    intervals = armed_intervals(data)
    if not intervals:
        return data, None
    keep_p = _inside(data.position_t, intervals)
    keep_v = _inside(data.velocity_t, intervals)
    keep_a = _inside(data.altitude_t, intervals)
    keep_b = _inside(data.battery_t, intervals)
    keep_r = _inside(data.rangefinder_t, intervals)
    cut = replace(
        data,
        position_t=data.position_t[keep_p], position=data.position[keep_p],
        yaw=data.yaw[keep_p] if data.yaw.size == keep_p.size else data.yaw,
        velocity_t=data.velocity_t[keep_v], velocity=data.velocity[keep_v],
        angular_z=data.angular_z[keep_v] if data.angular_z.size == keep_v.size else data.angular_z,
        altitude_t=data.altitude_t[keep_a], altitude=data.altitude[keep_a],
        battery_t=data.battery_t[keep_b], voltage=data.voltage[keep_b], current=data.current[keep_b],
        percentage=data.percentage[keep_b],
        rangefinder_t=data.rangefinder_t[keep_r], rangefinder_m=data.rangefinder_m[keep_r],
    )
    armed_s = sum(b - a for a, b in intervals) * 1e-9
    span = None if data.start_ns is None or data.end_ns is None else (data.end_ns - data.start_ns) * 1e-9
    info = {
        "source": data.armed_source,
        "intervals_s": [[float(data.rel([a])[0]), float(data.rel([b])[0])] for a, b in intervals],
        "armed_s": armed_s,
        "left_out_s": None if span is None else max(0.0, span - armed_s),
        "left_out_odometry": int((~keep_p).sum()),
    }
    return cut, info


def takeoff_z(data: FlightData) -> float:
    """The altitude series' value at the take-off point (0 where the bag does not record it): altitudes are
    reported above the take-off point, not the estimator's origin."""
    if data.ground_z_m is not None and data.kinds.get("odometry") == topics.ODOMETRY.name:
        return data.ground_z_m
    return 0.0


def height_disagreement(altitude_t: I64, altitude_m: F64, range_t: I64, range_m: F64) -> F64:
    """|altitude - rangefinder| at each reading inside the altitude series' span (pure)."""
    ok = np.isfinite(altitude_m)
    at, am = altitude_t[ok], altitude_m[ok]
    if at.size < 2 or range_t.size == 0:
        return np.zeros(0, dtype=np.float64)
    order = np.argsort(at, kind="stable")
    at, am = at[order], am[order]
    inside = (range_t >= at[0]) & (range_t <= at[-1])
    est = np.interp(range_t[inside].astype(np.float64), at.astype(np.float64), am)
    return np.abs(est - range_m[inside])


def _path_in(data: FlightData, intervals: list[tuple[int, int]] | None, dims: int) -> float:
    """Path length over each interval separately (the ground between two flights is not a path)."""
    pieces = [data.position] if not intervals else [
        data.position[(data.position_t >= a) & (data.position_t <= b)] for a, b in intervals]
    total = 0.0
    for pts in pieces:
        if dims == 2:
            total += path_length(pts)
        else:
            ok = pts[np.all(np.isfinite(pts), axis=1)]
            total += float(np.sum(np.linalg.norm(np.diff(ok, axis=0), axis=1))) if len(ok) > 1 else 0.0
    return total


def compute(data: FlightData, config: MetricsConfig | None = None) -> BagMetrics:
    """Every metric of :class:`BagMetrics` for one recording."""
    cfg = config or MetricsConfig()
    has = data.kinds
    duration = None if data.start_ns is None or data.end_ns is None else (data.end_ns - data.start_ns) * 1e-9
    gaps = camera_gaps(data, cfg) if "camera" in has else ()
    intervals = armed_intervals(data)
    data, window = in_flight_window(data)
    length = _path_in(data, intervals, 2) if data.position_t.size else None
    length_3d = _path_in(data, intervals, 3) if data.position_t.size else None
    _, spd = speeds(data, cfg.speed_window_s)
    _, rates = yaw_rates(data)
    yaw_hist = None
    if rates.size:
        edges = np.asarray(cfg.yaw_rate_edges_deg_s, dtype=np.float64)
        counts, _ = np.histogram(np.clip(np.degrees(rates), edges[0], edges[-1]), bins=edges)
        yaw_hist = {"edges_deg_s": [float(e) for e in edges], "counts": [float(c) for c in counts]}
    actions = [int(a) for a in data.actions]
    action_hist = {a.name: actions.count(int(a)) for a in Action} if data.action_source else None
    wobbles = None
    if data.action_source:
        wobbles = wobble_count(actions, positions_at(data, data.action_t), cfg.wobble)
    energy = energy_wh(data)
    clearance = clearance_t = None
    finite = np.isfinite(data.depth_min_m)
    if finite.any():
        i = int(np.argmin(np.where(finite, data.depth_min_m, np.inf)))
        clearance, clearance_t = float(data.depth_min_m[i]), float(data.rel(data.depth_t[i : i + 1])[0])
    collisions = failsafes = None
    if "events" in has:
        collisions = sum(e.kind == "collision" for e in data.events)
        failsafes = tuple(
            {"t_s": float(data.rel([e.t_ns])[0]), "message": e.message, **e.values}
            for e in data.events
            if e.kind == "failsafe"
        )
    lat = latencies_ms(data)
    alt = data.altitude[np.isfinite(data.altitude)]
    ground = takeoff_z(data)
    alt = alt - ground
    rng = data.rangefinder_m
    disagree = height_disagreement(data.altitude_t, data.altitude - ground, data.rangefinder_t, rng)
    return BagMetrics(
        duration_s=duration,
        messages=int(sum(data.topic_counts.values())),
        camera_frames=int(data.camera_t.size) if "camera" in has else None,
        camera_fps=_span_rate(np.sort(data.camera_t)) if "camera" in has else None,
        camera_gaps=len(gaps) if "camera" in has else None,
        camera_max_gap_s=max((g.gap_s for g in gaps), default=0.0) if "camera" in has else None,
        gaps=gaps,
        depth_frames=int(data.depth_t.size) if "depth" in has else None,
        commands=int(data.command_t.size) if "command" in has else None,
        command_rate_hz=_span_rate(data.command_t) if "command" in has else None,
        path_length_m=length,
        speed_mean_m_s=float(np.mean(spd)) if spd.size else None,
        speed_max_m_s=float(np.max(spd)) if spd.size else None,
        altitude_min_m=float(alt.min()) if alt.size else None,
        altitude_mean_m=float(alt.mean()) if alt.size else None,
        altitude_max_m=float(alt.max()) if alt.size else None,
        yaw_rate_histogram=yaw_hist,
        action_histogram=action_hist,
        action_source=data.action_source,
        wobble_count=wobbles,
        energy_wh=energy,
        energy_wh_per_m=energy_per_metre(energy, length) if length is not None else None,
        min_clearance_m=clearance,
        min_clearance_t_s=clearance_t,
        collisions=collisions,
        failsafes=failsafes,
        latency_ms_p50=float(np.percentile(lat, 50)) if lat.size else None,
        latency_ms_p99=float(np.percentile(lat, 99)) if lat.size else None,
        latency_ms_mean=float(np.mean(lat)) if lat.size else None,
        latency_ms_max=float(np.max(lat)) if lat.size else None,
        path_length_3d_m=length_3d,
        flight_window_s=None if window is None else (window["intervals_s"][0][0], window["intervals_s"][-1][1]),
        flight_window=window,
        rangefinder_readings=int(rng.size) if "rangefinder" in has else None,
        rangefinder_min_m=float(rng.min()) if rng.size else None,
        rangefinder_median_m=float(np.median(rng)) if rng.size else None,
        height_disagreement_p95_m=float(np.percentile(disagree, 95)) if disagree.size else None,
        height_disagreement_max_m=float(disagree.max()) if disagree.size else None,
    )
