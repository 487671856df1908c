"""``uav-oa depth walls``: on the views a wall fills, does the error follow the wall's texture period?

A textured wall shows ``distance / period``, not the distance (:mod:`models.depth.ambiguity`). If the
network reads distance from the texture's apparent size with some period in mind, its error on a
wall-filled view should grow as the wall's true period departs from that one: too far for a fine
texture, too near for a coarse one. This study finds, for every wall-filled view of a labelled split,
the wall it mostly shows (by re-rendering the ray caster's hit ids at the stored pose) and that wall's
texture and period, and sets them beside the network's error there. Written as ``walls.json``,
``walls.md`` and ``walls.png`` (error against period, by texture).
"""

from __future__ import annotations

import itertools
import json
import math
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from flight.camera import CameraModel
from models.depth.augment import IDENTITY, augment_pair
from models.depth.dataset import DepthSplit, depth_mm_to_m, load_split
from models.depth.errors import DepthDatasetError
from models.depth.estimator import DepthEstimator
from models.depth.metrics import DELTA_BASE, WALL_FILLED_SHARE, valid_mask
from sim.raycast import SRC_STATIC, build_grid, hit_buffers, render_rgbd
from sim.scene import compile_primitives
from sim.simworld import SimulatedWorld
from sim.surfaces import WALL, static_surfaces
from sim.world_io import load_world
from sim.worlds.catalog import world_path

matplotlib.use("Agg")
import matplotlib.pyplot as plt

PERIOD_BANDS_M = (0.3, 0.5, 0.7, 0.9, 1.21)
"""Edges of the period bands of the summary (m); the generator draws wall periods in 0.3-1.2 m."""
SEVERAL_WALLS_SHARE = 0.95
"""A view shows one wall when that wall is at least this share of its wall pixels."""


@dataclass(frozen=True)
class WallView:
    """One wall-filled view, the wall it mostly shows, and the network's error there."""

    index: int
    world: str
    texture: str
    period_m: float
    wall_share: float
    """Share of the wall pixels on that one wall (1: a single wall)."""
    median_depth_m: float
    delta1: float
    log_error: float
    """Median of ``log(pred / true)`` over the valid pixels: > 0 reads the wall too far."""
    response: tuple[float, ...] = ()
    """Per period factor of :func:`wall_views`: the median ``log(pred_f / pred_1)`` over the wall's pixels
    when every wall's period is multiplied by ``f`` and the view rendered again (people left out)."""


def view_error(pred_m: npt.ArrayLike, true_m: npt.ArrayLike) -> tuple[float, float, float]:
    """``(delta1, median log(pred / true), median true depth)`` over the valid pixels of one view
    (predictions clipped to the valid range, as the metrics do)."""
    t = np.asarray(true_m, dtype=np.float64)
    m = valid_mask(t)
    if not m.any():
        raise ValueError("the view has no valid pixel")
    tv = t[m]
    pv = np.clip(np.asarray(pred_m, dtype=np.float64)[m], 0.3, 10.0)
    ratio = pv / tv
    return float((np.maximum(ratio, 1.0 / ratio) < DELTA_BASE).mean()), float(np.median(np.log(ratio))), float(
        np.median(tv)
    )


