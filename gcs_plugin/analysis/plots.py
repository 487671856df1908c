"""PNG plots of a flight bag (matplotlib, headless).

``trajectory.png`` top-down path coloured by action; ``altitude_speed.png``; ``actions.png`` action and
command timeline; ``q_attention.png`` Q-values and attention weights over time (our bags); ``frames.png``
a strip of camera frames with their depth (predicted by the replay's depth source, else the bag's depth
topic) at chosen times. Each plot is written only where the bag has its data.
"""

from __future__ import annotations

import bisect
import contextlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from bags.images import decode_image, stamp_ns
from bags.reader import Bag
from flight.actions import Action
from gcs_plugin.analysis.errors import AnalysisError
from gcs_plugin.analysis.metrics import speeds, takeoff_z
from gcs_plugin.analysis.replay import DepthFn
from gcs_plugin.analysis.series import F32, U8, FlightData, decode_depth, iter_frames

ACTION_COLOURS = {Action.STRAIGHT: "tab:blue", Action.LEFT: "tab:green", Action.RIGHT: "tab:red"}


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _actions_at(data: FlightData, t_ns: np.ndarray) -> np.ndarray:
    if data.action_t.size == 0:
        return np.full(t_ns.shape, -1)
    idx = np.searchsorted(data.action_t, t_ns, side="right") - 1
    return np.where(idx >= 0, data.actions[np.clip(idx, 0, None)], -1)


def trajectory(data: FlightData, path: Path) -> Path | None:
    """Top-down trajectory (x east, y north) coloured by the action in force."""
    if data.position_t.size < 2:
        return None
    fig, ax = plt.subplots(figsize=(6, 6))
    xy = data.position[:, :2]
    ax.plot(xy[:, 0], xy[:, 1], color="0.8", lw=1, zorder=1)
    acts = _actions_at(data, data.position_t)
    for action, colour in ACTION_COLOURS.items():
        sel = acts == int(action)
        if sel.any():
            ax.scatter(xy[sel, 0], xy[sel, 1], s=6, color=colour, label=action.name, zorder=2)
    ax.scatter(xy[0, 0], xy[0, 1], marker="o", s=60, color="k", label="start", zorder=3)
    ax.scatter(xy[-1, 0], xy[-1, 1], marker="s", s=60, color="k", label="end", zorder=3)
    for e in data.events:
        if e.kind in ("collision", "failsafe"):
            p = np.array([np.interp(e.t_ns, data.position_t, data.position[:, k]) for k in range(2)])
            ax.scatter(p[0], p[1], marker="x", s=80, color="m", zorder=4)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best", fontsize=8)
    ax.set_title("trajectory (colour: action)")
    return _save(fig, path)


def altitude_speed(data: FlightData, path: Path) -> Path | None:
    """Height (PX4's estimate above the take-off point, and the downward rangefinder) and speed over time."""
    st, spd = speeds(data)
    if data.altitude_t.size == 0 and st.size == 0:
        return None
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    if data.altitude_t.size:
        a1.plot(data.rel(data.altitude_t), data.altitude - takeoff_z(data), color="tab:purple", label="estimate")
    if data.rangefinder_t.size:
        a1.plot(data.rel(data.rangefinder_t), data.rangefinder_m, ".", color="tab:green", markersize=2,
                label="rangefinder")
        a1.legend(loc="upper right", fontsize=8)
    a1.set_ylabel("height (m)")
    if st.size:
        a2.plot(data.rel(st), spd, color="tab:orange")
    a2.set_ylabel("speed (m/s)")
    a2.set_xlabel("time (s)")
    return _save(fig, path)


def action_timeline(data: FlightData, path: Path) -> Path | None:
    """Actions (step plot) and commanded forward speed and yaw rate over time."""
    if data.action_t.size == 0 and data.command_t.size == 0:
        return None
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    if data.action_t.size:
        a1.step(data.rel(data.action_t), data.actions, where="post", color="k")
        a1.set_yticks([int(a) for a in Action], [a.name for a in Action])
    a1.set_title(f"actions ({data.action_source})")
    if data.command_t.size:
        t = data.rel(data.command_t)
        a2.plot(t, data.command[:, 0], label="forward (m/s)")
        a2.plot(t, np.degrees(data.command[:, 3]), label="yaw rate (deg/s, + left)")
        a2.legend(fontsize=8)
    a2.set_xlabel("time (s)")
    return _save(fig, path)


