"""``uav-oa eval --seeds 0 1 2``: the paper's table per training seed and across seeds.

Where each seed's weights come from, per network: ``--seed-run ALGO:SEED=PATH`` when given (a run folder,
a checkpoint folder or a ``.pt`` file, flown as named); else the shipped ``models/weights/<algo>.pt`` when it
records that training seed (the shipped files say which run they came from); else the newest checkpoint of
``<runs-root>/<algo>-seed<S>-stall50``, the second (stall) stage of that seed's run, which must have finished
its budget. A missing or unfinished run is refused in one line before anything flies.

Every training seed flies the same start poses (the evaluation's ``--seed``, episode ``i`` from
:func:`sim.episodes.evaluation_episode_seed`), so the spread across seeds is the training's alone and the
networks are compared on the same episodes. Straight and random have no weights: they are flown once and
the same figures stand for every seed (their standard error is 0).

The flying is :func:`models.evaluation.run.fly_shards`, with its shards and fingerprints: the shipped
weights' shards are the plain ``uav-oa eval``'s (the published table's seed 0 is read back, not flown
again), and a run's weights fly into a sibling folder ``<shards>-weights-seed<S>``. The numbers are
:mod:`models.evaluation.across_seeds`; this module finds the weights, flies and writes
``control_eval_seeds.{json,md,csv,png}`` (names carry what differs from the paper's setting).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import matplotlib
import numpy as np

from models.cluster.session import RayOptions
from models.control.checkpoints import CHECKPOINT_FORMAT, checkpoint_dirs, load_tagged
from models.control.errors import CheckpointError
from models.evaluation.across_seeds import SeedsTable, Spread, across_seeds, with_flies
from models.evaluation.paper import BASELINES, PAPER_TABLE, TEST_WORLDS
from models.evaluation.results import EnergyShard, EvalSummary, StepsShard
from models.evaluation.run import (
    EvalConfig,
    ShardRunner,
    depth_tag,
    fly_shards,
    output_suffix,
    preflight,
    shard_dir,
    summarise,
)
from models.shipped import shipped_weights

matplotlib.use("Agg")
import matplotlib.pyplot as plt

_Shard = TypeVar("_Shard", StepsShard, EnergyShard)

DEFAULT_SEEDS = (0, 1, 2)
DEFAULT_RUNS_ROOT = Path("runs") / "control"
"""Where ``uav-oa train control`` puts its runs (``runs/control/<algo>-seed<S>[-stall<N>]``)."""
STAGE = "-stall50"
"""The second training stage's folder suffix: its newest checkpoint is what ships (docs/training.md)."""


@dataclass(frozen=True)
class SeedWeights:
    """One network's weights for one training seed, and where they were found."""

    algo: str
    seed: int
    file: Path
    origin: str
    """``shipped`` (models/weights), ``run`` (found under the runs root) or ``given`` (``--seed-run``)."""
    env_steps: int | None

    def as_dict(self) -> dict[str, Any]:
        return {"path": str(self.file), "origin": self.origin, "env_steps": self.env_steps}


def run_folder(runs_root: Path, algo: str, seed: int) -> Path:
    """The run whose newest checkpoint is ``algo``'s weights for training ``seed`` (pure)."""
    return runs_root / f"{algo}-seed{seed}{STAGE}"


def seeds_stem(seeds: Sequence[int]) -> str:
    """``control_eval_seeds`` for seeds 0, 1, 2, else e.g. ``control_eval_seeds1-2``, so a partial set of seeds
    never overwrites the three-seed table (pure)."""
    return "control_eval_seeds" + ("" if tuple(seeds) == DEFAULT_SEEDS else "-".join(str(s) for s in seeds))


def parse_seed_runs(items: Sequence[str], networks: Sequence[str], seeds: Sequence[int]) -> dict[tuple[str, int], Path]:
    """``ALGO:SEED=PATH`` items -> ``{(algo, seed): path}`` (pure).

    Raises:
        ValueError: a malformed item, a network or seed not evaluated, or one named twice.
    """
    given: dict[tuple[str, int], Path] = {}
    for item in items:
        key, sep, path = item.partition("=")
        algo, colon, seed_text = key.partition(":")
        if not (sep and colon and path and seed_text.strip().isdigit()):
            raise ValueError(f"--seed-run takes ALGO:SEED=PATH, e.g. darqn:1=runs/control/darqn-seed1-stall50; "
                             f"got {item!r}")
        seed = int(seed_text)
        if algo not in networks:
            raise ValueError(f"--seed-run {item!r}: {algo!r} is not one of the evaluated networks {list(networks)}")
        if seed not in seeds:
            raise ValueError(f"--seed-run {item!r}: seed {seed} is not in --seeds {list(seeds)}")
        if (algo, seed) in given:
            raise ValueError(f"--seed-run names {algo} seed {seed} twice")
        given[(algo, seed)] = Path(path)
    return given


