"""Depth-prediction metrics, pure numpy, on valid pixels only.

A pixel is valid when its *true* depth is finite and within ``[min_m, max_m]`` (0.3-10 m, the
sensor's range); predictions are clipped to the same range first. Over the valid pixels:

* ``l1_m``: mean ``|pred - true|`` (m);
* ``abs_rel``: mean ``|pred - true| / true``;
* ``rmse_m``: ``sqrt(mean (pred - true)^2)`` (m);
* ``delta1``, ``delta2``, ``delta3``: fraction with ``max(pred/true, true/pred) < 1.25, 1.25^2, 1.25^3``.

Over a data set, :class:`MetricAccumulator` pools *pixels* (every valid pixel weighs the same),
not per-image means.

``delta1_by_depth`` splits delta1 by the true depth of the pixel (bands :data:`DEPTH_BANDS_M`), with
each band's share of the valid pixels: where the error lies matters more to a controller than the
mean (an obstacle at 0.5 m read as 0.7 m is a crash; a wall at 8 m read as 9 m is not).

With per-pixel surface labels (:mod:`sim.surfaces`), ``delta1_by_surface`` splits it by what the pixel
sees (floor, ceiling, wall, obstacle, person), and ``wall_filled`` pools the views where walls are at
least :data:`WALL_FILLED_SHARE` of the valid pixels: a wall that fills the frame shows no floor line or
edge, and its plain or randomly scaled texture no scale, so its distance is ambiguous from one image.
``all_wall`` pools the views that are nothing but wall (:data:`ALL_WALL_SHARE`), where one image does
not tell the distance (:mod:`models.depth.ambiguity` says how well one can guess it); the accumulator
keeps their median true depths and valid pixel counts for that ceiling.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

DELTA_BASE = 1.25
DEPTH_BANDS_M = (0.3, 1.0, 2.0, 4.0, 7.0, 10.0)
"""Edges of the true-depth bands of ``delta1_by_depth`` (m); a band holds ``lo <= d < hi``, the last
one ``d <= hi`` as well."""


WALL_FILLED_SHARE = 0.8
"""A view is wall-filled when walls are at least this share of its valid pixels."""
ALL_WALL_SHARE = 0.995
"""A view is all wall when walls are at least this share of its valid pixels (no floor or ceiling strip
that would show the camera's height)."""
_SURFACE_NAMES = ("none", "floor", "ceiling", "wall", "obstacle", "person")  # sim.surfaces.SURFACES (kept pure)
_WALL = _SURFACE_NAMES.index("wall")


def band_name(lo: float, hi: float) -> str:
    """``"0.3-1"``: the key of a band in ``delta1_by_depth``."""
    return f"{lo:g}-{hi:g}"


@dataclass(frozen=True)
class DepthMetrics:
    """Metrics over the valid pixels of one or many images."""

    l1_m: float
    abs_rel: float
    rmse_m: float
    delta1: float
    delta2: float
    delta3: float
    n_valid: int
    """Valid pixels counted."""
    delta1_by_depth: dict[str, dict[str, float]]
    """Per true-depth band (:func:`band_name`): ``{"share": fraction of the valid pixels, "delta1": ..}``
    (delta1 NaN for an empty band)."""
    delta1_by_surface: dict[str, dict[str, float]] = field(default_factory=dict)
    """Per surface label (floor, ceiling, wall, obstacle, person): ``{"share", "delta1"}`` as the bands;
    empty without labels."""
    wall_filled: dict[str, float] | None = None
    """``{"views", "share", "delta1", "delta1_rest"}``: the wall-filled views (:data:`WALL_FILLED_SHARE`),
    their share of the valid pixels, their delta1 and the other views'; None without labels."""
    all_wall: dict[str, float] | None = None
    """``{"views", "share", "delta1"}``: the all-wall views (:data:`ALL_WALL_SHARE`); None without labels."""

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (for JSON)."""
        return asdict(self)


def valid_mask(true_m: npt.ArrayLike, min_m: float = 0.3, max_m: float = 10.0) -> npt.NDArray[np.bool_]:
    """Pixels whose true depth is finite and within ``[min_m, max_m]``."""
    t = np.asarray(true_m, dtype=np.float64)
    return np.isfinite(t) & (t >= min_m) & (t <= max_m)


def clip_prediction(pred_m: npt.ArrayLike, min_m: float = 0.3, max_m: float = 10.0) -> npt.NDArray[np.float64]:
    """A prediction as the metrics score it: NaN and infinity read as ``max_m``, then clipped to the range."""
    p = np.asarray(pred_m, dtype=np.float64)
    return np.clip(np.nan_to_num(p, nan=max_m, posinf=max_m), min_m, max_m)


class MetricAccumulator:
    """Running sums of the metrics over many images (pixel-pooled)."""

    def __init__(self, min_m: float = 0.3, max_m: float = 10.0) -> None:
        self.min_m, self.max_m = min_m, max_m
        self.n = 0
        self.sum_abs = 0.0
        self.sum_rel = 0.0
        self.sum_sq = 0.0
        self.hits = [0, 0, 0]
        self.band_n = [0] * (len(DEPTH_BANDS_M) - 1)
        self.band_hits = [0] * (len(DEPTH_BANDS_M) - 1)
        self.labelled = False
        self.surface_n = [0] * len(_SURFACE_NAMES)
        self.surface_hits = [0] * len(_SURFACE_NAMES)
        self.filled = [0, 0, 0]  # views, valid pixels, delta1 hits of the wall-filled views
        self.all_wall_hits = 0  # delta1 hits of the all-wall views (their count and pixels: the lists below)
        self.all_wall_depths_m: list[float] = []
        """Median valid true depth of each all-wall view, in the order added."""
        self.all_wall_pixels: list[int] = []
        """Valid pixels of each all-wall view, in the same order."""

    def add(self, pred_m: npt.ArrayLike, true_m: npt.ArrayLike, surface: npt.ArrayLike | None = None) -> None:
        """Add a prediction and its ground truth (same shape: one (H, W) image or a stack (N, H, W)), and
        optionally the surface labels of the same pixels (every call, or none)."""
        p = np.asarray(pred_m, dtype=np.float64)
        t = np.asarray(true_m, dtype=np.float64)
        if p.shape != t.shape:
            raise ValueError(f"prediction {p.shape} and ground truth {t.shape} differ in shape")
        m = valid_mask(t, self.min_m, self.max_m)
        labels = None if surface is None else np.asarray(surface)
        if labels is not None and labels.shape != t.shape:
            raise ValueError(f"surface labels {labels.shape} and ground truth {t.shape} differ in shape")
        if (labels is not None) != self.labelled and (self.labelled or self.n):
            raise ValueError("surface labels were given for some images and not for others")
        tv = t[m]
        pv = clip_prediction(p[m], self.min_m, self.max_m)
        err = pv - tv
        self.n += int(tv.size)
        self.sum_abs += float(np.abs(err).sum())
        self.sum_rel += float((np.abs(err) / tv).sum())
        self.sum_sq += float((err**2).sum())
        ratio = np.maximum(pv / tv, tv / pv)
        for k in range(3):
            self.hits[k] += int((ratio < DELTA_BASE ** (k + 1)).sum())
        hit1 = ratio < DELTA_BASE
        if labels is not None:
            self._add_surfaces(m, hit1, labels, t)
        last = len(DEPTH_BANDS_M) - 2
        for b, (lo, hi) in enumerate(itertools.pairwise(DEPTH_BANDS_M)):
            in_band = (tv >= lo) & ((tv <= hi) if b == last else (tv < hi))
            self.band_n[b] += int(in_band.sum())
            self.band_hits[b] += int((hit1 & in_band).sum())

    def _add_surfaces(
        self, m: npt.NDArray[np.bool_], hit1: npt.NDArray[np.bool_], labels: npt.NDArray[Any], t: npt.NDArray[Any]
    ) -> None:
        """Pool by surface and by wall-filled and all-wall view: ``m`` the valid mask, ``hit1`` delta1 of its
        valid pixels, ``t`` the true depth."""
        self.labelled = True
        hit = np.zeros_like(m)
        hit[m] = hit1
        for k in range(1, len(_SURFACE_NAMES)):
            on = labels == k
            self.surface_n[k] += int((m & on).sum())
            self.surface_hits[k] += int((hit & on).sum())
        views_m = m.reshape(-1, *m.shape[-2:])
        views_hit = hit.reshape(views_m.shape)
        views_wall = (labels == _WALL).reshape(views_m.shape) & views_m
        n_valid = views_m.sum(axis=(1, 2))
        n_wall = views_wall.sum(axis=(1, 2))
        filled = (n_valid > 0) & (n_wall >= WALL_FILLED_SHARE * n_valid)
        all_wall = (n_valid > 0) & (n_wall >= ALL_WALL_SHARE * n_valid)
        self.filled[0] += int(filled.sum())
        self.filled[1] += int(n_valid[filled].sum())
        self.filled[2] += int(views_hit[filled].sum())
        self.all_wall_hits += int(views_hit[all_wall].sum())
        views_t = t.reshape(views_m.shape)
        for i in np.flatnonzero(all_wall):
            self.all_wall_depths_m.append(float(np.median(views_t[i][views_m[i]])))
            self.all_wall_pixels.append(int(n_valid[i]))

    def _surface_result(
        self,
    ) -> tuple[dict[str, dict[str, float]], dict[str, float] | None, dict[str, float] | None]:
        if not self.labelled:
            return {}, None, None
        by_surface = {
            name: {"share": (self.surface_n[k] / self.n) if self.n else math.nan,
                   "delta1": (self.surface_hits[k] / self.surface_n[k]) if self.surface_n[k] else math.nan}
            for k, name in enumerate(_SURFACE_NAMES) if k > 0
        }
        views, n_filled, hits_filled = self.filled
        rest = self.n - n_filled
        wall_filled = {
            "views": float(views),
            "share": (n_filled / self.n) if self.n else math.nan,
            "delta1": (hits_filled / n_filled) if n_filled else math.nan,
            "delta1_rest": ((self.hits[0] - hits_filled) / rest) if rest else math.nan,
        }
        n_all = sum(self.all_wall_pixels)
        all_wall = {"views": float(len(self.all_wall_pixels)), "share": (n_all / self.n) if self.n else math.nan,
                    "delta1": (self.all_wall_hits / n_all) if n_all else math.nan}
        return by_surface, wall_filled, all_wall

    def result(self) -> DepthMetrics:
        """The metrics so far (NaN, with ``n_valid = 0``, when no valid pixel was seen)."""
        bands = {
            band_name(lo, hi): {"share": (self.band_n[b] / self.n) if self.n else math.nan,
                                "delta1": (self.band_hits[b] / self.band_n[b]) if self.band_n[b] else math.nan}
            for b, (lo, hi) in enumerate(itertools.pairwise(DEPTH_BANDS_M))
        }
        by_surface, wall_filled, all_wall = self._surface_result()
        if self.n == 0:
            nan = math.nan
            return DepthMetrics(nan, nan, nan, nan, nan, nan, 0, bands, by_surface, wall_filled, all_wall)
        n = self.n
        return DepthMetrics(
            l1_m=self.sum_abs / n,
            abs_rel=self.sum_rel / n,
            rmse_m=math.sqrt(self.sum_sq / n),
            delta1=self.hits[0] / n,
            delta2=self.hits[1] / n,
            delta3=self.hits[2] / n,
            n_valid=n,
            delta1_by_depth=bands,
            delta1_by_surface=by_surface,
            wall_filled=wall_filled,
            all_wall=all_wall,
        )


def depth_metrics(
    pred_m: npt.ArrayLike, true_m: npt.ArrayLike, min_m: float = 0.3, max_m: float = 10.0,
    surface: npt.ArrayLike | None = None,
) -> DepthMetrics:
    """The metrics of one prediction (or a stack of them) against the true depth (and its surface labels)."""
    acc = MetricAccumulator(min_m, max_m)
    acc.add(pred_m, true_m, surface)
    return acc.result()