def summarise(views: list[WallView], period_factors: tuple[float, ...] = ()) -> dict[str, Any]:
    """By texture, by period band and by one wall against several, plus the least-squares fit
    ``log_error = a log(period) + b log(depth) + c`` over the textured walls (``a`` near -1: the
    network reads distance from the texture alone; near 0: not at all), and, with the views'
    ``response`` to ``period_factors``, its median per factor on textured and on plain walls and
    the slope ``median / log f`` on the textured ones (-1: the texture alone; 0: ignored)."""
    def group(sel: list[WallView]) -> dict[str, float]:
        return {"views": len(sel),
                "delta1": float(np.mean([v.delta1 for v in sel])) if sel else math.nan,
                "median_log_error": float(np.median([v.log_error for v in sel])) if sel else math.nan}

    out: dict[str, Any] = {"all": group(views)}
    out["by_texture"] = {t: group([v for v in views if v.texture == t]) for t in sorted({v.texture for v in views})}
    textured = [v for v in views if v.texture != "PLAIN"]
    out["by_period"] = {
        f"{lo:g}-{hi:g}": group([v for v in textured if lo <= v.period_m < hi])
        for lo, hi in itertools.pairwise(PERIOD_BANDS_M)
    }
    out["one_wall"] = group([v for v in views if v.wall_share >= SEVERAL_WALLS_SHARE])
    out["several_walls"] = group([v for v in views if v.wall_share < SEVERAL_WALLS_SHARE])
    fit: dict[str, float] | None = None
    if len(textured) >= 4:
        a = np.array([[math.log(v.period_m), math.log(v.median_depth_m), 1.0] for v in textured])
        y = np.array([v.log_error for v in textured])
        coef = np.linalg.lstsq(a, y, rcond=None)[0]
        fit = {"log_period": float(coef[0]), "log_depth": float(coef[1]), "intercept": float(coef[2]),
               "corr_log_period": float(np.corrcoef(a[:, 0], y)[0, 1])}
    out["fit"] = fit
    out["response"] = {}
    for k, f in enumerate(period_factors):
        tex = [v.response[k] for v in textured if len(v.response) > k]
        plain = [v.response[k] for v in views if v.texture == "PLAIN" and len(v.response) > k]
        med = float(np.median(tex)) if tex else math.nan
        out["response"][f"{f:g}"] = {
            "textured_views": len(tex), "textured": med, "slope": med / math.log(f) if f != 1.0 else math.nan,
            "plain_views": len(plain), "plain": float(np.median(plain)) if plain else math.nan,
        }
    return out


def scaled_walls(world: Any, factor: float) -> Any:
    """``world`` with the texture period of every enclosure wall (``kind == "wall"``) times ``factor``."""
    boxes = tuple(replace(b, material=replace(b.material, scale_m=b.material.scale_m * factor)) if b.kind == "wall"
                  else b for b in world.boxes)
    return replace(world, boxes=boxes)


def _stored_poses(split: DepthSplit, split_dir: Path) -> npt.NDArray[np.float64]:
    """(N, 6) poses of the split's pairs, in :func:`load_split`'s order (shard by shard)."""
    poses = []
    for shard in split.manifest["shards"]:
        with np.load(split_dir / shard["file"]) as z:
            if "pose" not in z.files:
                raise DepthDatasetError(f"{split_dir / shard['file']}: no stored poses")
            poses.append(z["pose"])
    return np.concatenate(poses).astype(np.float64)


def _split_camera(split: DepthSplit, split_dir: Path) -> Any:
    """The camera the split was rendered with (its manifest's), or None for the default one."""
    cfg = split.manifest.get("camera")
    try:
        return CameraModel(**cfg) if isinstance(cfg, dict) else None
    except (TypeError, ValueError) as err:
        raise DepthDatasetError(f"{split_dir}: the manifest's camera {cfg} is not a camera model: {err}") from err