def check_seeds(seeds: Sequence[int]) -> tuple[int, ...]:
    """The training seeds, refused when negative or repeated (pure)."""
    if any(s < 0 for s in seeds):
        raise ValueError(f"--seeds must be >= 0, got {list(seeds)}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds names a seed twice: {list(seeds)}")
    return tuple(seeds)


def weights_problem(algo: str, seed: int, info: Mapping[str, Any], require_finished: bool) -> str | None:
    """Why weights described by ``info`` (``algo``, ``seed``, ``env_steps``, ``budget``; None where the file does
    not record it) may not stand for ``algo`` seed ``seed``, or None (pure)."""
    if info.get("algo") != algo:
        return f"holds a {info.get('algo')!r} network, not {algo!r}"
    if info.get("seed") is not None and int(info["seed"]) != seed:
        return f"was trained with seed {info['seed']}, not {seed}"
    steps, budget = info.get("env_steps"), info.get("budget")
    if require_finished and steps is not None and budget is not None and steps < budget:
        return f"is at {steps:,} of its {budget:,} env steps (still training?)"
    return None


def _weights_file(path: Path) -> Path:
    """The file to fly and fingerprint: the path itself, a checkpoint folder's ``state.pt``, or a run's newest."""
    if path.is_dir():
        if (path / "state.pt").is_file():
            return path / "state.pt"
        found = checkpoint_dirs(path)
        if not found:
            raise FileNotFoundError(f"{path} holds no checkpoint (checkpoints/step_*)")
        return found[-1] / "state.pt"
    if not path.exists():
        raise FileNotFoundError(f"no weights at {path}")
    return path


def _weights_info(file: Path) -> dict[str, Any]:
    """What a checkpoint or policy file records of its network and training."""
    data = load_tagged(file)
    if data["format"] == CHECKPOINT_FORMAT:
        train_cfg = data.get("train_config", {})
        return {"algo": data.get("algo"), "seed": train_cfg.get("seed"),
                "env_steps": int(data.get("progress", {}).get("env_step", -1)),
                "budget": train_cfg.get("total_env_steps")}
    return {"algo": data.get("algo"), "seed": data.get("seed"), "env_steps": data.get("env_steps"), "budget": None}


def resolve_weights(networks: Sequence[str], seeds: Sequence[int], runs_root: Path,
                    given: Mapping[tuple[str, int], Path]) -> dict[str, dict[int, SeedWeights]]:
    """Every (network, seed)'s weights, as the module docstring says.

    Raises:
        ValueError: one line naming every (network, seed) without usable weights.
    """
    found: dict[str, dict[int, SeedWeights]] = {}
    problems = []
    missing: list[tuple[str, int]] = []
    for algo in networks:
        shipped = shipped_weights(algo)
        shipped_seed = None
        if shipped.is_file():
            try:
                shipped_seed = _weights_info(shipped).get("seed")
            except CheckpointError:
                shipped_seed = None
        for seed in seeds:
            if (algo, seed) in given:
                source, origin = given[(algo, seed)], "given"
            elif shipped_seed is not None and int(shipped_seed) == seed:
                source, origin = shipped, "shipped"
            else:
                source, origin = run_folder(runs_root, algo, seed), "run"
                if not source.is_dir():
                    missing.append((algo, seed))
                    continue
            try:
                file = _weights_file(source)
                info = _weights_info(file)
            except (FileNotFoundError, CheckpointError) as err:
                problems.append(f"{algo} seed {seed}: {err}")
                continue
            why = weights_problem(algo, seed, info, require_finished=origin == "run")
            if why is not None:
                problems.append(f"{algo} seed {seed}: {file} {why}")
                continue
            steps = info.get("env_steps")
            found.setdefault(algo, {})[seed] = SeedWeights(algo, seed, file, origin,
                                                           None if steps is None else int(steps))
    if len(missing) == 1:
        algo, seed = missing[0]
        problems.insert(0, f"{algo} seed {seed}: no run at {run_folder(runs_root, algo, seed)} (train it, or name "
                           f"its weights with --seed-run {algo}:{seed}=PATH)")
    elif missing:
        which = ", ".join(f"{a} seed {s}" for a, s in missing)
        problems.insert(0, f"no run at {runs_root}/<algo>-seed<S>{STAGE} for {which} (train them, or name their "
                           "weights with --seed-run ALGO:SEED=PATH)")
    if problems:
        raise ValueError("eval --seeds: " + "; ".join(problems))
    return found


