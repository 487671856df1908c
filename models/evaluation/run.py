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
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TypeVar

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from flight.metrics import flight_metrics
from flight.policy import make_baseline
from models.cluster.session import RayOptions
from models.control.checkpoints import load_policy
from models.control.incremental import IncrementalPolicy
from models.depth.control_eval import PredictedDepth
from models.depth.estimator import DepthEstimator
from models.evaluation.attention import write_attention_figure
from models.evaluation.episodes import (
    EpisodeRecord,
    columns,
    episode_record,
    partial_dict,
    partial_path,
    read_partial,
    write_partial,
)
from models.evaluation.paper import BASELINES, POLICIES, TEST_WORLDS
from models.evaluation.results import (
    EnergyRun,
    EnergyShard,
    EvalSummary,
    Fingerprint,
    StepsCell,
    StepsShard,
    circled_episodes,
)
from models.evaluation.table_views import bar_chart, csv_text, energy_paths_png, markdown
from models.onnx_runtime import DEFAULT_BACKEND
from models.shipped import DEPTH_NAME, shipped_weights
from sim.env import EnvConfig, UavOAEnv
from sim.episodes import Step, evaluation_episode_seed, fly_episode, fly_episodes
from sim.worlds.catalog import resolve_world
from sim.wrappers import DepthNoise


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


RNG_ACROSS_EPISODES = ("random",)
"""Policies whose episodes are not independent: ``random`` draws every episode's actions from one generator
seeded once per shard, so episode ``i`` depends on the steps of the episodes before it. Elsewhere (a Ray
cluster) they fly a shard's episodes in order, in one place; every other policy's episodes fly anywhere."""


class EpisodeFlyer:
    """One policy in one world, as a shard's episodes are flown: the agent and the env, built once and flown
    episode by episode (:meth:`fly`). Locally one per shard; on a Ray cluster one per worker and
    (policy, world) (:mod:`models.cluster.eval_tasks`), the same code either way."""

    def __init__(self, policy: str, world: str, cfg: EvalConfig) -> None:
        self.policy, self.world, self.cfg = policy, world, cfg
        self._agent = _Agent(policy, cfg.checkpoints.get(policy), cfg.seed)
        self._env = _make_env(world, cfg)

    def skip(self, records: Sequence[EpisodeRecord]) -> None:
        """Take the agent past episodes flown elsewhere (``records``, the first ones of the shard): the random
        policy draws one action per step, so it draws their steps' actions again; the others keep no state."""
        if self.policy in RNG_ACROSS_EPISODES:
            nothing = np.zeros(0)  # the random policy never reads its observation
            for _ in range(sum(int(r["steps"]) for r in records)):
                self._agent.act(nothing)

    def fly(self, index: int) -> EpisodeRecord:
        """Episode ``index`` of the shard (reset with :func:`evaluation_episode_seed` of the config's seed)."""
        return episode_record(fly_episode(self._env, self._agent, evaluation_episode_seed(self.cfg.seed, index)))

    def close(self) -> None:
        self._env.close()


def shard_of(policy: str, world: str, cfg: EvalConfig, weights: Fingerprint,
             records: Sequence[EpisodeRecord]) -> StepsShard:
    """The steps shard of a (policy, world) from its episodes' records, in episode order (pure)."""
    c = columns(records)
    return StepsShard(
        policy, world, steps=c["steps"], collided=c["collided"], distance_m=c["distance_m"], reach_m=c["reach_m"],
        straight_fraction=c["straight_fraction"], seed=cfg.seed,
        first_episode_seed=evaluation_episode_seed(cfg.seed, 0), noise=cfg.noise, fingerprint=weights)


def steps_shard(policy: str, world: str, cfg: EvalConfig, weights: Fingerprint, path: Path | None = None,
                kept: Sequence[EpisodeRecord] = ()) -> StepsShard:
    """Episodes of one (policy, world): steps of each, whether it collided; ``weights`` is its
    :func:`fingerprint`. ``kept``: its first episodes, flown before (they are not flown again); with ``path``
    (the shard's file), the finished episodes are kept in its partial file after each one."""
    flyer = EpisodeFlyer(policy, world, cfg)
    records = list(kept)
    try:
        flyer.skip(records)
        for i in tqdm(range(len(records), cfg.episodes), desc=f"{policy:>8s} {world}", file=sys.stderr,
                      leave=False, disable=not cfg.progress, initial=len(records), total=cfg.episodes):
            records.append(flyer.fly(i))
            if path is not None:
                write_partial(path, partial_dict(policy, world, cfg.seed, evaluation_episode_seed(cfg.seed, 0),
                                                 weights, records))
    finally:
        flyer.close()
    return shard_of(policy, world, cfg, weights, records)


