"""``uav-oa depth compare``: parts 1 and 2 of the shipping rule for a new generator (docs/depth.md).

1. *Real images*: pooled median-scaled delta1 over real pairs the candidate was not trained on rises
   above the shipped (``--against``) generator's on the same pairs.
2. *Simulated test worlds*: on the same views (Env-1..6, 1,200 of them), the candidate's delta1 is not
   lower than the shipped one's by more than the standard error of the paired difference: the per-view
   differences of delta1, their standard deviation over the square root of the number of views.

Beside part 2 it tests each world alone the same way (``worlds.paired``) and names the worlds whose views
fall by more than their standard error: the pooled figure can rise while the hardest worlds fall (the
2026-12-21 candidate passed part 2 at +0.007 with Env-6 and Env-4 lower, and failed part 3 in Env-6), so a
world named there is where to look at the flights first.

Part 3 (the predicted-depth DARQN flight table) is a flight evaluation, ``uav-oa eval --policy darqn
--predicted-depth --depth-checkpoint CKPT``; this command names it and does not fly.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from models.depth.checkpoint import generator_from_checkpoint, load_checkpoint
from models.depth.dataset import DepthSplit, depth_mm_to_m, load_split
from models.depth.estimator import DepthEstimator
from models.depth.metrics import DELTA_BASE, clip_prediction, valid_mask
from models.depth.networks import UNetGenerator, denormalize_depth, normalize_rgb
from models.depth.real.evaluate import RealEvalConfig, evaluate_sources, select_sources
from models.shipped import DEPTH_NAME, shipped_weights

F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class PairedDelta1:
    """Two generators' delta1 on the same views, and the rule's test on their per-view differences."""

    views: int
    against: float
    """Pooled delta1 of the shipped (reference) generator."""
    candidate: float
    mean_view_diff: float
    """Mean over views of candidate minus reference delta1."""
    se: float
    """Standard error of that mean: the per-view differences' standard deviation over sqrt(views)."""

    @property
    def within(self) -> bool:
        """Part 2 of the rule holds: the candidate is not lower by more than one standard error."""
        return self.mean_view_diff >= -self.se

    def as_dict(self) -> dict[str, Any]:
        """For JSON."""
        return {"views": self.views, "against": self.against, "candidate": self.candidate,
                "mean_view_diff": self.mean_view_diff, "se": self.se, "within": self.within}


def view_hits(pred_m: npt.ArrayLike, true_m: npt.ArrayLike, min_m: float = 0.3,
              max_m: float = 10.0) -> tuple[F64, F64]:
    """Per view of an (N, H, W) stack: delta1 hits and scored pixels, by the pooled metrics' own rules
    (:func:`~models.depth.metrics.valid_mask`, :func:`~models.depth.metrics.clip_prediction`)."""
    t = np.asarray(true_m, np.float64)
    ok = valid_mask(t, min_m, max_m)
    p = clip_prediction(pred_m, min_m, max_m)
    safe = np.where(ok, t, 1.0)
    ratio = np.maximum(p / safe, safe / p)
    return ((ratio < DELTA_BASE) & ok).sum(axis=(1, 2)).astype(np.float64), ok.sum(axis=(1, 2)).astype(np.float64)


def paired_delta1(ref: tuple[F64, F64], cand: tuple[F64, F64]) -> PairedDelta1:
    """The rule's part 2 from each generator's per-view (hits, pixels) on the same views; views without a
    scored pixel are left out of the paired difference."""
    (h0, n0), (h1, n1) = ref, cand
    if h0.shape != h1.shape or not np.array_equal(n0, n1):
        raise ValueError("the two generators were not scored on the same views")
    keep = n0 > 0
    if not keep.any():
        raise ValueError("no view has a scored pixel")
    d = h1[keep] / n0[keep] - h0[keep] / n0[keep]
    se = float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else math.inf
    return PairedDelta1(int(keep.sum()), float(h0.sum() / n0.sum()), float(h1.sum() / n1.sum()), float(d.mean()), se)


@torch.inference_mode()
def score_views(gen: UNetGenerator, split: DepthSplit, batch: int = 32) -> tuple[F64, F64]:
    """``gen``'s per-view delta1 hits and scored pixels over a split."""
    gen.eval()
    hits, pixels = [], []
    for i in range(0, len(split.rgb), batch):
        x = normalize_rgb(torch.from_numpy(np.ascontiguousarray(split.rgb[i:i + batch])).permute(0, 3, 1, 2))
        pred = denormalize_depth(gen(x)[:, 0], gen.config).numpy()
        h, n = view_hits(pred, depth_mm_to_m(split.depth_mm[i:i + batch]), gen.config.min_depth_m,
                         gen.config.max_depth_m)
        hits.append(h)
        pixels.append(n)
    return np.concatenate(hits), np.concatenate(pixels)


def _generator(path: Path) -> UNetGenerator:
    return generator_from_checkpoint(load_checkpoint(path), str(path))


