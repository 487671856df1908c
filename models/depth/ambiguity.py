"""How well a single-image depth estimator can do on a view that shows nothing but one wall.

Our renderer's shading is Lambert under a directional light, and a texture is a function of the
surface coordinates divided by its period. So a wall at distance ``d`` with period ``s`` renders the
same image as the wall at ``k d`` with period ``k s`` (the scene scaled about the camera; checked in
``tests/models/test_depth_ambiguity.py``), and a plain wall the same image at every distance. From one image,
a textured wall therefore shows ``d / s`` and not ``d``; a plain one shows nothing of its distance.

:func:`scale_ambiguity_ceiling` is the delta1 of the Bayes-optimal estimator under a one-wall,
random-period model. It knows everything but the scale: each view's depth *shape*, the distribution
of the views' depths (the split's own) and the period's (the world generator's,
:data:`sim.worldgen.looks.WALL_PERIOD_RANGE_M`). It picks the scale that most probably lies within the
delta threshold of the truth, and a view then scores 1 or 0 as a whole.
:class:`models.depth.metrics.MetricAccumulator` collects the depths of a split's all-wall views
(``ALL_WALL_SHARE``).

It is a ceiling in expectation over the walls the generator draws, for views of one wall of one
material. A given wall whose period happens to be the one an estimator assumes can do better (the
brick wall of Env-3 does), and views of several walls (a corner) also show the ratio of their
periods, which tells more: it is not a bound on every view of every world. Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from sim.scene import Texture
from sim.worldgen.looks import WALL_PERIOD_RANGE_M, WALL_TEXTURES


def _best_window(x: npt.NDArray[np.float64], mass: npt.NDArray[np.float64], width: float) -> npt.NDArray[np.float64]:
    """Largest total ``mass`` (..., N) of points ``x`` (sorted, N) inside any window ``[x_i, x_i + width)``."""
    right = np.searchsorted(x, x + width, side="left")  # first point at or beyond the window's end
    c = np.concatenate([np.zeros((*mass.shape[:-1], 1)), np.cumsum(mass, axis=-1)], axis=-1)
    return np.max(c[..., right] - c[..., : len(x)], axis=-1)


def scale_ambiguity_ceiling(
    view_depths_m: Sequence[float] | npt.ArrayLike,
    period_range_m: tuple[float, float],
    plain_share: float,
    base: float = 1.25,
    steps: int = 4000,
    weights: Sequence[float] | npt.ArrayLike | None = None,
) -> float:
    """Bayes-optimal delta1 (threshold ``base``) over views of a wall at the given depths.

    ``view_depths_m``: one depth per view (its median), the prior the estimator is granted;
    ``weights``: each view's weight in the result (its valid pixels, to pool pixels as the metrics
    do; default equal), also its weight in that prior;
    ``period_range_m``: the texture period, uniform in it; ``plain_share``: the walls with no texture
    (their distance shows nothing, so the estimator can only pick the likeliest depth band).
    ``steps``: the resolution of the integral over the observed ``log(d / s)``.

    Raises:
        ValueError: no depths, a depth or period that is not positive, a share outside [0, 1], bad weights.
    """
    d = np.asarray(view_depths_m, dtype=np.float64).ravel()
    lo, hi = period_range_m
    if d.size == 0:
        raise ValueError("scale_ambiguity_ceiling needs at least one view depth")
    if not (np.all(np.isfinite(d)) and d.min() > 0.0):
        raise ValueError("view depths must be finite and > 0 m")
    w = np.ones(d.size) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    if w.shape != d.shape or not (np.all(np.isfinite(w)) and w.min() >= 0.0 and w.sum() > 0.0):
        raise ValueError(f"weights must be {d.size} finite values >= 0 with a positive sum")
    order = np.argsort(d, kind="stable")
    d, w = d[order], w[order] / w.sum()
    if not 0.0 < lo < hi:
        raise ValueError(f"period range must satisfy 0 < low < high, got {period_range_m}")
    if not 0.0 <= plain_share <= 1.0:
        raise ValueError(f"plain_share must lie in [0, 1], got {plain_share}")
    x = np.log(d)
    width = 2.0 * math.log(base)  # |log pred - log true| < log base
    plain = float(_best_window(x, w, width))
    # observed z = log d - log s; log s has density e^y / (hi - lo) on [log lo, log hi]
    ylo, yhi = math.log(lo), math.log(hi)
    z = np.linspace(x[0] - yhi, x[-1] - ylo, steps)
    y = x[None, :] - z[:, None]  # (Z, N): the log period each view would need to show z
    density = np.where((y >= ylo) & (y <= yhi), np.exp(y) / (hi - lo), 0.0) * w[None, :]
    textured = float(np.trapezoid(_best_window(x, density, width), z))
    return plain_share * plain + (1.0 - plain_share) * min(1.0, textured)


def generator_wall_ceiling(view_depths_m: Sequence[float], weights: Sequence[float] | None = None) -> float:
    """:func:`scale_ambiguity_ceiling` under the world generator's walls of the default texture set (the
    test worlds Env-*, and the Depth-* worlds but Depth-09, whose walls are all plain):
    :data:`sim.worldgen.looks.WALL_TEXTURES`, :data:`~sim.worldgen.looks.WALL_PERIOD_RANGE_M`; NaN for no views."""
    if len(view_depths_m) == 0:
        return math.nan
    plain = WALL_TEXTURES.count(Texture.PLAIN) / len(WALL_TEXTURES)
    return scale_ambiguity_ceiling(view_depths_m, WALL_PERIOD_RANGE_M, plain, weights=weights)