def weights_shard_dir(base: Path, seed: int) -> Path:
    """The shards of training seed ``seed``'s weights from a run (beside the shipped weights' folder ``base``)."""
    return base.with_name(f"{base.name}-weights-seed{seed}")


def _ordered(items: Sequence[_Shard], policies: Sequence[str]) -> list[_Shard]:
    return sorted(items, key=lambda sh: policies.index(sh.policy))


@dataclass(frozen=True)
class SeedsResult:
    """``control_eval_seeds*.json`` (:meth:`as_dict`: these fields in order, the table's three flattened in)."""

    training_seeds: list[int]
    evaluation_seed: int
    """The start poses every seed flies (the evaluation's ``--seed``)."""
    depth: str
    noise: bool
    episodes: int
    max_episode_steps: int
    energy_episodes: int
    """Hallway runs per seed (0: not flown)."""
    baselines_flown_once: list[str]
    table: SeedsTable
    weights: dict[str, dict[str, SeedWeights]]
    """network -> seed -> where its weights came from."""
    per_seed: dict[str, EvalSummary]
    """Each seed's own summary, with "flies"."""

    def as_dict(self) -> dict[str, Any]:
        return {"training_seeds": self.training_seeds, "evaluation_seed": self.evaluation_seed, "depth": self.depth,
                "noise": self.noise, "episodes": self.episodes, "max_episode_steps": self.max_episode_steps,
                "energy_episodes": self.energy_episodes, "baselines_flown_once": self.baselines_flown_once,
                **self.table.as_dict(),
                "weights": {a: {s: w.as_dict() for s, w in per.items()} for a, per in self.weights.items()},
                "per_seed": {s: summary.as_dict() for s, summary in self.per_seed.items()}}


def run_seeds(cfg: EvalConfig, seeds: Sequence[int], weights: Mapping[str, Mapping[int, SeedWeights]],
              out: Path, runner: ShardRunner | None = None) -> SeedsResult:
    """Fly (or read back) every seed's shards, then the per-seed summaries and the table across seeds; with
    ``runner``, the shards fly on a cluster (the same shards, so the same files)."""
    networks = tuple(p for p in cfg.policies if p not in BASELINES)
    baselines = tuple(p for p in cfg.policies if p in BASELINES)
    base = shard_dir(cfg, out)

    def seed_config(seed: int, origins: Sequence[str]) -> EvalConfig:
        nets = tuple(a for a in networks if weights[a][seed].origin in origins)
        return dataclasses.replace(cfg, policies=nets, checkpoints={
            a: weights[a][seed].file for a in nets if weights[a][seed].origin != "shipped"})

    preflight(dataclasses.replace(cfg, policies=baselines, checkpoints={}))  # worlds (and depth network) once
    for seed in seeds:  # every seed's weights load before anything flies
        preflight(dataclasses.replace(seed_config(seed, ("shipped", "run", "given")), worlds=()))
    flown_once = fly_shards(dataclasses.replace(cfg, policies=baselines, checkpoints={}), base, runner=runner)
    summaries = {}
    for seed in seeds:
        shards, energy = list(flown_once[0]), list(flown_once[1])
        for origins, folder in ((("shipped",), base), (("run", "given"), weights_shard_dir(base, seed))):
            seed_cfg = seed_config(seed, origins)
            if seed_cfg.policies:
                more = fly_shards(seed_cfg, folder, f" (seed {seed})", runner=runner)
                shards += more[0]
                energy += more[1]
        shards, energy = _ordered(shards, cfg.policies), _ordered(energy, cfg.policies)
        summaries[seed] = with_flies(summarise(shards, energy, cfg), shards)
    return SeedsResult(
        training_seeds=list(seeds), evaluation_seed=cfg.seed, depth=depth_tag(cfg),
        noise=cfg.noise and not cfg.predicted_depth, episodes=cfg.episodes, max_episode_steps=cfg.max_episode_steps,
        energy_episodes=cfg.energy_episodes if cfg.energy else 0, baselines_flown_once=list(baselines),
        table=across_seeds(summaries), weights={a: {str(s): weights[a][s] for s in seeds} for a in networks},
        per_seed={str(s): summaries[s] for s in seeds})