def q_attention(data: FlightData, path: Path) -> Path | None:
    """Q-values (lines) and attention weights (image: window slot x time) over time."""
    if data.q_t.size == 0 and data.attention_t.size == 0:
        return None
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    if data.q_t.size:
        t = data.rel(data.q_t)
        for k in range(data.q_values.shape[1]):
            label = Action(k).name if k < len(Action) else str(k)
            a1.plot(t, data.q_values[:, k], label=label, color=ACTION_COLOURS.get(Action(k)) if k < 3 else None)
        a1.legend(fontsize=8)
    a1.set_ylabel("Q")
    if data.attention_t.size:
        t = data.rel(data.attention_t)
        a2.imshow(
            data.attention.T, aspect="auto", origin="lower", cmap="viridis",
            extent=(float(t[0]), float(t[-1]) if t.size > 1 else float(t[0]) + 1, -0.5,
                    data.attention.shape[1] - 0.5),
        )
    a2.set_ylabel("window slot (0 = oldest)")
    a2.set_xlabel("time (s)")
    return _save(fig, path)


def frame_strip(
    bag: Bag, data: FlightData, path: Path, times_s: Sequence[float] | None = None,
    depth_fn: DepthFn | None = None, count: int = 5,
) -> Path | None:
    """Camera frames at ``times_s`` (default: ``count`` evenly spaced) over their depth."""
    topic = data.kinds.get("camera")
    if topic is None or data.camera_t.size == 0:
        return None
    rel = data.rel(data.camera_t)
    wanted = list(times_s) if times_s else list(np.linspace(rel[0], rel[-1], count))
    picks = sorted({int(np.argmin(np.abs(rel - t))) for t in wanted})
    frames: dict[int, tuple[int, U8]] = {}
    for i, (_, stamp, msg) in enumerate(iter_frames(bag, topic)):
        if i in picks:
            with contextlib.suppress(ValueError):  # an undecodable frame is left out
                frames[i] = (stamp, decode_image(msg))
        if i >= picks[-1]:
            break
    picks = [i for i in picks if i in frames]
    if not picks:
        return None
    depths = _depths_for(bag, data, frames, depth_fn)
    n = len(picks)
    rows = 2 if depths else 1
    fig, axes = plt.subplots(rows, n, figsize=(2.6 * n, 2.2 * rows), squeeze=False)
    for col, i in enumerate(picks):
        ax = axes[0][col]
        ax.imshow(frames[i][1])
        ax.set_title(f"t={rel[i]:.2f} s", fontsize=8)
        ax.axis("off")
        if depths:
            dax = axes[1][col]
            d = depths.get(i)
            if d is not None:
                dax.imshow(np.where(np.isfinite(d), d, np.nan), cmap="magma_r")
            dax.axis("off")
    return _save(fig, path)


def _depths_for(
    bag: Bag, data: FlightData, frames: dict[int, tuple[int, U8]], depth_fn: DepthFn | None
) -> dict[int, F32]:
    if depth_fn is not None:
        return {i: np.asarray(depth_fn(rgb), dtype=np.float32) for i, (_, rgb) in frames.items()}
    topic = data.kinds.get("depth")
    if topic is None:
        return {}
    stamps = {i: s for i, (s, _) in frames.items()}
    recorded = [(stamp_ns(msg) or ts, msg) for ts, msg in bag.messages(topic)]
    recorded.sort(key=lambda r: r[0])
    keys = [k for k, _ in recorded]
    out = {}
    for i, s in stamps.items():
        j = max(bisect.bisect_right(keys, s) - 1, 0)
        if recorded:
            out[i] = decode_depth(recorded[j][1])
    return out


def write_plots(
    bag: Bag, data: FlightData, folder: Path, times_s: Sequence[float] | None = None,
    depth_fn: DepthFn | None = None,
) -> list[Path]:
    """Every plot the bag allows into ``folder`` (created); the paths written."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise AnalysisError(f"--plots {folder}: cannot create the folder: {err}") from err
    written = [
        trajectory(data, folder / "trajectory.png"),
        altitude_speed(data, folder / "altitude_speed.png"),
        action_timeline(data, folder / "actions.png"),
        q_attention(data, folder / "q_attention.png"),
        frame_strip(bag, data, folder / "frames.png", times_s, depth_fn),
    ]
    return [p for p in written if p is not None]