def per_world(split: DepthSplit, scored: tuple[F64, F64]) -> dict[str, float]:
    """Pooled delta1 per world of the split."""
    hits, pixels = scored
    out = {}
    for k, name in enumerate(split.manifest.get("worlds", [])):
        sel = split.world == k
        if pixels[sel].sum() > 0:
            out[str(name)] = float(hits[sel].sum() / pixels[sel].sum())
    return out


def paired_per_world(split: DepthSplit, ref: tuple[F64, F64], cand: tuple[F64, F64]) -> dict[str, PairedDelta1]:
    """The paired test on each world's views alone (worlds with fewer than two scored views left out)."""
    out = {}
    for k, name in enumerate(split.manifest.get("worlds", [])):
        sel = split.world == k
        if (ref[1][sel] > 0).sum() >= 2:
            out[str(name)] = paired_delta1((ref[0][sel], ref[1][sel]), (cand[0][sel], cand[1][sel]))
    return out


def compare_simulated(candidate: Path, against: Path, split: DepthSplit) -> dict[str, Any]:
    """Part 2 on a loaded split: both generators' delta1, per world, and the paired test, pooled and per world."""
    ref, cand = score_views(_generator(against), split), score_views(_generator(candidate), split)
    paired = paired_per_world(split, ref, cand)
    return {**paired_delta1(ref, cand).as_dict(),
            "worlds": {"against": per_world(split, ref), "candidate": per_world(split, cand),
                       "paired": {w: t.as_dict() for w, t in paired.items()}},
            "worlds_lower": [w for w, t in paired.items() if not t.within]}


def compare_real(candidate: Path, against: Path, sources: Sequence[str], split: str | None,
                 part: str) -> dict[str, Any]:
    """Part 1: each generator's real-image scores on the same pairs (frames a checkpoint trained on refused)."""
    out: dict[str, Any] = {}
    for tag, path in (("against", against), ("candidate", candidate)):
        cfg = RealEvalConfig(sources=tuple(sources), checkpoint=str(path), split=split, part=part)
        result, _ = evaluate_sources(select_sources(cfg), DepthEstimator.load(str(path)), samples_per_source=0,
                                     progress=False)
        out[tag] = result
    if out["against"]["pairs"] != out["candidate"]["pairs"]:  # e.g. a split read from one checkpoint only
        raise ValueError(f"depth compare --real: the two generators were scored on different pairs "
                         f"({out['against']['pairs']} against {out['candidate']['pairs']}); give --real-split and "
                         f"--part so both score the same frames")
    a, c = out["against"]["all"]["median_scaled"]["delta1"], out["candidate"]["all"]["median_scaled"]["delta1"]
    return {**out, "pairs": out["candidate"]["pairs"], "rises": bool(c > a)}


def main(candidate: Path, against: Path | None, data: Path | None, split_name: str, sources: Sequence[str],
         real_split: str | None, part: str, threads: int, as_json: bool) -> int:
    """Entry point: prints the rule's parts 1 and 2 (JSON with ``--json``); 0 whether or not they hold."""
    torch.set_num_threads(threads)
    ref = against or shipped_weights(DEPTH_NAME)
    if data is None and not sources:
        raise ValueError("nothing to compare on: give --data DIR (the simulated test worlds) and/or --real SOURCE...")
    result: dict[str, Any] = {"candidate": str(candidate), "against": str(ref)}
    if sources:
        result["real"] = compare_real(candidate, ref, sources, real_split, part)
    if data is not None:
        result["simulated"] = {"split": split_name, **compare_simulated(candidate, ref, load_split(data / split_name))}
    result["flight"] = (f"part 3: uav-oa eval --policy darqn --predicted-depth --episodes 20 --no-energy "
                        f"--depth-checkpoint {candidate}, and the same with {ref}")
    lines = [f"candidate {candidate} against {ref}"]
    if "real" in result:
        r = result["real"]
        d0, d1 = (r[k]["all"]["median_scaled"]["delta1"] for k in ("against", "candidate"))
        lines.append(f"1. real images ({r['pairs']} pairs): median-scaled delta1 {d0:.3f} -> {d1:.3f}: "
                     f"{'rises' if r['rises'] else 'does not rise'}")
    if "simulated" in result:
        s = result["simulated"]
        lines.append(f"2. {split_name} ({s['views']} views): delta1 {s['against']:.3f} -> {s['candidate']:.3f}, paired "
                     f"per-view difference {s['mean_view_diff']:+.4f} (standard error {s['se']:.4f}): "
                     f"{'within' if s['within'] else 'NOT within'} its standard error")
        each = ", ".join(f"{w} {t['mean_view_diff']:+.3f} ({t['se']:.3f})" for w, t in s["worlds"]["paired"].items())
        lower = ", ".join(s["worlds_lower"]) or "none"
        lines.append(f"   per world (paired difference, standard error): {each}; lower by more than their standard "
                     f"error: {lower}")
    lines.append(result["flight"])
    print("\n".join(lines), file=sys.stderr if as_json else sys.stdout)
    if as_json:
        print(json.dumps(result))
    return 0
