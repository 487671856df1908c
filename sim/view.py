"""``uav-oa sim view``: PNGs a person looks at to check a world.

A top-down map (walls, boxes, poles, horizontal structures, people, spawn region, goal and a flown
trajectory coloured by action) and the camera's RGB and depth at a few poses along that flight.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import gymnasium
import matplotlib
import numpy as np

from flight.actions import Action
from flight.policy import make_baseline
from sim.depth_color import depth_to_color
from sim.env import UavOAEnv

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Circle, Polygon, Rectangle

ACTION_COLORS = {Action.STRAIGHT: "tab:green", Action.LEFT: "tab:blue", Action.RIGHT: "tab:red"}


@dataclass(frozen=True)
class ViewConfig:
    """What ``sim view`` draws."""

    world: str = "Env-6"
    """World name (e.g. Env-1, Train-03) or a path to a world TOML file."""
    out: Path = Path("uav-oa-view")
    """Output folder for the PNGs."""
    policy: str = "random"
    """Baseline that flies the drawn trajectory: random or straight."""
    steps: int = 300
    """Longest flight drawn (steps of 0.2 s); it ends earlier at a collision."""
    poses: int = 4
    """Camera snapshots taken along the flight."""
    seed: int = 0
    """Seed of the episode and of the random policy."""
    camera_width: int = 320
    camera_height: int = 240


@dataclass
class Flight:
    """One flown episode: positions (N+1, 3), yaws (N+1,), actions (N,), whether it collided."""

    positions: np.ndarray
    yaws: np.ndarray
    actions: list[int]
    collided: bool
    frames: list[tuple[int, np.ndarray, np.ndarray]]


def fly(env: Any, cfg: ViewConfig, snap_at: set[int] | None = None) -> Flight:
    """Fly one episode with a baseline policy, grabbing camera frames before the steps in ``snap_at``.

    Without ``snap_at`` the episode is flown twice (it is deterministic for a seed): once to learn
    its length, then again with snapshots evenly spaced over it, the last one at the end.
    """
    if snap_at is None:
        length = len(fly(env, cfg, snap_at=set()).actions)
        snap_at = set(np.linspace(0, length, cfg.poses).round().astype(int).tolist())
    policy = make_baseline(cfg.policy, seed=cfg.seed)
    obs, info = env.reset(seed=cfg.seed)
    base = env.unwrapped
    positions = [info["position"]]
    yaws = [info["yaw"]]
    actions: list[int] = []
    frames: list[tuple[int, np.ndarray, np.ndarray]] = []
    collided = False
    for step in range(cfg.steps):
        if step in snap_at:
            rgb, depth = base.render_camera(cfg.camera_width, cfg.camera_height)
            frames.append((step, rgb, depth))
        action = int(policy.act(obs))
        obs, _r, terminated, truncated, info = env.step(action)
        actions.append(action)
        positions.append(info["position"])
        yaws.append(info["yaw"])
        if terminated or truncated:
            collided = bool(info["collision"])
            break
    if len(actions) in snap_at:
        rgb, depth = base.render_camera(cfg.camera_width, cfg.camera_height)
        frames.append((len(actions), rgb, depth))
    return Flight(np.asarray(positions), np.asarray(yaws), actions, collided, frames)


def draw_map(world: Any, flight: Flight | None, path: Path, crowd_positions: np.ndarray | None = None) -> None:
    """Top-down map of a world (and a flight) as PNG."""
    band = (0.9, 1.5)
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    for b in world.boxes:
        c, s = math.cos(math.radians(b.yaw_deg)), math.sin(math.radians(b.yaw_deg))
        hx, hy = b.size[0] / 2, b.size[1] / 2
        corners = [(b.center[0] + c * u - s * v, b.center[1] + s * u + c * v) for u, v in
                   ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
        z0, z1 = b.center[2] - b.size[2] / 2, b.center[2] + b.size[2] / 2
        in_band = z0 < band[1] and z1 > band[0]
        horizontal = b.kind in ("table", "signboard", "shelf", "fan") or (z0 > 0.3)
        face = tuple(b.material.color) if in_band else "none"
        ax.add_patch(Polygon(corners, closed=True, facecolor=face, edgecolor="k" if in_band else "gray",
                             hatch="//" if horizontal else None, lw=0.8, alpha=0.9 if in_band else 0.5))
    for cyl in world.cylinders:
        in_band = cyl.z_min < band[1] and cyl.z_max > band[0]
        ax.add_patch(Circle(cyl.center, cyl.radius, facecolor=tuple(cyl.material.color) if in_band else "none",
                            edgecolor="k" if in_band else "gray", hatch="xx" if cyl.z_min > 0.3 else None, lw=0.8))
    for sph in world.spheres:
        ax.add_patch(Circle(sph.center[:2], sph.radius, facecolor=tuple(sph.material.color), edgecolor="k"))
    people = crowd_positions if crowd_positions is not None else np.array([h.start for h in world.humans])
    for i, h in enumerate(world.humans):
        ax.add_patch(Circle(tuple(people[i]), h.body_radius_m, facecolor="orange", edgecolor="k", lw=1.0))
    sp = world.spawn
    ax.add_patch(Rectangle((sp.x[0], sp.y[0]), sp.x[1] - sp.x[0], sp.y[1] - sp.y[0], fill=False, ls="--",
                           edgecolor="tab:purple", lw=1.2, label="spawn region"))
    if world.goal is not None:
        ax.add_patch(Circle((world.goal.x, world.goal.y), world.goal.radius_m, fill=False, edgecolor="gold", lw=2,
                            label="goal"))
    if flight is not None and len(flight.positions) > 1:
        p = flight.positions
        for i, a in enumerate(flight.actions):
            ax.plot(p[i : i + 2, 0], p[i : i + 2, 1], color=ACTION_COLORS[Action(a)], lw=2)
        ax.plot(p[0, 0], p[0, 1], "o", color="k", ms=6, label="start")
        ax.plot(p[-1, 0], p[-1, 1], "X" if flight.collided else "s", color="k", ms=9,
                label="collision" if flight.collided else "end")
        for a, col in ACTION_COLORS.items():
            ax.plot([], [], color=col, lw=2, label=a.name.lower())
    x0, x1, y0, y1 = world.bounds()
    ax.set_xlim(x0 - 0.5, x1 + 0.5)
    ax.set_ylim(y0 - 0.5, y1 + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    title = f"{world.name}  ({world.primitive_count} primitives, {len(world.humans)} people)"
    if flight is not None:
        title += f"\n{len(flight.actions)} steps, {'collided' if flight.collided else 'no collision'}"
    ax.set_title(title + "\nfilled: obstacle in the flight band 0.9-1.5 m; hatched: raised structure")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


@dataclass(frozen=True)
class ViewSummary:
    """What ``uav-oa sim view`` flew and wrote (``--json``: :meth:`as_dict`, keys in this order)."""

    world: str
    primitives: int
    steps: int
    collided: bool
    files: list[str]
    """The PNGs written: the map, each camera frame's RGB and depth, the contact sheet."""

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def run(cfg: ViewConfig) -> ViewSummary:
    """Write the PNGs; returns a summary (also printed as one JSON line)."""
    env = gymnasium.make("UavOA/World-v0", world=cfg.world)
    base: UavOAEnv = env.unwrapped  # type: ignore[assignment]
    try:
        flight = fly(env, cfg)
        files = []
        cfg.out.mkdir(parents=True, exist_ok=True)  # only now: a world that fails to load leaves no folder
        map_path = cfg.out / "map.png"
        draw_map(base.world, flight, map_path, base.crowd.positions.copy())
        files.append(str(map_path))
        for step, rgb, depth in flight.frames:
            rgb_path = cfg.out / f"camera_{step:04d}_rgb.png"
            depth_path = cfg.out / f"camera_{step:04d}_depth.png"
            cv2.imwrite(str(rgb_path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            cv2.imwrite(str(depth_path), cv2.cvtColor(depth_to_color(depth), cv2.COLOR_RGB2BGR))
            files += [str(rgb_path), str(depth_path)]
        sheet = _contact_sheet(flight)
        sheet_path = cfg.out / "cameras.png"
        cv2.imwrite(str(sheet_path), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
        files.append(str(sheet_path))
    finally:
        env.close()
    summary = ViewSummary(world=base.world.name, primitives=base.world.primitive_count, steps=len(flight.actions),
                          collided=flight.collided, files=files)
    print(f"wrote {len(files)} PNGs to {cfg.out}/ (map.png, cameras.png, ...)", file=sys.stderr)
    return summary


def _contact_sheet(flight: Flight) -> np.ndarray:
    rows = []
    for _step, rgb, depth in flight.frames:
        rows.append(np.concatenate([rgb, depth_to_color(depth)], axis=1))
    return np.concatenate(rows, axis=0) if rows else np.zeros((8, 8, 3), np.uint8)


def main(cfg: ViewConfig, as_json: bool = False) -> int:
    """Entry point of ``uav-oa sim view``."""
    summary = run(cfg)
    if as_json:
        print(json.dumps(summary.as_dict()))
    else:
        print(f"{summary.world}: {summary.primitives} primitives; flew {summary.steps} steps "
              f"({'collided' if summary.collided else 'no collision'})")
        for f in summary.files:
            print(f"  {f}")
    return 0
