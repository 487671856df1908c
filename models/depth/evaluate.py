"""``uav-oa depth evaluate``: the paper's depth table, plus AbsRel / RMSE / delta on the test worlds.

Table 1 (the paper's layout, "Depth network's quantitative analysis"):

=============================  =========================  ==================  ==================
Training set                   Testing set                Training L1, cGAN   Testing L1, cGAN
=============================  =========================  ==================  ==================
Depth-* (simulated)            Depth-* held-out views     ...                 ...
Depth-* (same training)        Shift-* held-out views     ...                 ...
Depth-* + fine-tune on Shift   Shift-* held-out views     ...                 ...
=============================  =========================  ==================  ==================

``L1`` is the generator's L1 in its normalised output space (-1, 1) (what the training minimises,
as the paper's numbers are); ``cGAN`` is the discriminator's loss ``0.5 * (BCE(D(x, y), 1) +
BCE(D(x, G(x)), 0))`` (``ln 2 = 0.693`` at equilibrium); training values are the means over the last
10 % of the logged training steps. Beside them: L1 (m), AbsRel, RMSE (m) and delta1 on valid pixels
(:mod:`models.depth.metrics`). Table 2: the same metrics per test world Env-1..6 and over all.
Written as ``report.md`` and ``report.json``.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import cv2
import numpy as np
import numpy.typing as npt
import torch

from models.cluster.session import RayOptions
from models.depth.checkpoint import config_from_dict, generator_from_checkpoint, load_checkpoint
from models.depth.dataset import DepthSplit, depth_mm_to_m, load_split
from models.depth.errors import DepthCheckpointError
from models.depth.metrics import MetricAccumulator
from models.depth.networks import DiscriminatorConfig, PatchDiscriminator, UNetGenerator
from models.depth.scoring import evaluate_generator, sample_grid
from models.depth.training_log import training_losses


class ScoreJob(NamedTuple):
    """One :func:`evaluate_generator` call of ``depth evaluate``: a model on a split (or one world of it)."""

    model: str
    """The checkpoint's path."""
    split: str
    world: int | None = None
    """Score only the pairs of this world index; None: the whole split."""
    disc: bool = False
    """Also the cGAN loss, with the checkpoint's discriminator where it has one."""
    wall_ceiling: bool = False


Model = tuple["UNetGenerator", "PatchDiscriminator | None", dict[str, float]]


def score(model: Model, split: DepthSplit, job: ScoreJob, batch: int) -> dict[str, Any]:
    """What ``job`` scores (the local evaluation and a Ray task, :mod:`models.cluster.depth_tasks`, alike)."""
    gen, disc, _ = model
    idx = None if job.world is None else np.flatnonzero(split.world == job.world)
    return evaluate_generator(gen, split, disc if job.disc else None, batch, idx=idx, wall_ceiling=job.wall_ceiling)


def world_jobs(model: str, split_name: str, split: DepthSplit) -> list[tuple[str, ScoreJob]]:
    """``(name, job)`` per world of the split that has pairs, then ``"all"``, which alone has the all-wall
    ceiling: it is an expectation over the generator's walls, and one world's few walls can beat it by luck (a
    period near the one the network assumes) (pure)."""
    jobs = [(name, ScoreJob(model, split_name, wi)) for wi, name in enumerate(split.manifest["worlds"])
            if np.any(split.world == wi)]
    return [*jobs, ("all", ScoreJob(model, split_name, wall_ceiling=True))]


def per_world(gen: UNetGenerator, split: DepthSplit, batch: int = 32) -> dict[str, dict[str, Any]]:
    """:func:`evaluate_generator` per world of the split (the test worlds), plus ``"all"`` (:func:`world_jobs`)."""
    model: Model = (gen, None, {})
    return {name: score(model, split, job, batch) for name, job in world_jobs("", "", split)}


class Scorer(Protocol):
    """Scores ``depth evaluate``'s jobs somewhere else (a Ray cluster: :class:`models.cluster.depth_tasks.RayScorer`):
    the results in the jobs' order."""

    def score(self, cfg: EvalConfig, jobs: Sequence[ScoreJob],
              splits: Mapping[str, DepthSplit]) -> list[dict[str, Any]]:
        """Each job's :func:`score`."""


