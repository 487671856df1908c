"""How a prediction is scored on a real pair (pure numpy): which pixels, median scaling, the constant baseline.

* Scored pixels: the sensor's reading is valid (not masked), its depth is 0.3-10 m (the network's
  range) and the network saw the pixel (the prediction is finite there).
* ``raw``: the prediction as it is (its metric scale is only meaningful after the camera mapping of
  :mod:`models.depth.real.mapping`).
* ``median_scaled``: the prediction times ``median(true) / median(pred)`` over the image's scored
  pixels, which removes the global scale (a camera's focal length, the scene's size).
* ``constant``: every scored pixel predicted as the image's true median over the same pixels -- the
  baseline that knows the scale and nothing else; a network that does not beat it reads no structure.

All three pool pixels (each scored pixel weighs the same, every image in proportion to its scored
pixels) over the same pixels, with predictions clipped to 0.3-10 m, as the simulated metrics are
(:class:`~models.depth.metrics.MetricAccumulator`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from models.depth.metrics import MetricAccumulator

RANGE_M = (0.3, 10.0)
PREDICTORS = ("raw", "median_scaled", "constant")
METRICS = ("abs_rel", "rmse", "delta1")


def scored_mask(pred_m: np.ndarray, true_m: np.ndarray, valid: np.ndarray,
                range_m: tuple[float, float] = RANGE_M) -> npt.NDArray[np.bool_]:
    """The pixels that are scored (module docstring)."""
    t = np.asarray(true_m, dtype=np.float64)
    return np.asarray(valid, bool) & np.isfinite(t) & (t >= range_m[0]) & (t <= range_m[1]) & np.isfinite(pred_m)


def predictions(pred_m: np.ndarray, true_m: np.ndarray, mask: np.ndarray) -> dict[str, np.ndarray]:
    """The three predictions of one image (``mask`` non-empty), keyed as :data:`PREDICTORS`."""
    true_median = float(np.median(true_m[mask]))
    scale = true_median / float(np.median(pred_m[mask]))
    return {"raw": pred_m, "median_scaled": pred_m * scale, "constant": np.full(pred_m.shape, true_median)}


def _finite_or_none(v: float) -> float | None:
    return None if math.isnan(v) else v


class RealScores:
    """The three predictors' metrics, accumulated image by image."""

    def __init__(self) -> None:
        self.acc = {k: MetricAccumulator(*RANGE_M) for k in PREDICTORS}
        self.pairs = 0

    def add(self, pred_m: np.ndarray, true_m: np.ndarray, valid: np.ndarray) -> None:
        """One image: the prediction at the truth's resolution (NaN where not seen), the truth, its mask."""
        p, t = np.asarray(pred_m, np.float64), np.asarray(true_m, np.float64)
        if p.shape != t.shape:
            raise ValueError(f"prediction {p.shape} and ground truth {t.shape} differ in shape")
        self.pairs += 1
        mask = scored_mask(p, t, valid)
        if not mask.any():
            return
        scored_true = np.where(mask, t, np.nan)  # the accumulator scores the finite, in-range truth only
        for name, pred in predictions(p, t, mask).items():
            self.acc[name].add(pred, scored_true)

    @property
    def pixels(self) -> int:
        """Scored pixels so far."""
        return self.acc["raw"].n

    def result(self) -> dict[str, dict[str, float | None]]:
        """``{predictor: {abs_rel, rmse, delta1}}`` (None where no pixel was scored)."""
        out: dict[str, dict[str, float | None]] = {}
        for name, acc in self.acc.items():
            m: dict[str, Any] = acc.result().as_dict()
            out[name] = {"abs_rel": _finite_or_none(m["abs_rel"]), "rmse": _finite_or_none(m["rmse_m"]),
                         "delta1": _finite_or_none(m["delta1"])}
        return out
