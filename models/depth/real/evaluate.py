"""``uav-oa depth evaluate --real SOURCE...``: the depth network on real RGB-D pairs.

Each pair's image is mapped into the network's camera (``embed``, :mod:`models.depth.real.mapping`;
or ``squash``: the whole image squashed to the square input, as ``depth predict`` does, which keeps
no metric scale for a camera other than the training one), predicted, and the depth mapped back to
the truth's pixels, where it is scored (:mod:`models.depth.real.protocol`): raw, median-scaled and the
constant baseline, per source and over all. Writes ``real_report.md``, ``real_report.json`` (the
``--json`` object: ``sources.<name>.{raw,median_scaled,constant}.{abs_rel,rmse,delta1}``, the same
under ``all``, and ``pairs``) and ``real_samples.png`` to the output folder.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from models.depth.checkpoint import load_checkpoint
from models.depth.dataset import spread_indices
from models.depth.estimator import DepthEstimator
from models.depth.real.kinds import open_sources
from models.depth.real.mapping import FILLS, embed_image, truth_through_mapping, unembed_depth
from models.depth.real.protocol import RealScores
from models.depth.real.report import Sample, markdown, sample_grid
from models.depth.real.source import RealPair, RealSource
from models.depth.real.split import check_not_trained_on, parse_split, split_sources, trained_recordings
from models.shipped import DEPTH_NAME, shipped_weights

VIEWS = ("embed", "squash", "truth")
F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class RealEvalConfig:
    """What ``depth evaluate --real`` scores."""

    sources: tuple[str, ...]
    """Source texts, ``[KIND:]PATH[,KEY=VALUE]...``."""
    checkpoint: str | None = None
    """None: the shipped generator."""
    out_dir: str = "runs/depth/real-eval"
    threads: int = 1
    view: str = "embed"
    fill: str = "edge"
    """What ``embed`` shows around the real image (:data:`~models.depth.real.mapping.FILLS`)."""
    samples_per_source: int = 2
    split: str | None = None
    """Score one part of each source (``time:F``, ``order:F``, ``recording``; :mod:`models.depth.real.split`);
    None: every pair."""
    part: str = "test"
    """Which part of ``split``: ``test`` (held out) or ``train``."""


def predict_on_truth(est: DepthEstimator, pair: RealPair, view: str = "embed", fill: str = "edge") -> F32:
    """The network's depth of ``pair`` on the truth's pixels (NaN where the network's camera does not see)."""
    h, w = pair.rgb.shape[:2]
    if view == "squash":
        return est.predict_image(pair.rgb)
    if view == "truth":  # no network: the protocol's ceiling for this camera at the network's input size
        return truth_through_mapping(pair, est.camera, est.input_size)
    if view != "embed":
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    frame = embed_image(pair.rgb, pair.intrinsics, est.camera, fill)
    return unembed_depth(est.predict(frame), pair.intrinsics, w, h, est.camera)


def evaluate_sources(
    sources: Sequence[RealSource], est: DepthEstimator, view: str = "embed", fill: str = "edge",
    samples_per_source: int = 2, progress: bool = True,
) -> tuple[dict[str, Any], list[Sample]]:
    """The ``--json`` object and the sample pairs (evenly spread over each source)."""
    overall = RealScores()
    per_source: dict[str, RealScores] = {}
    samples: list[Sample] = []
    for src in sources:
        if progress:
            print(f"evaluating {src.kind}:{src.root} ({len(src)} pairs) ...", file=sys.stderr)
        scores = per_source[src.name] = RealScores()
        count = min(samples_per_source, len(src))
        show = set(spread_indices(len(src), count).tolist()) if count > 0 else set()
        for i in range(len(src)):
            pair = src.read(i)
            pred = predict_on_truth(est, pair, view, fill)
            scores.add(pred, pair.depth_m, pair.valid)
            overall.add(pred, pair.depth_m, pair.valid)
            if i in show:
                samples.append(Sample(f"{src.name}: {pair.name}", pair.rgb, pred, pair.depth_m))
    result = {"sources": {name: s.result() for name, s in per_source.items()}, "all": overall.result(),
              "pairs": overall.pairs}
    return result, samples


def _notes(cfg: RealEvalConfig, est: DepthEstimator, sources: Sequence[RealSource]) -> list[str]:
    cam = est.camera
    mappings = {"embed": f"each image embedded in the network's {cam.hfov_deg:g} x {cam.vfov_deg:.0f} deg camera "
                         f"(fill: {cfg.fill})",
                "squash": "each image squashed to the network's input (no metric scale for a camera other than the "
                          "training one)",
                "truth": f"no network: the true depth itself through the {cam.hfov_deg:g}-degree camera mapping at the "
                         f"network's {est.input_size} x {est.input_size} input and back (the protocol's ceiling)"}
    mapping = mappings[cfg.view]
    used = " (its input size only)" if cfg.view == "truth" else ""
    lines = [f"Checkpoint {cfg.checkpoint or 'models/weights/depth_g.pt (shipped)'}{used}; {mapping}. Scored: pixels "
             "whose true depth is valid and 0.3-10 m, pixel-weighted; median scaling and the constant (the "
             "image's true median) per image, on the same pixels.", ""]
    if cfg.split is not None:
        lines.append(f"Only the {cfg.part} part of each source (--split {cfg.split}).")
    for src in sources:
        intr = src.intrinsics
        lines.append(f"- {src.name}: {src.kind}:{src.root}, {len(src)} pairs, depth {src.options.units_per_m:g} "
                     f"units/m, fx={intr.fx:g} fy={intr.fy:g} cx={intr.cx:g} cy={intr.cy:g} ({intr.origin})")
    return lines


def fine_tuned_on(checkpoint: str | None) -> tuple[list[str], str] | None:
    """The real source texts and split a checkpoint was fine-tuned on (a run's ``train_config``, or a shipped
    generator's ``meta``); None for one trained on simulated data only."""
    path = Path(checkpoint) if checkpoint is not None else shipped_weights(DEPTH_NAME)
    if checkpoint is None and not path.is_file():
        return None  # DepthEstimator.load says what is missing
    ckpt = load_checkpoint(path)
    record = ckpt.get("train_config") if ckpt.get("kind") == "train" else ckpt.get("meta")
    record = record if isinstance(record, dict) else {}
    texts = list(record.get("real") or [])
    return (texts, str(record.get("real_split"))) if texts else None


def select_sources(cfg: RealEvalConfig) -> list[RealSource]:
    """The sources, reduced to ``cfg.part`` of ``cfg.split``; refuses frames the checkpoint trained on."""
    sources = open_sources(cfg.sources)  # every layout checked before the network loads
    split = parse_split(cfg.split) if cfg.split is not None else None
    trained = fine_tuned_on(cfg.checkpoint)
    if trained is not None:
        check_not_trained_on(sources, trained_recordings(trained[0]), parse_split(trained[1]), split, cfg.part,
                             str(cfg.checkpoint))
    return sources if split is None else split_sources(sources, split, cfg.part)


def main(cfg: RealEvalConfig, as_json: bool = False) -> int:
    """Entry point of ``uav-oa depth evaluate --real``."""
    if cfg.view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {cfg.view!r}")
    if cfg.fill not in FILLS:
        raise ValueError(f"fill must be one of {FILLS}, got {cfg.fill!r}")
    sources = select_sources(cfg)
    est = DepthEstimator.load(cfg.checkpoint, threads=cfg.threads)
    result, samples = evaluate_sources(sources, est, cfg.view, cfg.fill, cfg.samples_per_source)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(result, {s.name: len(s) for s in sources}, _notes(cfg, est, sources))
    (out / "real_report.md").write_text(text + "\n")
    (out / "real_report.json").write_text(json.dumps(result, indent=1) + "\n")
    written = [out / "real_report.md", out / "real_report.json"]
    if samples:
        png = out / "real_samples.png"
        if not cv2.imwrite(str(png), cv2.cvtColor(sample_grid(samples), cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {png}")
        written.append(png)
    print(text, file=sys.stderr if as_json else sys.stdout)
    print(f"wrote {', '.join(map(str, written))}", file=sys.stderr)
    if as_json:
        print(json.dumps(result))
    return 0
