"""The real-pair evaluation as Markdown, and its sample PNG (RGB | predicted | true, one colour scale a row)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from models.depth.real.protocol import PREDICTORS
from sim.depth_color import depth_to_color

U8 = npt.NDArray[np.uint8]
PANEL_HEIGHT = 240
_LABELS = {"raw": "raw", "median_scaled": "median-scaled", "constant": "constant (true median)"}


class Sample(NamedTuple):
    """One pair shown in the PNG."""

    label: str
    rgb: U8
    pred_m: npt.NDArray[np.float32]
    """At the truth's resolution, NaN where the network did not see."""
    true_m: npt.NDArray[np.float32]
    """NaN where masked."""


def _f(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def markdown(result: dict[str, Any], pairs_by_source: dict[str, int], notes: Sequence[str] = ()) -> str:
    """The per-source and overall table (``result``: the ``--json`` object) and ``notes`` below it."""
    lines = ["| source | pairs | prediction | AbsRel | RMSE (m) | δ<1.25 |", "|---|---|---|---|---|---|"]
    rows = [*((name, scores, pairs_by_source[name]) for name, scores in result["sources"].items()),
            ("all", result["all"], result["pairs"])]
    for name, scores, pairs in rows:
        for k, p in enumerate(PREDICTORS):
            m = scores[p]
            head = f"| {name} | {pairs} |" if k == 0 else "| | |"
            lines.append(f"{head} {_LABELS[p]} | {_f(m['abs_rel'])} | {_f(m['rmse'])} | {_f(m['delta1'])} |")
    return "\n".join([*lines, "", *notes])


def colour_scale_m(true_m: np.ndarray) -> float:
    """A row's colour scale: the 95th percentile of its valid truth, rounded up to 0.5 m (at least 1 m), so a
    few far pixels (ceiling lights, a window) do not wash the near scene out."""
    t = true_m[np.isfinite(true_m)]
    top = float(np.percentile(t, 95)) if t.size else 10.0
    return max(1.0, math.ceil(top * 2.0) / 2.0)


def _colour(depth_m: np.ndarray, max_m: float) -> U8:
    img = depth_to_color(np.asarray(depth_m, np.float32), max_m)
    img[~np.isfinite(depth_m)] = 0  # masked or unseen: black, not far
    return img


def label_panel(img: U8, text: str) -> None:
    """White text on a black strip at the panel's top left (legible on any image)."""
    (w, h), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    cv2.rectangle(img, (0, 0), (w + 8, h + base + 6), (0, 0, 0), cv2.FILLED)
    cv2.putText(img, text, (4, h + 3), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)


def sample_row(s: Sample) -> U8:
    """RGB | predicted | true at :data:`PANEL_HEIGHT`, both depths on the truth's colour scale (named on the row)."""
    max_m = colour_scale_m(s.true_m)
    h, w = s.rgb.shape[:2]
    size = (max(1, round(w * PANEL_HEIGHT / h)), PANEL_HEIGHT)
    panels = [np.ascontiguousarray(cv2.resize(img, size, interpolation=interp), dtype=np.uint8)
              for img, interp in ((s.rgb, cv2.INTER_AREA), (_colour(s.pred_m, max_m), cv2.INTER_NEAREST),
                                  (_colour(s.true_m, max_m), cv2.INTER_NEAREST))]
    label_panel(panels[0], s.label)
    label_panel(panels[1], "predicted")
    label_panel(panels[2], f"true (0-{max_m:g} m)")
    return np.ascontiguousarray(np.concatenate(panels, axis=1), dtype=np.uint8)


def sample_grid(samples: Sequence[Sample]) -> U8:
    """The rows stacked (rows of other widths padded black on the right)."""
    rows = [sample_row(s) for s in samples]
    width = max(r.shape[1] for r in rows)
    padded = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    return np.ascontiguousarray(np.concatenate(padded, axis=0), dtype=np.uint8)