def wall_views(
    split: DepthSplit, split_dir: Path, predict: Any, progress: bool = True, period_factors: tuple[float, ...] = (),
) -> list[WallView]:
    """Every wall-filled view of a labelled split, with its dominant wall's material; ``predict`` maps an
    (S, S, 3) uint8 image to (S, S) metres. With ``period_factors``, each view is rendered again with every
    wall's period times each factor, and :attr:`WallView.response` says how far the prediction moves: an
    estimator that reads distance from the texture alone moves by ``-log f``, one that ignores it by 0.

    Raises:
        DepthDatasetError: a split without surface labels or stored poses, or an augmented one (its views
            are cropped, zoomed and flipped from what its poses render).
    """
    if split.surface is None:
        raise DepthDatasetError(f"{split_dir}: the split has no surface labels (export it again)")
    if split.manifest.get("augmented"):
        raise DepthDatasetError(f"{split_dir}: an augmented split (its views are not what their poses render); "
                                "use a held-out one (val, test)")
    if any(not (f > 0.0 and math.isfinite(f)) for f in period_factors):
        raise ValueError(f"period factors must be finite and > 0, got {period_factors}")
    pose = _stored_poses(split, split_dir)
    camera = _split_camera(split, split_dir)
    true = depth_mm_to_m(split.depth_mm)
    names = split.manifest["worlds"]
    valid = valid_mask(true)
    n_valid = valid.sum(axis=(1, 2))
    n_wall = (valid & (split.surface == WALL)).sum(axis=(1, 2))
    filled = np.flatnonzero((n_valid > 0) & (n_wall >= WALL_FILLED_SHARE * n_valid))
    out: list[WallView] = []
    size = int(split.rgb.shape[1])
    opened: dict[str, tuple[Any, list[Any], npt.NDArray[np.uint8], list[Any]]] = {}
    ids, geo = hit_buffers(0, 0)
    try:
        for i in tqdm(filled, desc="wall-filled views", unit="view", disable=not progress, dynamic_ncols=True):
            name = names[int(split.world[i])]
            if name not in opened:
                w = load_world(world_path(name))
                mats = [p.material for p in w.static_primitives]  # the rows of static_surfaces' table
                table = static_surfaces(w)
                grids = [build_grid(compile_primitives(v.boxes, v.cylinders, v.spheres))
                         for v in (scaled_walls(w, f) for f in period_factors)]
                opened[name] = (SimulatedWorld(w, camera=camera), mats, table, grids)
            sw, mats, static, grids = opened[name]
            cam = sw.camera
            if ids.shape[:2] != (cam.height, cam.width):
                ids, geo = hit_buffers(cam.height, cam.width)  # every pixel is rewritten by each render
            origin, rot = cam.pose_in_world(tuple(pose[i, :3]), *(float(a) for a in pose[i, 3:]))
            no_people = np.zeros((0, sw.crowd.primitives.shape[1]))  # a person in front hides no wall's material
            rays = sw.rays(cam.width, cam.height)
            rgb1, depth1 = render_rgbd(sw.grid, no_people, sw.planes, sw.light, origin, rot, rays, cam.max_depth_m,
                                       (ids, geo))
            rows = ids[..., 1][ids[..., 0] == SRC_STATIC]
            rows = rows[static[rows] == WALL]
            if rows.size == 0:
                continue
            counts = np.bincount(rows)
            mat = mats[int(counts.argmax())]
            d1, log_err, med = view_error(predict(split.rgb[i]), true[i])
            response: list[float] = []
            if grids:  # the render above is the f = 1 baseline: the same world, pose and (no) people
                on_wall = valid[i] & (split.surface[i] == WALL)
                base = np.clip(predict(augment_pair(rgb1, depth1, size, IDENTITY)[0])[on_wall], 0.3, 10.0)
                for grid in grids:
                    rgb, depth = render_rgbd(grid, no_people, sw.planes, sw.light, origin, rot, rays, cam.max_depth_m)
                    p = np.clip(predict(augment_pair(rgb, depth, size, IDENTITY)[0])[on_wall], 0.3, 10.0)
                    response.append(float(np.median(np.log(p / base))))
            out.append(WallView(int(i), name, mat.texture.name, float(mat.scale_m), float(counts.max() / rows.size),
                                med, d1, log_err, tuple(response)))
    finally:
        for sw, *_ in opened.values():
            sw.close()
    return out