def _num(x: float | None, fmt: str = ".0f", missing: str = "-") -> str:
    return missing if x is None else format(x, fmt)


def _spread_text(cell: Spread, fmt: str = ".0f") -> str:
    se = cell.se
    per = " / ".join(_num(v, fmt) for v in cell.per_seed.values())
    return f"{_num(cell.mean, fmt)}{'' if se is None else ' +- ' + format(se, fmt)} ({per})"


def markdown(result: SeedsResult) -> str:
    """Three tables: steps until collision, "flies", and the hallway's energy, each across and per seed."""
    table = result.table.steps_until_collision
    seeds = " / ".join(str(s) for s in result.training_seeds)
    worlds = sorted({w for row in table.values() for w in row})
    head = ["| policy | " + " | ".join(worlds) + " |", "|---|" + "---|" * len(worlds)]
    steps, fly = list(head), list(head)
    for policy, row in table.items():
        paper = PAPER_TABLE.get(policy)
        cells, fcells = [], []
        for w in worlds:
            c = row.get(w)
            if c is None:
                cells.append("")
                fcells.append("")
                continue
            ref = f" [{paper[TEST_WORLDS.index(w)]}]" if paper and w in TEST_WORLDS else ""
            cells.append(_spread_text(c.steps) + ref)
            counts = list(c.circled.per_seed.values())
            circled = f", circled {' / '.join(str(k) for k in counts)}" if any(counts) else ""
            fcells.append(_spread_text(c.flies) + circled)
        steps.append(f"| {policy} | " + " | ".join(cells) + " |")
        fly.append(f"| {policy} | " + " | ".join(fcells) + " |")
    n, limit = result.episodes, result.max_episode_steps
    text = (f"## Steps until collision across training seeds {seeds}\n\n" + "\n".join(steps) + "\n\n"
            f"Mean over the training seeds of each seed's mean steps until collision ({n} episodes per world, "
            f"{result.depth} depth, the same start poses for every seed: evaluation seed "
            f"{result.evaluation_seed}) +- the standard error across seeds, the per-seed means in parentheses "
            f"(seeds {seeds}), the paper's mean in brackets. Baselines ({', '.join(result.baselines_flown_once)})"
            " have no weights: flown once, the same for every seed.\n\n"
            f"## Flies: the episodes that did not circle\n\n" + "\n".join(fly) + "\n\n"
            f"The same over the episodes that did not circle (lasted {limit} steps without getting 3 m from their "
            "start); the circled episodes are counted apart, per seed (shown where any circled).\n")
    energy = result.table.energy_wh_per_m
    if energy:
        cols = [f"seed {s}" for s in result.training_seeds]
        en = ["| policy | " + " | ".join(cols) + " | mean +- se | wobbles |", "|---|" + "---|" * (len(cols) + 2)]
        for policy, e in energy.items():
            per = [_num(v, ".4f", "never reached the goal") for v in e.per_seed.values()]
            se = "" if e.se is None else f" +- {e.se:.4f}"
            wobbles = result.table.wobble_count.get(policy)
            wob = None if wobbles is None else wobbles.mean
            en.append(f"| {policy} | " + " | ".join(per) + f" | {_num(e.mean, '.4f')}{se} | {_num(wob, '.1f')} |")
        text += ("\n## Energy in the hallway per seed\n\n" + "\n".join(en) + "\n\n"
                 f"Wh/m over the runs that reached the goal (hallway runs per seed: {result.energy_episodes}); "
                 "the mean and standard error over the seeds that reached it.\n")
    lines = [f"- {a} seed {s}: {w.file} ({w.origin}, {_num(w.env_steps, ',')} env steps)"
             for a, per in result.weights.items() for s, w in per.items()]
    if lines:
        text += "\n## Weights\n\n" + "\n".join(lines) + "\n"
    return text


def csv_text(result: SeedsResult) -> str:
    """One row per (policy, world, seed) and one per (policy, world) across seeds (``seed`` = ``all``, with the
    standard error); per-seed rows have no ``se``. Steps until collision only: the energy is in the JSON and
    the Markdown."""
    rows = ["policy,world,seed,mean,se,flies_mean,flies_se,circled,episodes"]
    for policy, row in result.table.steps_until_collision.items():
        for world, c in row.items():
            for s, m in c.steps.per_seed.items():
                rows.append(f"{policy},{world},{s},{_num(m, '.3f', '')},,{_num(c.flies.per_seed.get(s), '.3f', '')},,"
                            f"{c.circled.per_seed.get(s, '')},{c.episodes}")
            rows.append(f"{policy},{world},all,{_num(c.steps.mean, '.3f', '')},{_num(c.steps.se, '.3f', '')},"
                        f"{_num(c.flies.mean, '.3f', '')},{_num(c.flies.se, '.3f', '')},"
                        f"{_num(c.circled.mean, '.2f', '')},{c.episodes}")
    return "\n".join(rows) + "\n"


