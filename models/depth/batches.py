"""Which pairs each training step uses: a fixed shuffle per epoch, and batches mixed from two parts.

Every index follows from the step, the seed and the part sizes alone, so a resumed run draws exactly the
batches an uninterrupted one would. A mixed batch (real pairs plus simulated ones, ``--mix-sim``) takes a
fixed number from each part; each part runs through its own epochs, so the few real pairs repeat many
times while the simulated part is still on its first pass.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
import torch

PART_SEED_STRIDE = 7919
"""Added to the seed per part, so two parts of one size are not shuffled alike."""


@lru_cache(maxsize=4)
def epoch_perm(n: int, seed: int, epoch: int) -> np.ndarray:
    """The order of ``n`` pairs in ``epoch`` (torch's generator: the same on every platform)."""
    g = torch.Generator().manual_seed(int(seed) * 1_000_003 + int(epoch))
    return torch.randperm(n, generator=g).numpy()


def part_indices(step: int, n: int, take: int, seed: int) -> np.ndarray:
    """The ``take`` pairs of a part of ``n`` that step ``step`` uses (``n // take`` steps an epoch)."""
    if n < 1 or take < 1:
        raise ValueError(f"a part needs n >= 1 and take >= 1, got n={n}, take={take}")
    take = min(take, n)
    epoch, offset = divmod(step, max(1, n // take))
    return epoch_perm(n, seed, epoch)[offset * take:(offset + 1) * take]


def mix_takes(batch: int, share: float) -> tuple[int, int]:
    """How many of a ``batch`` come from the first and the second part when ``share`` is the second's:
    at least one of each when ``0 < share < 1``."""
    if not 0.0 <= share < 1.0:
        raise ValueError(f"the mixed share must be in [0, 1), got {share}")
    if share == 0.0:
        return batch, 0
    second = min(batch - 1, max(1, round(batch * share)))
    return batch - second, second


def mixed_indices(step: int, sizes: Sequence[int], takes: Sequence[int], seed: int) -> np.ndarray:
    """Step ``step``'s indices into the parts laid end to end (part ``k`` starts after parts ``0..k-1``)."""
    out, base = [], 0
    for k, (n, take) in enumerate(zip(sizes, takes, strict=True)):
        if take:
            out.append(base + part_indices(step, n, take, seed + k * PART_SEED_STRIDE))
        base += n
    return np.concatenate(out)
