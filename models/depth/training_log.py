"""What a depth training run logs (``log.jsonl``, and the ``history`` of a ``train`` checkpoint), read back.

The records are written by :mod:`models.depth.train`; ``uav-oa depth evaluate`` and the shipped generator's
``meta`` report the training losses they give.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def training_losses(history: list[dict[str, Any]], last_fraction: float = 0.1) -> dict[str, float]:
    """Mean training L1 (normalised) and cGAN (D) loss over the last ``last_fraction`` of the logged steps."""
    rows = [h for h in history if h.get("event") == "train"]
    if not rows:
        return {"l1": math.nan, "cgan": math.nan}
    k = max(1, int(len(rows) * last_fraction))
    tail = rows[-k:]
    return {"l1": float(np.mean([r["g_l1"] for r in tail])), "cgan": float(np.mean([r["d_loss"] for r in tail]))}


__all__ = ["training_losses"]