def seeds_chart(result: SeedsResult, path: Path) -> None:
    """One panel per world: the mean over seeds (bar) +- the standard error, each seed's mean as a point."""
    table = result.table.steps_until_collision
    policies = list(table)
    worlds = sorted({w for row in table.values() for w in row})
    cols = min(3, len(worlds))
    rows = math.ceil(len(worlds) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), dpi=110, squeeze=False)
    seeds = [str(s) for s in result.training_seeds]
    for k, world in enumerate(worlds):
        ax = axes[k // cols][k % cols]
        x = np.arange(len(policies))
        spreads = [None if c is None else c.steps for c in (table[p].get(world) for p in policies)]
        means = [math.nan if c is None or c.mean is None else c.mean for c in spreads]
        ses = [0.0 if c is None or c.se is None else c.se for c in spreads]
        ax.bar(x, means, 0.6, yerr=ses, capsize=3, color="0.8", edgecolor="0.4")
        for j, s in enumerate(seeds):
            ys = [math.nan if c is None else c.per_seed.get(s, math.nan) for c in spreads]
            ax.plot(x + (j - (len(seeds) - 1) / 2) * 0.12, ys, "o", ms=4, color=f"C{j}",
                    label=f"seed {s}" if k == 0 else None)
        ax.set_xticks(x, policies, rotation=30, fontsize=8)
        ax.set_title(world, fontsize=10)
        ax.set_ylim(0, result.max_episode_steps * 1.05)
    for k in range(len(worlds), rows * cols):
        axes[k // cols][k % cols].axis("off")
    axes[0][0].set_ylabel("steps until collision")
    fig.legend(loc="lower center", ncol=len(seeds), fontsize=8)
    fig.suptitle(f"Steps until collision across training seeds ({result.depth} depth)\nbar: mean over seeds +- "
                 f"standard error; points: each seed's mean over {result.episodes} episodes", fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 0.93))
    fig.savefig(path)
    plt.close(fig)


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_outputs(result: SeedsResult, out: Path, stem: str) -> list[Path]:
    """``<stem>.json`` (one line), ``.md``, ``.csv`` and ``.png`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.{ext}" for ext in ("json", "md", "csv", "png")]
    _write(paths[0], json.dumps(result.as_dict()) + "\n")
    _write(paths[1], markdown(result))
    _write(paths[2], csv_text(result))
    seeds_chart(result, paths[3])
    return paths


def main(cfg: EvalConfig, seeds: Sequence[int], runs_root: Path, seed_runs: Sequence[str], out: Path,
         as_json: bool = False, ray: RayOptions | None = None) -> int:
    """Entry point of ``uav-oa eval --seeds``; with ``ray``, the shards fly on a Ray cluster
    (:mod:`models.cluster.eval_tasks`, imported only then)."""
    seeds = check_seeds(seeds)
    networks = tuple(p for p in cfg.policies if p not in BASELINES)
    weights = resolve_weights(networks, seeds, runs_root, parse_seed_runs(seed_runs, networks, seeds))
    if ray is None:
        result = run_seeds(cfg, seeds, weights, out)
    else:
        from models.cluster.eval_tasks import ray_runner  # deferred: the ray extra

        with ray_runner(ray, progress=cfg.progress) as runner:
            result = run_seeds(cfg, seeds, weights, out, runner)
    paths = write_outputs(result, out, seeds_stem(seeds) + output_suffix(cfg))
    print(markdown(result), file=sys.stderr if as_json else sys.stdout)
    print(f"eval: wrote {', '.join(str(p) for p in paths)}", file=sys.stderr)
    if as_json:
        print(json.dumps(result.as_dict()))
    return 0


__all__ = ["DEFAULT_RUNS_ROOT", "DEFAULT_SEEDS", "SeedWeights", "SeedsResult", "check_seeds", "main",
           "parse_seed_runs", "resolve_weights", "run_folder", "run_seeds", "seeds_stem", "weights_problem",
           "weights_shard_dir"]
