"""The attention figure: DARQN's weights over its last L frames while a person crosses in front.

The paper shows the temporal attention over the 10 remembered depth maps at a moment a person walks
across the drone's path in the cafe world. We fly the DARQN in ``Env-6`` (our people world, a test
world), with the same depth the evaluation uses, and keep the first step where a person is *crossing*:
ahead of the drone (``forward_m``), near its path (``lateral_m``) and walking across it (the person's
heading at least ``crossing_deg`` from the drone's). The figure puts the L depth frames (oldest left) over
a bar of their attention weights; the JSON beside it holds the numbers. If no crossing happens within
the step budget, the step with the nearest person ahead is used and the output says so.

Geometry is pure (:func:`crossing_score`) and unit-tested; the flight is :func:`sim.episodes.fly_episodes`
with a policy that watches the people as it decides (:class:`CrossingWatch`) and a step hook that ends the
flight at the first crossing.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import torch

from models.control.checkpoints import load_policy
from models.control.incremental import IncrementalPolicy
from models.onnx_runtime import DEFAULT_BACKEND
from models.shipped import shipped_weights
from sim.env import EnvConfig, UavOAEnv
from sim.episodes import evaluation_episode_seed, fly_episodes
from sim.wrappers import DepthNoise

matplotlib.use("Agg")
import matplotlib.pyplot as plt

L_DEFAULT = 10


@dataclass(frozen=True)
class CrossingRule:
    """When a person counts as crossing in front of the drone."""

    forward_m: tuple[float, float] = (0.5, 4.0)
    """Distance ahead of the drone, along its heading (m)."""
    lateral_m: float = 0.8
    """Largest sideways offset from the drone's path (m)."""
    crossing_deg: float = 45.0
    """Smallest angle between the person's walking direction and the drone's heading (deg)."""


def person_in_body_frame(drone_xy: tuple[float, float], drone_yaw: float,
                         person_xy: tuple[float, float]) -> tuple[float, float]:
    """(forward, left) of a person relative to the drone; world ENU, yaw counter-clockwise from east."""
    dx, dy = person_xy[0] - drone_xy[0], person_xy[1] - drone_xy[1]
    c, s = math.cos(drone_yaw), math.sin(drone_yaw)
    return c * dx + s * dy, -s * dx + c * dy


def crossing_score(drone_xy: tuple[float, float], drone_yaw: float, person_xy: tuple[float, float],
                   person_heading: float, rule: CrossingRule) -> float | None:
    """The person's distance ahead when they are crossing by ``rule``, else None (smaller = more urgent)."""
    fwd, left = person_in_body_frame(drone_xy, drone_yaw, person_xy)
    if not (rule.forward_m[0] <= fwd <= rule.forward_m[1]) or abs(left) > rule.lateral_m:
        return None
    rel = (person_heading - drone_yaw + math.pi) % (2 * math.pi) - math.pi
    across = min(abs(rel), math.pi - abs(rel))  # walking left-to-right and right-to-left both cross
    if math.degrees(across) < rule.crossing_deg:
        return None
    return fwd


@dataclass
class AttentionMoment:
    """One step of a DARQN flight: its window of frames and what it attended to."""

    world: str
    episode_seed: int
    step: int
    frames: np.ndarray
    """(L, 84, 84) observations, oldest first."""
    attention: np.ndarray
    """(L,) weights, oldest first (sum 1 over the valid frames)."""
    q_values: np.ndarray
    action: int
    crossing: bool
    """True: a person was crossing (by the rule); False: the nearest-person fallback."""
    person_forward_m: float
    person_left_m: float
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "world": self.world, "episode_seed": self.episode_seed, "step": self.step,
            "attention": [round(float(a), 4) for a in self.attention],
            "q_values": [round(float(q), 4) for q in self.q_values], "action": self.action,
            "crossing": self.crossing, "person_forward_m": round(self.person_forward_m, 3),
            "person_left_m": round(self.person_left_m, 3), "notes": self.notes,
        }