# ---- the report -------------------------------------------------------------------------------


@dataclass(frozen=True)
class EvalConfig:
    """What ``depth evaluate`` scores."""

    checkpoint: str = "runs/depth/best.pt"
    """The Depth-trained checkpoint (a ``train`` checkpoint gives the cGAN column too)."""
    finetuned: str | None = "runs/depth-ft/best.pt"
    """The fine-tuned checkpoint (row 3); None or a missing file leaves the row empty."""
    data_dir: str = "runs/depth-data"
    out_dir: str = "runs/depth/eval"
    limit: int | None = None
    """Score only the first pairs of each split (quick looks)."""
    threads: int = 1
    """torch threads (1: with another busy process on a 2-core machine, 2 threads are many times slower)."""
    batch: int = 32
    baseline_fit: int = 4000
    """Training pairs the trivial baselines are fitted on (:func:`trivial_baselines`)."""


def _load_model(path: str) -> tuple[UNetGenerator, PatchDiscriminator | None, dict[str, float]]:
    ckpt = load_checkpoint(path)
    gen = generator_from_checkpoint(ckpt, path)
    disc = None
    if "discriminator" in ckpt:
        dcfg = config_from_dict(DiscriminatorConfig, ckpt["discriminator_config"], f"{path}: discriminator_config")
        disc = PatchDiscriminator(dcfg)
        disc.load_state_dict(ckpt["discriminator"])
    if "history" in ckpt:
        losses = training_losses(ckpt["history"])
    else:
        losses = dict(ckpt.get("meta", {}).get("train_losses", {"l1": math.nan, "cgan": math.nan}))
    return gen, disc, losses


def evaluate(cfg: EvalConfig, progress: bool = True, scorer: Scorer | None = None) -> dict[str, Any]:
    """Both tables as a JSON-able dict; with ``scorer``, the networks are scored there (a Ray cluster) and the
    tables are the same."""
    torch.set_num_threads(cfg.threads)
    data = Path(cfg.data_dir)
    splits = {name: load_split(data / name, limit=cfg.limit) for name in ("val", "shift_test", "test")}
    models: dict[str, Model] = {cfg.checkpoint: _load_model(cfg.checkpoint)}
    ft_path = cfg.finetuned if cfg.finetuned and Path(cfg.finetuned).is_file() else None
    if ft_path is not None:
        models[ft_path] = _load_model(ft_path)
    rows: list[tuple[str, str, str]] = [("Depth-*", "Depth-* held-out views", "val"),
                                        ("Depth-* (same training)", "Shift-* held-out views", "shift_test")]
    jobs = [ScoreJob(cfg.checkpoint, split, disc=True) for _, _, split in rows]
    if ft_path is not None:
        rows.append(("Depth-* + fine-tune on Shift-*", "Shift-* held-out views", "shift_test"))
        jobs.append(ScoreJob(ft_path, "shift_test", disc=True))
    worlds = {"depth": world_jobs(cfg.checkpoint, "test", splits["test"])}
    if ft_path is not None:
        worlds["finetuned"] = world_jobs(ft_path, "test", splits["test"])
    jobs += [job for named in worlds.values() for _, job in named]
    if scorer is not None:
        results = scorer.score(cfg, jobs, splits)
    else:
        results = []
        for k, job in enumerate(jobs):
            if progress and k < len(rows):
                print(f"evaluating {job.model} on {rows[k][1]} ...", file=sys.stderr)
            elif progress and k == len(rows):
                print("evaluating on the test worlds Env-1..6 ...", file=sys.stderr)
            results.append(score(models[job.model], splits[job.split], job, cfg.batch))
    table: list[dict[str, Any]] = []
    for (train, test, _), job, result in zip(rows, jobs, results, strict=False):
        tl = models[job.model][2]
        table.append({"training_set": train, "testing_set": test, "model": job.model, "train_l1": tl.get("l1"),
                      "train_cgan": tl.get("cgan"), "test": result})
    if ft_path is None:
        table.append({"training_set": "Depth-* + fine-tune on Shift-*", "testing_set": "Shift-* held-out views",
                      "model": None, "train_l1": None, "train_cgan": None, "test": None})
    rest = iter(results[len(rows):])
    envs = {key: {name: next(rest) for name, _ in named} for key, named in worlds.items()}
    fit = load_split(data / "train", limit=cfg.baseline_fit)
    baselines = {"val": trivial_baselines(fit, splits["val"]), "test": trivial_baselines(fit, splits["test"])}
    return {"table": table, "test_worlds": envs, "baselines": baselines, "checkpoint": cfg.checkpoint,
            "finetuned": ft_path, "data_dir": cfg.data_dir, "limit": cfg.limit}