def plot(views: list[WallView], path: Path, period_factors: tuple[float, ...] = ()) -> None:
    """Median log error against the wall's period, one colour per texture; beside it, with
    ``period_factors``, how far each view's prediction moves when every period is scaled."""
    panels = 2 if period_factors else 1
    fig, axes = plt.subplots(1, panels, figsize=(7 * panels, 4.5), dpi=110, squeeze=False)
    ax = axes[0, 0]
    for t in sorted({v.texture for v in views}):
        sel = [v for v in views if v.texture == t]
        ax.scatter([v.period_m for v in sel], [v.log_error for v in sel], s=14, alpha=0.7, label=f"{t} ({len(sel)})")
    ax.axhline(0.0, color="k", lw=0.8)
    for y in (math.log(DELTA_BASE), -math.log(DELTA_BASE)):
        ax.axhline(y, color="k", lw=0.6, ls="--")
    ax.set_xlabel("texture period of the wall (m)")
    ax.set_ylabel("median log(predicted / true)")
    ax.set_title("Error against the wall's period (dashed: delta1 band)")
    ax.legend(fontsize=8)
    if period_factors:
        ax = axes[0, 1]
        for k, f in enumerate(period_factors):
            sel = [v for v in views if v.texture != "PLAIN" and len(v.response) > k]
            ax.scatter([v.period_m for v in sel], [v.response[k] for v in sel], s=14, alpha=0.7,
                       label=f"periods x {f:g}")
            ax.axhline(-math.log(f), lw=0.8, ls="--", color=ax.collections[-1].get_facecolor()[0])
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("texture period of the wall (m)")
        ax.set_ylabel("median log(pred with periods x f / pred)")
        ax.set_title("Same views, every wall's period scaled (dashed: texture alone)")
        ax.legend(fontsize=8)
    fig.suptitle("Wall-filled views")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def markdown(summary: dict[str, Any]) -> str:
    """The summary as Markdown tables."""
    def rows(title: str, groups: dict[str, dict[str, float]]) -> list[str]:
        lines = [f"| {title} | views | delta1 | median log(pred/true) |", "|---|---|---|---|"]
        for k, g in groups.items():
            lines.append(f"| {k} | {g['views']} | {g['delta1']:.3f} | {g['median_log_error']:+.2f} |")
        return [*lines, ""]

    lines = ["Wall-filled views (walls >= 80 % of the valid pixels), by the wall they mostly show:", ""]
    lines += rows("texture", summary["by_texture"])
    lines += rows("period (m), textured walls", summary["by_period"])
    lines += rows("walls in view", {"one": summary["one_wall"], "several": summary["several_walls"]})
    if summary.get("response"):
        lines += ["Every wall's period times f, the same views rendered again: median log(pred_f / pred_1) on the "
                  "wall's pixels (reading the texture alone: -log f, slope -1; ignoring it: 0; a plain wall "
                  "cannot change):", "", "| f | textured walls | slope | plain walls |", "|---|---|---|---|"]
        for f, r in summary["response"].items():
            lines.append(f"| {f} | {r['textured']:+.3f} ({r['textured_views']} views) | {r['slope']:+.2f} | "
                         f"{r['plain']:+.3f} ({r['plain_views']} views) |")
        lines.append("")
    fit = summary["fit"]
    if fit:
        lines.append(f"Fit over the textured walls: log(pred/true) = {fit['log_period']:+.2f} log(period) "
                     f"{fit['log_depth']:+.2f} log(depth) {fit['intercept']:+.2f} (correlation with log period "
                     f"{fit['corr_log_period']:+.2f}).")
    return "\n".join(lines) + "\n"


def main(checkpoint: str | None, data_dir: str, split_name: str, out_dir: str, threads: int = 1,
         as_json: bool = False, period_factors: tuple[float, ...] = (0.5, 2.0)) -> int:
    """Entry point of ``uav-oa depth walls``."""
    split_dir = Path(data_dir) / split_name
    split = load_split(split_dir)
    est = DepthEstimator.load(checkpoint, threads=threads)
    views = wall_views(split, split_dir, est.predict_net, period_factors=period_factors)
    if not views:
        raise DepthDatasetError(f"{split_dir}: no wall-filled view")
    summary = summarise(views, period_factors)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = {"checkpoint": checkpoint, "split": str(split_dir), "period_factors": list(period_factors),
              "summary": summary,
              "views": [asdict(v) for v in views]}
    (out / "walls.json").write_text(json.dumps(result, indent=1) + "\n")
    md = markdown(summary)
    (out / "walls.md").write_text(md)
    plot(views, out / "walls.png", period_factors)
    print(md, file=sys.stderr if as_json else sys.stdout)
    print(f"wrote {out / 'walls.json'}, {out / 'walls.md'} and {out / 'walls.png'}", file=sys.stderr)
    if as_json:
        print(json.dumps(summary))
    return 0