class CrossingWatch:
    """The greedy DARQN, looking at the people at every step it decides on.

    The look happens in :meth:`act`, where the drone and the crowd are where the observation saw them; a
    crossing by ``rule`` is kept as :attr:`found`, else the nearest person ahead so far as :attr:`best`.
    """

    def __init__(self, policy: IncrementalPolicy, base: UavOAEnv, world: str, seed: int, rule: CrossingRule) -> None:
        self.policy = policy
        self.base = base
        self.world = world
        self.seed = seed
        self.rule = rule
        self.episode = -1
        """Index of the episode being flown (its reset seed is ``evaluation_episode_seed(seed, episode)``)."""
        self.window: list[np.ndarray] = []
        self.found: AttentionMoment | None = None
        self.best: AttentionMoment | None = None
        self.best_dist = math.inf

    def reset(self) -> None:
        """A new episode (:func:`sim.episodes.fly_episodes` resets once per episode, in order)."""
        self.policy.reset()
        self.episode += 1
        self.window = []

    def act(self, obs: Any) -> int:
        """The greedy action at ``obs``, after looking for a person crossing ahead right now."""
        step = self.policy.steps
        self.window = [*self.window, np.asarray(obs, dtype=np.float32)][-self.policy.L:]
        with torch.no_grad():
            out = self.policy.step(obs)
        q = out.q[0].detach().cpu().numpy()
        att = out.attention
        action = int(q.argmax())
        if att is None or len(self.window) != self.policy.L or self.found is not None:
            return action
        rule, state, crowd = self.rule, self.base.vehicle_state, self.base.crowd
        drone_xy = (state.position[0], state.position[1])
        for i in range(len(crowd)):
            pxy = (float(crowd.positions[i, 0]), float(crowd.positions[i, 1]))
            fwd, left = person_in_body_frame(drone_xy, state.yaw, pxy)
            score = crossing_score(drone_xy, state.yaw, pxy, float(crowd.headings[i]), rule)
            dist = math.hypot(fwd, left)
            nearer = fwd > 0 and abs(left) < rule.lateral_m and dist < self.best_dist
            if score is None and not nearer:
                continue
            moment = AttentionMoment(self.world, evaluation_episode_seed(self.seed, self.episode), step,
                                     np.stack(self.window), att[0].detach().cpu().numpy().astype(np.float64), q,
                                     action, score is not None, fwd, left)
            if score is not None:
                self.found = moment
                break
            self.best, self.best_dist = moment, dist
        return action


def find_moment(checkpoint: Path | None = None, world: str = "Env-6", seed: int = 0, max_episodes: int = 30,
                noise: bool = True, rule: CrossingRule | None = None,
                max_episode_steps: int = 1000) -> AttentionMoment:
    """Fly DARQN episodes (:func:`sim.episodes.evaluation_episode_seed` ``(seed, 0)``, ``(seed, 1)``, ...) until a
    person crosses in front."""
    rule = rule or CrossingRule()
    path = checkpoint or shipped_weights("darqn")
    if not path.exists():
        raise FileNotFoundError(f"attention figure: no DARQN weights at {path}; pass --checkpoint darqn=PATH")
    policy = IncrementalPolicy(load_policy(path, algo="darqn"), backend=DEFAULT_BACKEND)
    base = UavOAEnv(world, EnvConfig(max_episode_steps=max_episode_steps))
    env: Any = DepthNoise(base) if noise else base
    if len(base.crowd) == 0:
        raise ValueError(f"attention figure: world {world!r} has no people to cross in front of the drone")
    watch = CrossingWatch(policy, base, world, seed, rule)
    try:
        fly_episodes(env, watch, max_episodes, seed, progress=False, on_step=lambda _step: watch.found is not None)
    finally:
        env.close()
    if watch.found is not None:
        return watch.found
    if watch.best is None:
        raise RuntimeError(f"attention figure: no person came ahead of the drone in {max_episodes} episodes "
                           f"of {world}")
    watch.best.notes.append(f"no crossing by the rule in {max_episodes} episodes: the nearest person ahead is shown")
    return watch.best


def plot_moment(moment: AttentionMoment, path: Path) -> Path:
    """PNG: the L depth frames (oldest left, near = dark) above a bar chart of their attention weights."""
    n = len(moment.frames)
    fig = plt.figure(figsize=(1.4 * n, 3.4))
    grid = fig.add_gridspec(2, n, height_ratios=(1.0, 0.8), hspace=0.35)
    for i in range(n):
        ax = fig.add_subplot(grid[0, i])
        ax.imshow(moment.frames[i], cmap="magma", vmin=0.0, vmax=1.0)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"t-{n - 1 - i}" if i < n - 1 else "t", fontsize=9)
    bar = fig.add_subplot(grid[1, :])
    bar.bar(np.arange(n), moment.attention, color="tab:blue")
    bar.set_xlim(-0.5, n - 0.5)
    bar.set_xticks(np.arange(n), [f"t-{n - 1 - i}" if i < n - 1 else "t" for i in range(n)])
    bar.set_ylabel("attention")
    what = "person crossing" if moment.crossing else "nearest person ahead"
    actions = ("straight", "left", "right")
    fig.suptitle(f"DARQN temporal attention, {moment.world} (seed {moment.episode_seed}, step {moment.step}): "
                 f"{what} {moment.person_forward_m:.1f} m ahead, {moment.person_left_m:+.1f} m left; "
                 f"action {actions[moment.action] if moment.action < 3 else moment.action}", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def write_attention_figure(out: Path, checkpoint: Path | None = None, world: str = "Env-6", seed: int = 0,
                           noise: bool = True, max_episodes: int = 30) -> dict[str, Any]:
    """``out/attention_<world>.png`` and ``.json``; returns the JSON dict (with the PNG path)."""
    moment = find_moment(checkpoint, world, seed, max_episodes, noise)
    png = plot_moment(moment, out / f"attention_{world}.png")
    data = moment.as_dict() | {"png": str(png), "noise": noise}
    (out / f"attention_{world}.json").write_text(json.dumps(data) + "\n", encoding="utf8")
    return data


__all__ = ["AttentionMoment", "CrossingRule", "CrossingWatch", "crossing_score", "find_moment",
           "person_in_body_frame", "plot_moment", "write_attention_figure"]
