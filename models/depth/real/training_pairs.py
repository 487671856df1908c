"""Real RGB-D sources as an in-memory training split: what ``uav-oa train depth --finetune --real`` trains on.

Each pair is mapped into the network's camera exactly as ``depth evaluate --real`` maps it
(:func:`~models.depth.real.mapping.network_pair`: the image embedded at the model's angular resolution,
depth nearest-neighbour, masked depth and the frame around the image left out of the loss), so the
fine-tuned generator is scored on the inputs it was trained on. The training part adds each pair
mirrored (a mirrored room is a room; the paper's augmentation flips too), which doubles a few dozen
frames without inventing depth; ``augment`` adds that many copies of each pair seen nearer or farther, moved
in the frame and in other light (:mod:`~models.depth.real.augment`), each mirrored too. Reading is
deterministic (a pair's copies are drawn from the run's seed, the source and the pair alone), so a resumed
run sees the same pairs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from flight.camera import CameraModel
from models.depth.dataset import DepthSplit, depth_m_to_mm
from models.depth.errors import DepthDatasetError
from models.depth.real.augment import RealAugmentConfig, augmented
from models.depth.real.kinds import open_sources
from models.depth.real.mapping import network_pair
from models.depth.real.source import RealSource
from models.depth.real.split import parse_split, split_sources


def sources_split(sources: Sequence[RealSource], size: int, camera: CameraModel, name: str,
                  mirror: bool = False, augment: int = 0, seed: int = 0,
                  augment_cfg: RealAugmentConfig | None = None) -> DepthSplit:
    """Every pair of ``sources`` at the network's ``size`` (``mirror``: each one mirrored as well; ``augment``:
    that many augmented copies of each after it, drawn from ``seed`` within ``augment_cfg``'s ranges), as a
    :class:`~models.depth.dataset.DepthSplit` with a validity mask; ``world`` indexes the sources."""
    if augment < 0:
        raise ValueError(f"augment must be >= 0, got {augment}")
    rgbs, depths, valids, worlds = [], [], [], []
    for k, src in enumerate(sources):
        for i in range(len(src)):
            pair = src.read(i)
            copies = augmented(pair, augment, np.random.default_rng([seed, k, i]), augment_cfg) if augment else []
            for p in (pair, *copies):
                net = network_pair(p, camera, size)
                mm = depth_m_to_mm(np.where(net.valid, net.depth_m, np.nan))  # masked -> 0, never far
                views = [(net.rgb, mm, net.valid)]
                if mirror:
                    views.append((net.rgb[:, ::-1], mm[:, ::-1], net.valid[:, ::-1]))
                for rgb, d, v in views:
                    rgbs.append(np.ascontiguousarray(rgb))
                    depths.append(np.ascontiguousarray(d))
                    valids.append(np.ascontiguousarray(v))
                    worlds.append(k)
    if not rgbs:
        raise DepthDatasetError(f"{name}: the real sources hold no pairs")
    manifest: dict[str, Any] = {"split": name, "worlds": [s.name for s in sources], "count": len(rgbs),
                                "size": size, "real": True}
    return DepthSplit(np.stack(rgbs), np.stack(depths), np.asarray(worlds, np.int16), manifest, None,
                      np.stack(valids))


def real_parts(texts: Sequence[str], split_text: str, size: int, camera: CameraModel | None = None,
               augment: int = 0, seed: int = 0,
               augment_cfg: RealAugmentConfig | None = None) -> tuple[DepthSplit, DepthSplit]:
    """The training part of ``split_text`` over the sources ``texts``: with the mirrored and ``augment``
    augmented copies (to train on) and as recorded (what the checkpoints score: the held-out part is left for
    ``depth evaluate``, so no checkpoint is chosen on it). Every layout and the split are checked before any
    image is read."""
    cam = camera or CameraModel()
    split = parse_split(split_text)
    parts = split_sources(open_sources(texts), split, "train")
    train = sources_split(parts, size, cam, f"real-train ({split.text})", mirror=True, augment=augment, seed=seed,
                          augment_cfg=augment_cfg)
    return train, train.subset(slice(None, None, 2 * (1 + augment)))
