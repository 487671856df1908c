"""DepthSplit.subset: every per-pair array cut alike, the manifest's count with them."""

from __future__ import annotations

import numpy as np

from models.depth.dataset import DepthSplit


def test_subset_cuts_surfaces_and_masks_with_the_pairs() -> None:
    n = 5
    split = DepthSplit(np.arange(n * 4 * 4 * 3, dtype=np.uint8).reshape(n, 4, 4, 3),
                       np.arange(n * 16, dtype=np.uint16).reshape(n, 4, 4), np.arange(n, dtype=np.int16),
                       {"count": n, "worlds": ["a"]}, np.full((n, 4, 4), 3, np.uint8), np.ones((n, 4, 4), bool))
    half = split.subset(slice(None, None, 2))
    assert [len(a) for a in (half.rgb, half.depth_mm, half.world, half.surface, half.valid)] == [3] * 5
    assert half.manifest == {"count": 3, "worlds": ["a"]} and split.manifest["count"] == n
    picked = split.subset(np.array([4, 0]))
    assert picked.world.tolist() == [4, 0] and np.array_equal(picked.depth_mm[0], split.depth_mm[4])
    bare = split._replace(surface=None, valid=None).subset(slice(0, 2))
    assert bare.surface is None and bare.valid is None and len(bare.rgb) == 2
