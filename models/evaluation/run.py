"""``uav-oa eval``: the paper's table, measured in our worlds.

* Steps until collision: each policy (straight, random, dqn, d3qn, drqn, darqn) in each test world
  Env-1..Env-6, ``episodes`` episodes each (default 200); episode ``i`` resets with seed
  ``seed * 1_000_000 + i`` (:func:`sim.episodes.evaluation_episode_seed`) so every policy meets the same
  start poses and another ``seed`` flies other ones. The controller sees the paper's noisy
  depth (``noise=True``, default), clean depth, or the shipped depth network's depth from the rendered
  camera (``predicted_depth``: what ``uav-oa fly`` flies on). Episodes that reach the 1000-step truncation count
  as 1000 and are reported as ``truncated``.
* Energy: each policy flies the energy hallway (``Hallway``) from its start to its goal; Wh/m from the
  battery model and the wobble count from :mod:`flight.metrics`.

Work is sharded per (policy, world): each shard is one JSON file under ``out/shards`` written
atomically when it completes, so an interrupted evaluation resumes where it stopped. A shard records
the content hash of the weights it was flown with (:func:`fingerprint`); retrained weights make it
stale, and it is flown again. The results are
written as ``control_eval.json`` (one line, the contract below), ``control_eval.md`` and
``control_eval.csv`` (the paper's table layout) and ``steps_until_collision.png``; with DARQN and Env-6
evaluated, also the attention figure ``attention_Env-6.png`` (:mod:`models.evaluation.attention`).

JSON (:class:`~models.evaluation.results.EvalSummary`; the shards are
:class:`~models.evaluation.results.StepsShard` and :class:`~models.evaluation.results.EnergyShard`):
``{"steps_until_collision": {policy: {world: {"mean", "std", "episodes", "truncated", "distance_m",
"reach_m", "straight_fraction", "circled"}}},
"energy_wh_per_m": {policy: x}, "wobble_count": {policy: n}, "seed": s, "noise": bool}``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import gymnasium as gym
import matplotlib
import numpy as np

from flight.metrics import flight_metrics
from flight.policy import make_baseline
from models.control.checkpoints import load_policy
from models.control.incremental import IncrementalPolicy
from models.depth.control_eval import PredictedDepth
from models.depth.estimator import DepthEstimator
from models.evaluation.attention import write_attention_figure
from models.evaluation.results import (
    CIRCLE_REACH_M,
    EnergyRun,
    EnergyShard,
    EvalSummary,
    Fingerprint,
    StepsCell,
    StepsShard,
    circled_episodes,
)
from models.onnx_runtime import DEFAULT_BACKEND
from models.shipped import DEPTH_NAME, shipped_weights
from sim.env import EnvConfig, UavOAEnv
from sim.episodes import Step, evaluation_episode_seed, fly_episodes
from sim.world_io import load_world
from sim.worlds.catalog import resolve_world, world_path
from sim.wrappers import DepthNoise

matplotlib.use("Agg")
import matplotlib.pyplot as plt

BASELINES = ("straight", "random")
"""Policies without weights."""
POLICIES = (*BASELINES, "dqn", "d3qn", "drqn", "darqn")
TEST_WORLDS = ("Env-1", "Env-2", "Env-3", "Env-4", "Env-5", "Env-6")
PAPER_TABLE: dict[str, tuple[int, ...]] = {
    "straight": (61, 58, 76, 65, 42, 27),
    "random": (125, 176, 113, 162, 121, 42),
    "dqn": (207, 229, 286, 634, 384, 162),
    "d3qn": (248, 271, 297, 658, 414, 177),
    "darqn": (323, 342, 326, 764, 652, 247),
}
"""Mean steps until collision in the paper's Table (DRQN is not in it)."""


@dataclass(frozen=True)
class EvalConfig:
    """What ``uav-oa eval`` runs."""

    policies: tuple[str, ...] = POLICIES
    worlds: tuple[str, ...] = TEST_WORLDS
    episodes: int = 200
    seed: int = 0
    noise: bool = True
    """The controller sees the paper's depth noise (as in the paper); False: clean depth."""
    predicted_depth: bool = False
    """The controller sees the shipped depth network's depth from the rendered camera (what ``uav-oa fly``
    flies on) instead of the simulator's depth; ``noise`` is then not applied."""
    checkpoints: dict[str, Path] = field(default_factory=dict)
    """Weights per network policy (default: the shipped ``models/weights/<name>.pt``)."""
    depth_checkpoint: Path | None = None
    """The depth network of ``predicted_depth`` (a training run's ``.pt`` or a shipped generator; default the
    shipped ``models/weights/depth_g.pt``), so a candidate is judged in flight before it is shipped."""
    energy: bool = True
    """Also fly the energy hallway."""
    energy_episodes: int = 5
    max_episode_steps: int = 1000
    progress: bool = True
    attention: bool = True
    """Also draw the attention figure (DARQN, a person crossing in Env-6) when both are evaluated."""