def _f(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.{digits}f}"


def markdown(result: dict[str, Any]) -> str:
    """Both tables as Markdown."""
    lines = [
        "| Training set | Testing set | Train L1 | Train cGAN | Test L1 | Test cGAN | L1 (m) | AbsRel | RMSE (m) "
        "| δ<1.25 |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["table"]:
        t = r["test"] or {}
        lines.append(f"| {r['training_set']} | {r['testing_set']} | {_f(r['train_l1'])} | {_f(r['train_cgan'])} | "
                     f"{_f(t.get('l1'))} | {_f(t.get('cgan'))} | {_f(t.get('l1_m'))} | {_f(t.get('abs_rel'))} | "
                     f"{_f(t.get('rmse_m'))} | {_f(t.get('delta1'))} |")
    lines += ["", "L1: generator output space (-1, 1), log-depth scaled; cGAN: discriminator loss (ln 2 = 0.693 at "
              "equilibrium); metric columns on valid pixels (0.3-10 m).", ""]
    for model, table in result["test_worlds"].items():
        lines += [f"Test worlds ({model} model):", "",
                  "| world | L1 (m) | AbsRel | RMSE (m) | δ<1.25 | δ<1.25² | δ<1.25³ | views |",
                  "|---|---|---|---|---|---|---|---|"]
        for world, m in table.items():
            lines.append(f"| {world} | {_f(m['l1_m'])} | {_f(m['abs_rel'])} | {_f(m['rmse_m'])} | "
                         f"{_f(m['delta1'])} | {_f(m['delta2'])} | {_f(m['delta3'])} | {m['n_images']} |")
        lines.append("")
        lines += _band_table(f"delta1 by true depth ({model} model; share of the valid pixels in brackets):",
                             {w: m for w, m in table.items() if "delta1_by_depth" in m})
        lines += _surface_table(f"delta1 by surface ({model} model; share of the valid pixels in brackets), and "
                                "the wall-filled views (walls >= 80 % of the valid pixels: no floor line, no "
                                "edge, the wall's distance ambiguous from one image), the all-wall views "
                                "(walls >= 99.5 %) and their ceiling, the Bayes-optimal delta1 of one image of "
                                "one wall whose texture period is unknown (models/depth/ambiguity.py; over all "
                                "views only):",
                                {w: m for w, m in table.items() if m.get("wall_filled")})
    if "baselines" in result:
        lines += ["Trivial baselines (no image; fitted on the training split):", "",
                  "| predictor | scored on | L1 (m) | AbsRel | RMSE (m) | δ<1.25 |", "|---|---|---|---|---|---|"]
        for split_name, b in result["baselines"].items():
            for name in ("median", "mean_image"):
                m = b[name]
                lines.append(f"| {name} | {split_name} | {_f(m['l1_m'])} | {_f(m['abs_rel'])} | {_f(m['rmse_m'])} | "
                             f"{_f(m['delta1'])} |")
        lines.append("")
    return "\n".join(lines)


def _band_table(title: str, rows: dict[str, dict[str, Any]]) -> list[str]:
    """Markdown rows of delta1 per true-depth band (empty when no row has the bands)."""
    if not rows:
        return []
    bands = list(next(iter(rows.values()))["delta1_by_depth"])
    lines = [title, "", "| world | " + " | ".join(f"{b} m" for b in bands) + " |", "|---" * (len(bands) + 1) + "|"]
    for world, m in rows.items():
        cells = [f"{_f(v['delta1'], 2)} ({_f(v['share'], 2)})" for v in m["delta1_by_depth"].values()]
        lines.append(f"| {world} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _surface_table(title: str, rows: dict[str, dict[str, Any]]) -> list[str]:
    """Markdown rows of delta1 per surface and of the wall-filled views (empty for unlabelled splits)."""
    if not rows:
        return []
    names = list(next(iter(rows.values()))["delta1_by_surface"])
    lines = [title, "", "| world | " + " | ".join(names) + " | wall-filled views | the other views "
             "| all-wall views | their ceiling |", "|---" * (len(names) + 5) + "|"]
    for world, m in rows.items():
        cells = [f"{_f(v['delta1'], 2)} ({_f(v['share'], 2)})" for v in m["delta1_by_surface"].values()]
        wf, aw = m["wall_filled"], m.get("all_wall") or {}
        cells += [f"{_f(wf['delta1'], 2)} ({_f(wf['share'], 2)}, {int(wf['views'])} views)", _f(wf["delta1_rest"], 2),
                  f"{_f(aw.get('delta1'), 2)} ({int(aw.get('views', 0))} views)", _f(aw.get("ceiling"), 2)]
        lines.append(f"| {world} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def write_report(result: dict[str, Any], out_dir: str | Path) -> tuple[Path, Path]:
    """``report.md`` and ``report.json`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md, js = out / "report.md", out / "report.json"
    md.write_text(markdown(result) + "\n")
    js.write_text(json.dumps(result, indent=1) + "\n")
    return md, js


def test_world_samples(gen: UNetGenerator, test: DepthSplit) -> npt.NDArray[np.uint8]:
    """The sample grid of the first held-out view of each test world (one row per world, in order)."""
    idx = [int(np.flatnonzero(test.world == wi)[0]) for wi in range(len(test.manifest["worlds"]))
           if np.any(test.world == wi)]
    return sample_grid(gen, test, idx)


def write_test_world_samples(cfg: EvalConfig) -> Path:
    """``out_dir/test_world_samples.png``: RGB | predicted | true for one view per test world."""
    gen, _, _ = _load_model(cfg.checkpoint)
    grid = test_world_samples(gen, load_split(Path(cfg.data_dir) / "test", limit=cfg.limit))
    out = Path(cfg.out_dir) / "test_world_samples.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR)):
        raise OSError(f"could not write {out}")
    return out


def main(cfg: EvalConfig, as_json: bool = False, ray: RayOptions | None = None) -> int:
    """Entry point of ``uav-oa depth evaluate``; with ``ray``, scored on a Ray cluster
    (:mod:`models.cluster.depth_tasks`, imported only then)."""
    if not Path(cfg.checkpoint).is_file():
        raise DepthCheckpointError(f"depth checkpoint {cfg.checkpoint} does not exist")
    if ray is None:
        result = evaluate(cfg)
    else:
        from models.cluster.depth_tasks import scorer  # deferred: the ray extra

        with scorer(ray) as on_ray:
            result = evaluate(cfg, scorer=on_ray)
    md, js = write_report(result, cfg.out_dir)
    png = write_test_world_samples(cfg)
    print(markdown(result), file=sys.stderr if as_json else sys.stdout)
    print(f"wrote {md}, {js} and {png}", file=sys.stderr)
    if as_json:
        print(json.dumps(result))
    return 0


def trivial_baselines(train: DepthSplit, test: DepthSplit, min_m: float = 0.3, max_m: float = 10.0) -> dict[str, Any]:
    """Metrics of two predictors that ignore the image, fitted on ``train``, scored on ``test``:

    * ``median``: the median valid training depth everywhere;
    * ``mean_image``: the per-pixel geometric mean of the training depth (the average scene: the
      floor's gradient at the bottom, far at the centre) -- a network must beat both.
    """
    t = np.clip(np.nan_to_num(depth_mm_to_m(train.depth_mm), posinf=max_m), min_m, max_m)  # (N, S, S)
    median = float(np.median(t))
    mean_image = np.exp(np.log(t).mean(axis=0))  # (S, S)
    out: dict[str, Any] = {}
    for name, pred in (("median", np.full(test.depth_mm.shape[1:], median)), ("mean_image", mean_image)):
        acc = MetricAccumulator(min_m, max_m)
        for i in range(0, len(test.depth_mm), 256):
            chunk = depth_mm_to_m(test.depth_mm[i : i + 256])
            acc.add(np.broadcast_to(pred, chunk.shape), chunk)
        out[name] = acc.result().as_dict()
    out["median_m"] = median
    return out
