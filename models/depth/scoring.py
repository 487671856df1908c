"""Scoring a generator on a split of RGB-D pairs: its losses and depth metrics, and a grid of its predictions.

What the trainer scores its checkpoints with and ``uav-oa depth evaluate`` builds its tables from.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import torch

from models.depth.ambiguity import generator_wall_ceiling
from models.depth.dataset import DepthSplit, depth_mm_to_m
from models.depth.losses import discriminator_loss, l1_loss
from models.depth.metrics import MetricAccumulator
from models.depth.networks import PatchDiscriminator, UNetGenerator, denormalize_depth, normalize_depth, normalize_rgb
from sim.depth_color import depth_to_color


@torch.inference_mode()
def evaluate_generator(
    gen: UNetGenerator,
    split: DepthSplit,
    disc: PatchDiscriminator | None = None,
    batch: int = 32,
    threads: int | None = None,
    idx: npt.NDArray[np.int64] | None = None,
    wall_ceiling: bool = False,
) -> dict[str, Any]:
    """Metrics of ``gen`` (eval mode) on a split, or on its pairs ``idx``.

    Keys: ``l1`` (normalised space), ``cgan`` (D loss; None without ``disc``), the
    :class:`~models.depth.metrics.DepthMetrics` fields, ``n_images``. ``wall_ceiling`` adds
    ``all_wall["ceiling"]`` on a labelled split of the generator's default walls (the test worlds): the
    Bayes-optimal delta1 on its all-wall views under a one-wall, random-period model, pixel-weighted as
    the metrics are (:mod:`models.depth.ambiguity`).
    Leaves both nets in eval mode.
    """
    if threads is not None:
        torch.set_num_threads(threads)
    gen.eval()
    if disc is not None:
        disc.eval()
    gcfg = gen.config
    acc = MetricAccumulator(gcfg.min_depth_m, gcfg.max_depth_m)
    order = np.arange(len(split.rgb)) if idx is None else np.asarray(idx)
    l1_sum, cgan_sum, n = 0.0, 0.0, 0
    for i in range(0, len(order), batch):
        sel = order[i : i + batch]
        x = normalize_rgb(torch.from_numpy(np.ascontiguousarray(split.rgb[sel])).permute(0, 3, 1, 2))
        true_m = depth_mm_to_m(split.depth_mm[sel])  # (B, S, S) metres, inf = no return
        y = normalize_depth(torch.from_numpy(true_m)[:, None], gcfg)
        fake = gen(x)  # (B, 1, S, S)
        k = len(sel)
        seen = None if split.valid is None else torch.from_numpy(np.ascontiguousarray(split.valid[sel]))[:, None]
        l1_sum += float(l1_loss(fake, y, seen)) * k
        if disc is not None:
            cgan_sum += float(discriminator_loss(disc(x, y), disc(x, fake)).total) * k
        labels = None if split.surface is None else split.surface[sel]
        acc.add(denormalize_depth(fake[:, 0], gcfg).numpy(), true_m, labels)
        n += k
    m = acc.result().as_dict()
    if wall_ceiling and m["all_wall"] is not None:
        m["all_wall"]["ceiling"] = generator_wall_ceiling(acc.all_wall_depths_m, acc.all_wall_pixels)
    return {"l1": l1_sum / max(1, n), "cgan": (cgan_sum / max(1, n)) if disc is not None else None, **m,
            "n_images": n}


@torch.inference_mode()
def sample_grid(gen: UNetGenerator, split: DepthSplit, idx: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    """RGB | predicted | true depth (turbo, near = dark blue) for the pairs ``idx``, one row each."""
    gen.eval()
    sel = np.asarray(idx, dtype=np.int64)
    x = normalize_rgb(torch.from_numpy(np.ascontiguousarray(split.rgb[sel])).permute(0, 3, 1, 2))
    pred = gen.predict_depth(x).numpy()
    rows = []
    for j, i in enumerate(sel):
        true_m = depth_mm_to_m(split.depth_mm[i])
        mx = gen.config.max_depth_m
        rows.append(np.concatenate([split.rgb[i], depth_to_color(pred[j], mx), depth_to_color(true_m, mx)], axis=1))
    return np.ascontiguousarray(np.concatenate(rows, axis=0), dtype=np.uint8)


__all__ = ["evaluate_generator", "sample_grid"]