class _Agent:
    """A policy over env observations: baselines, or a network through IncrementalPolicy."""

    def __init__(self, name: str, checkpoint: Path | None, seed: int) -> None:
        self.name = name
        if name in BASELINES:
            self._baseline: Any = make_baseline(name, seed)
            self._net: Any = None
        else:
            path = checkpoint or shipped_weights(name)
            if not path.exists():
                raise FileNotFoundError(f"eval: no weights for {name!r} at {path}; pass --checkpoint {name}=PATH")
            self._net = IncrementalPolicy(load_policy(path, algo=name), backend=DEFAULT_BACKEND)  # as it flies
            self._baseline = None
        self.last_attention: np.ndarray | None = None

    def reset(self) -> None:
        if self._net is not None:
            self._net.reset()

    def act(self, obs: np.ndarray) -> int:
        if self._net is None:
            return int(self._baseline.act(obs))
        out = self._net.step(obs)
        self.last_attention = None if out.attention is None else out.attention[0].detach().cpu().numpy()
        return int(out.q[0].argmax().item())


def _make_env(world: str, cfg: EvalConfig) -> Any:
    if cfg.predicted_depth:
        env: Any = UavOAEnv(world, EnvConfig(max_episode_steps=cfg.max_episode_steps, rgb_size=(320, 240)))
        env = PredictedDepth(env, DepthEstimator.load(cfg.depth_checkpoint))
        return gym.wrappers.TransformObservation(env, lambda o: o["depth"], env.observation_space["depth"])
    env = UavOAEnv(world, EnvConfig(max_episode_steps=cfg.max_episode_steps))
    return DepthNoise(env) if cfg.noise else env


def depth_tag(cfg: EvalConfig) -> str:
    """What the controller saw: ``noisy`` (the paper), ``clean`` or ``predicted``."""
    return "predicted" if cfg.predicted_depth else ("noisy" if cfg.noise else "clean")


_Shard = TypeVar("_Shard", StepsShard, EnergyShard)


def _atomic_json(obj: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(obj))
    os.replace(tmp, path)