@dataclass
class ShardTodo:
    """A steps shard still to fly: its file, its fingerprint and the episodes already kept in its partial file.
    :meth:`add` keeps further episodes (in order), :meth:`finish` writes the shard and drops the partial file."""

    policy: str
    world: str
    path: Path
    weights: Fingerprint
    records: list[EpisodeRecord]
    shard: StepsShard | None = None
    """Set by :meth:`finish`."""

    def add(self, records: Sequence[EpisodeRecord], cfg: EvalConfig) -> None:
        if not records:
            return
        self.records.extend(records)
        write_partial(self.path, partial_dict(self.policy, self.world, cfg.seed, evaluation_episode_seed(cfg.seed, 0),
                                              self.weights, self.records))

    def finish(self, cfg: EvalConfig) -> StepsShard:
        if len(self.records) != cfg.episodes:
            raise AssertionError(f"{self.path.name}: {len(self.records)} of {cfg.episodes} episodes")
        shard = shard_of(self.policy, self.world, cfg, self.weights, self.records)
        _atomic_json(shard.as_dict(), self.path)
        partial_path(self.path).unlink(missing_ok=True)
        self.shard = shard
        return shard


class ShardRunner(Protocol):
    """Flies the shards :func:`fly_shards` did not find finished somewhere else than in this loop (a Ray cluster:
    :class:`models.cluster.eval_tasks.RayShardRunner`)."""

    def steps_shards(self, cfg: EvalConfig, todo: Sequence[ShardTodo], label: str) -> None:
        """Fly every shard of ``todo`` to its end, handing each shard's episodes to it in order
        (:meth:`ShardTodo.add`) and finishing it (:meth:`ShardTodo.finish`)."""

    def energy_shards(self, cfg: EvalConfig, policies: Sequence[str],
                      prints: Mapping[str, Fingerprint]) -> dict[str, EnergyShard]:
        """The energy shards of ``policies``."""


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


def fly_shards(cfg: EvalConfig, folder: Path, label: str = "",
               runner: ShardRunner | None = None) -> tuple[list[StepsShard], list[EnergyShard]]:
    """The steps shards and energy shards of ``cfg`` in ``folder``: finished ones read back, the rest flown and
    written as each completes (here, or by ``runner`` on a cluster). A shard flown in part keeps its finished
    episodes in its partial file (:mod:`models.evaluation.episodes`) and goes on after them. ``label`` is added
    to the progress lines (``uav-oa eval --seeds`` names the seed)."""
    prints = {policy: fingerprint(policy, cfg) for policy in cfg.policies}  # hashes each weights file once
    first = evaluation_episode_seed(cfg.seed, 0)
    found: dict[tuple[str, str], StepsShard] = {}
    todo: list[ShardTodo] = []
    for policy in cfg.policies:
        expected = prints[policy]
        for world in cfg.worlds:
            path = folder / f"{policy}__{world}.json"
            done = _load_shard(path, expected, cfg.seed, StepsShard)
            if done is not None:
                found[(policy, world)] = done
                continue
            kept = read_partial(path, policy, world, first, expected, cfg.episodes)
            resumed = f", resuming after {len(kept)}" if kept else ""
            if runner is not None:
                todo.append(ShardTodo(policy, world, path, expected, kept))
                continue
            print(f"eval: {policy}{label} in {world} ({cfg.episodes} episodes{resumed})", file=sys.stderr)
            shard = steps_shard(policy, world, cfg, expected, path, kept)
            _atomic_json(shard.as_dict(), path)
            partial_path(path).unlink(missing_ok=True)
            found[(policy, world)] = shard
    if runner is not None and todo:
        runner.steps_shards(cfg, todo, label)
        for t in todo:
            found[(t.policy, t.world)] = t.shard if t.shard is not None else t.finish(cfg)
    shards = [found[(policy, world)] for policy in cfg.policies for world in cfg.worlds]
    energy: dict[str, EnergyShard] = {}
    if cfg.energy:
        missing = []
        for policy in cfg.policies:
            flown = _load_shard(folder / f"{policy}__Hallway-energy.json", prints[policy], cfg.seed, EnergyShard)
            if flown is not None:
                energy[policy] = flown
            elif runner is None:
                energy[policy] = energy_shard(policy, cfg, prints[policy])
                _atomic_json(energy[policy].as_dict(), folder / f"{policy}__Hallway-energy.json")
            else:
                missing.append(policy)
        if missing and runner is not None:
            for policy, en in runner.energy_shards(cfg, missing, prints).items():
                _atomic_json(en.as_dict(), folder / f"{policy}__Hallway-energy.json")
                energy[policy] = en
    return shards, [energy[policy] for policy in cfg.policies if policy in energy]


def run(cfg: EvalConfig, out: Path, runner: ShardRunner | None = None) -> EvalSummary:
    """Every shard (resuming finished ones; flown by ``runner`` where given), then the tables, the chart and the
    JSON."""
    preflight(cfg)
    shards, energy = fly_shards(cfg, shard_dir(cfg, out), runner=runner)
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


def main(cfg: EvalConfig, out: Path, as_json: bool = False, ray: RayOptions | None = None) -> int:
    """Entry point of ``uav-oa eval``; with ``ray``, the episodes fly on a Ray cluster
    (:mod:`models.cluster.eval_tasks`, imported only then)."""
    if ray is None:
        result = run(cfg, out)
    else:
        from models.cluster.eval_tasks import ray_runner  # deferred: the ray extra

        with ray_runner(ray, progress=cfg.progress) as runner:
            result = run(cfg, out, runner)
    text = markdown(result)
    print(text, file=sys.stderr if as_json else sys.stdout)
    print(f"eval: wrote {out}/control_eval{output_suffix(cfg)}.json, .md, .csv and PNGs", file=sys.stderr)
    if as_json:
        print(json.dumps(result.as_dict()))
    return 0