def _file_id(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def fingerprint(policy: str, cfg: EvalConfig) -> Fingerprint:
    """What a shard's numbers depend on besides the config in its folder name: the policy's weights (and
    the depth network's, on predicted depth), as content hashes. A shard whose fingerprint differs from
    the files now in place is stale (the weights were retrained) and is flown again.

    The baselines have neither: straight and random never read their observation, so new depth weights
    do not change a single step they fly and their shards stay valid."""
    if policy in BASELINES:
        return {"weights": None, "depth_weights": None}

    path = cfg.checkpoints.get(policy) or shipped_weights(policy)
    weights = _file_id(path) if path.exists() else None
    depth = None
    if cfg.predicted_depth:
        depth_path = cfg.depth_checkpoint or shipped_weights(DEPTH_NAME)
        depth = _file_id(depth_path) if depth_path.exists() else None
    return {"weights": weights, "depth_weights": depth}


def _load_shard(path: Path, expected: Fingerprint, seed: int, kind: type[_Shard]) -> _Shard | None:
    """A finished shard of ``kind`` that still matches ``expected`` and was flown from base ``seed``'s episode
    seeds, else None (missing, unreadable or stale).

    A shard records its first episode's reset seed (``first_episode_seed``). Shards older than that key
    were flown with ``seed + i``: the same episodes for seed 0, other ones for any other seed, which are
    therefore flown again."""
    if not path.exists():
        return None
    try:
        shard: dict[str, Any] = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        print(f"eval: {path} is unreadable ({exc}); flying it again", file=sys.stderr)
        return None
    if shard.get("fingerprint") != expected:
        print(f"eval: {path.name} was flown with other weights ({shard.get('fingerprint')} vs {expected}); "
              "flying it again", file=sys.stderr)
        return None
    first = shard.get("first_episode_seed", seed)  # older shards: seed + 0
    if first != evaluation_episode_seed(seed, 0):
        print(f"eval: {path.name} was flown from other start poses (episode seeds from {first}); flying it again",
              file=sys.stderr)
        return None
    try:
        return kind.from_dict(shard)
    except (KeyError, TypeError) as exc:
        print(f"eval: {path} is not a {kind.__name__} (no {exc}); flying it again", file=sys.stderr)
        return None


def steps_shard(policy: str, world: str, cfg: EvalConfig, weights: Fingerprint) -> StepsShard:
    """Episodes of one (policy, world): steps of each, whether it collided; ``weights`` is its
    :func:`fingerprint`."""
    agent = _Agent(policy, cfg.checkpoints.get(policy), cfg.seed)
    env = _make_env(world, cfg)
    try:
        results = fly_episodes(env, agent, cfg.episodes, cfg.seed, f"{policy:>8s} {world}", cfg.progress)
    finally:
        env.close()
    return StepsShard(
        policy, world, steps=[r.steps for r in results], collided=[r.collided for r in results],
        distance_m=[round(r.distance_m, 3) for r in results], reach_m=[round(r.reach_m, 3) for r in results],
        straight_fraction=[round(r.straight_fraction, 4) for r in results], seed=cfg.seed,
        first_episode_seed=evaluation_episode_seed(cfg.seed, 0), noise=cfg.noise, fingerprint=weights)


def energy_shard(policy: str, cfg: EvalConfig, weights: Fingerprint) -> EnergyShard:
    """The energy hallway, start to goal: Wh/m and wobbles per episode (failed runs are marked)."""
    agent = _Agent(policy, cfg.checkpoints.get(policy), cfg.seed)
    env = _make_env("Hallway", cfg)
    flights: list[tuple[list[int], list[Any]]] = []  # per episode: actions, positions (the start's first)

    def record(step: Step) -> None:
        if step.index == 0:
            flights.append(([], [step.info_before["position"]]))
        actions, positions = flights[-1]
        actions.append(step.action)
        positions.append(step.info["position"])

    try:
        results = fly_episodes(env, agent, cfg.energy_episodes, cfg.seed, progress=False, on_step=record)
    finally:
        env.close()
    runs = []
    for result, (actions, positions) in zip(results, flights, strict=True):
        m = flight_metrics(actions, np.asarray(positions), result.info["energy_wh"])
        runs.append(EnergyRun(reached_goal=bool(result.info.get("goal_reached")), energy_wh=m.energy_wh,
                              wh_per_m=m.energy_wh_per_m, wobble_count=m.wobble_count, path_m=m.path_length_m,
                              steps=m.steps, path=np.asarray(positions)[:, :2].round(3).tolist()))
    return EnergyShard(policy, runs, first_episode_seed=evaluation_episode_seed(cfg.seed, 0), fingerprint=weights)


def _mean_or_none(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


def summarise(shards: Sequence[StepsShard], energy: Sequence[EnergyShard], cfg: EvalConfig) -> EvalSummary:
    """The table from the shards."""
    table: dict[str, dict[str, StepsCell]] = {}
    for sh in shards:
        s = np.asarray(sh.steps, dtype=float)
        circled = None if sh.reach_m is None else circled_episodes(sh.steps, sh.reach_m, cfg.max_episode_steps)
        table.setdefault(sh.policy, {})[sh.world] = StepsCell(
            mean=float(s.mean()), std=float(s.std(ddof=1)) if len(s) > 1 else 0.0, episodes=len(s),
            truncated=int(np.sum(s >= cfg.max_episode_steps)),
            distance_m=None if sh.distance_m is None else float(np.mean(sh.distance_m)),
            reach_m=None if sh.reach_m is None else float(np.mean(sh.reach_m)),
            straight_fraction=None if sh.straight_fraction is None else float(np.mean(sh.straight_fraction)),
            circled=circled)
    wh: dict[str, float | None] = {}
    wobble: dict[str, float | None] = {}
    for en in energy:
        wh[en.policy] = _mean_or_none([r.wh_per_m for r in en.runs if r.reached_goal and r.wh_per_m is not None])
        wobble[en.policy] = _mean_or_none([r.wobble_count for r in en.runs])
    return EvalSummary(table, wh, wobble, seed=cfg.seed, noise=cfg.noise and not cfg.predicted_depth,
                       depth=depth_tag(cfg), episodes=cfg.episodes, max_episode_steps=cfg.max_episode_steps)


def markdown(result: EvalSummary) -> str:
    """The paper's table layout: rows policies, columns worlds, mean +- std (paper's figure)."""
    table = result.steps_until_collision
    worlds = sorted({w for row in table.values() for w in row})
    lines = ["| policy | " + " | ".join(worlds) + " | Wh/m (hallway) | wobbles |",
             "|---|" + "---|" * (len(worlds) + 2)]
    for policy, row in table.items():
        cells = []
        for w in worlds:
            r = row.get(w)
            if r is None:
                cells.append("")
                continue
            paper = PAPER_TABLE.get(policy)
            ref = f" ({paper[TEST_WORLDS.index(w)]})" if paper and w in TEST_WORLDS else ""
            trunc = f", {r.truncated} at {result.max_episode_steps}" if r.truncated else ""
            cells.append(f"{r.mean:.0f} +- {r.std:.0f}{ref}{trunc}")
        e = result.energy_wh_per_m.get(policy)
        wob = result.wobble_count.get(policy)
        cells.append("" if e is None else f"{e:.4f}")
        cells.append("" if wob is None else f"{wob:.1f}")
        lines.append(f"| {policy} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + (f"\n\nMean +- std of steps until collision over {result.episodes} episodes per "
                               f"world ({result.depth} depth, seed {result.seed}); the paper's mean in parentheses.\n")
    if any(r.reach_m is not None for row in table.values() for r in row.values()):
        how = ["| policy | " + " | ".join(worlds) + " |", "|---|" + "---|" * len(worlds)]
        for policy, row in table.items():
            cells = []
            for w in worlds:
                c = row.get(w)
                if c is None or c.reach_m is None or c.distance_m is None or c.straight_fraction is None:
                    cells.append("")
                    continue
                circled = f", {c.circled} circled" if c.circled else ""
                cells.append(f"{c.distance_m:.0f} m, reach {c.reach_m:.1f} m, {100 * c.straight_fraction:.0f} % S"
                             f"{circled}")
            how.append(f"| {policy} | " + " | ".join(cells) + " |")
        text += ("\nHow they flew: mean path length per episode, mean reach (farthest from the start; a policy "
                 "circling on the spot stays under ~1.3 m), the share of \"go straight\" actions, and how many "
                 f"episodes circled (lasted {result.max_episode_steps} steps without getting "
                 f"{CIRCLE_REACH_M:g} m from the start).\n\n"
                 + "\n".join(how) + "\n")
    return text


def csv_text(result: EvalSummary) -> str:
    rows = ["policy,world,mean,std,episodes,truncated"]
    for policy, row in result.steps_until_collision.items():
        for world, r in row.items():
            rows.append(f"{policy},{world},{r.mean:.3f},{r.std:.3f},{r.episodes},{r.truncated}")
    return "\n".join(rows) + "\n"


def bar_chart(result: EvalSummary, path: Path) -> None:
    table = result.steps_until_collision
    policies = list(table)
    worlds = sorted({w for row in table.values() for w in row})
    fig, ax = plt.subplots(figsize=(10, 4.5), dpi=110)
    width = 0.8 / max(len(policies), 1)
    for k, p in enumerate(policies):
        cells = [table[p].get(w) for w in worlds]
        means = [math.nan if c is None else c.mean for c in cells]
        stds = [0.0 if c is None else c.std for c in cells]
        ax.bar(np.arange(len(worlds)) + k * width, means, width, yerr=stds, capsize=2, label=p)
    ax.set_xticks(np.arange(len(worlds)) + width * (len(policies) - 1) / 2, worlds)
    ax.set_ylabel("steps until collision")
    ax.legend(ncol=len(policies), fontsize=8)
    ax.set_title(f"Steps until collision ({result.depth} depth)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def preflight(cfg: EvalConfig) -> None:
    """Fail before anything flies: every world must resolve and every network's weights must load (and
    fit its network), the depth network's too on predicted depth. Otherwise a typo in the last world or
    checkpoint would surface only after hours of the earlier shards.

    Raises:
        SimError (unknown world, bad world file), FileNotFoundError, ControlError or DepthError.
    """
    for world in cfg.worlds:
        resolve_world(world)
    for policy in cfg.policies:
        if policy not in BASELINES:
            _Agent(policy, cfg.checkpoints.get(policy), cfg.seed)
    if cfg.predicted_depth:
        DepthEstimator.load(cfg.depth_checkpoint)


def shard_dir(cfg: EvalConfig, out: Path) -> Path:
    """Where the shards of ``cfg``'s setting live: one folder per depth, start seed, episode count and step limit."""
    trunc = "" if cfg.max_episode_steps == 1000 else f"-max{cfg.max_episode_steps}"
    return out / "shards" / f"{depth_tag(cfg)}-seed{cfg.seed}-n{cfg.episodes}{trunc}"


def fly_shards(cfg: EvalConfig, folder: Path, label: str = "") -> tuple[list[StepsShard], list[EnergyShard]]:
    """The steps shards and energy shards of ``cfg`` in ``folder``: finished ones read back, the rest flown and
    written as each completes. ``label`` is added to the progress lines (``uav-oa eval --seeds`` names the seed)."""
    shards = []
    prints = {policy: fingerprint(policy, cfg) for policy in cfg.policies}  # hashes each weights file once
    for policy in cfg.policies:
        expected = prints[policy]
        for world in cfg.worlds:
            path = folder / f"{policy}__{world}.json"
            done = _load_shard(path, expected, cfg.seed, StepsShard)
            if done is not None:
                shards.append(done)
                continue
            print(f"eval: {policy}{label} in {world} ({cfg.episodes} episodes)", file=sys.stderr)
            shard = steps_shard(policy, world, cfg, expected)
            _atomic_json(shard.as_dict(), path)
            shards.append(shard)
    energy = []
    if cfg.energy:
        for policy in cfg.policies:
            path = folder / f"{policy}__Hallway-energy.json"
            flown = _load_shard(path, prints[policy], cfg.seed, EnergyShard)
            if flown is not None:
                energy.append(flown)
                continue
            en = energy_shard(policy, cfg, prints[policy])
            _atomic_json(en.as_dict(), path)
            energy.append(en)
    return shards, energy


def run(cfg: EvalConfig, out: Path) -> EvalSummary:
    """Every shard (resuming finished ones), then the tables, the chart and the JSON."""
    preflight(cfg)
    shards, energy = fly_shards(cfg, shard_dir(cfg, out))
    result = summarise(shards, energy, cfg)
    out.mkdir(parents=True, exist_ok=True)
    suffix = output_suffix(cfg)
    (out / f"control_eval{suffix}.json").write_text(json.dumps(result.as_dict()) + "\n")
    (out / f"control_eval{suffix}.md").write_text(markdown(result))
    (out / f"control_eval{suffix}.csv").write_text(csv_text(result))
    bar_chart(result, out / f"steps_until_collision{suffix}.png")
    if energy:
        energy_paths_png(energy, out / f"hallway_paths{suffix}.png")
    if cfg.attention and "darqn" in cfg.policies and "Env-6" in cfg.worlds and not suffix:
        write_attention_figure(out, cfg.checkpoints.get("darqn"), "Env-6", cfg.seed, cfg.noise)
    return result


def output_suffix(cfg: EvalConfig) -> str:
    """``""`` for the paper's setting (noisy depth, 1000 steps, 200 episodes, seed 0: ``control_eval.json``),
    else e.g. ``_clean_n30``, ``_predicted_max300_n10``, ``_n20_seed1``, so neither a variant nor a
    shorter reproduction overwrites the paper's table, and two variants of different lengths keep apart."""
    tag = depth_tag(cfg)
    parts = [] if tag == "noisy" else [tag]
    if cfg.max_episode_steps != 1000:
        parts.append(f"max{cfg.max_episode_steps}")
    if cfg.episodes != EvalConfig.episodes:
        parts.append(f"n{cfg.episodes}")
    if cfg.seed != EvalConfig.seed:
        parts.append(f"seed{cfg.seed}")
    return "".join(f"_{p}" for p in parts)


def energy_paths_png(energy: Sequence[EnergyShard], path: Path) -> None:
    """The flown paths in the energy hallway, one colour per policy."""
    world = load_world(world_path("Hallway"))
    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    for b in world.boxes:
        c, s = math.cos(math.radians(b.yaw_deg)), math.sin(math.radians(b.yaw_deg))
        hx, hy = b.size[0] / 2, b.size[1] / 2
        xs = [b.center[0] + c * u - s * v for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy))]
        ys = [b.center[1] + s * u + c * v for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy), (-hx, -hy))]
        ax.fill(xs, ys, color="0.6")
    for k, en in enumerate(energy):
        for j, r in enumerate(en.runs):
            p = np.asarray(r.path)
            ax.plot(p[:, 0], p[:, 1], color=f"C{k}", lw=1.2, alpha=0.8, label=en.policy if j == 0 else None)
    if world.goal is not None:
        ax.plot(world.goal.x, world.goal.y, "*", color="gold", ms=16, label="goal")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.set_title("Energy hallway: flown paths")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(cfg: EvalConfig, out: Path, as_json: bool = False) -> int:
    """Entry point of ``uav-oa eval``."""
    result = run(cfg, out)
    text = markdown(result)
    print(text, file=sys.stderr if as_json else sys.stdout)
    print(f"eval: wrote {out}/control_eval{output_suffix(cfg)}.json, .md, .csv and PNGs", file=sys.stderr)
    if as_json:
        print(json.dumps(result.as_dict()))
    return 0
