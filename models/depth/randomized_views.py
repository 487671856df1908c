"""Randomised RGB-D views of one world: the plain export's viewpoints, drawn anew in every other respect.

Per view (the draws of :mod:`models.depth.randomize`, from the pair's own seed):

1. the camera: a pinhole of ``camera.width x camera.height`` pixels and a horizontal FOV in
   ``camera.hfov_deg``, mounted as the drone's camera (:class:`flight.camera.CameraModel`'s pose);
2. the geometry pass (:func:`sim.raycast.render_depth_hits`): true planar depth and what each pixel hit;
3. the shading pass (:func:`sim.appearance.shade`) with the view's materials and lights -- it reads the
   hits only, so the depth is that of the geometry whatever the appearance;
4. the camera effects (:func:`models.depth.camera_effects.apply_effects`), then H.264 for a share of
   the frames (:mod:`models.depth.h264`, batched per ``H264_CHUNK`` views of a world, per QP);
5. the mapping into the network's camera exactly as a real image is mapped
   (:mod:`models.depth.real.mapping`: embedded at the model's angular resolution, the frame around a
   narrower image filled with its edge pixels; RGB area-averaged, depth and labels nearest-neighbour),
   then a horizontal flip where drawn.

Pixels outside the rendered camera's view have ``valid`` 0, depth NaN (stored as 0: not seen, never
far) and the label ``none``. Each view also records its camera (``hfov, vfov, fx, fy, cx, cy`` at the
rendered size) and its effect parameters.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import asdict
from typing import Any, NamedTuple

import cv2
import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from models.depth.augment import AugmentConfig, AugmentParams
from models.depth.camera_effects import EFFECT_COLUMNS, apply_effects, effect_row
from models.depth.dataset import depth_mm_to_m, load_extra, load_split, spread_indices
from models.depth.h264 import h264_frames
from models.depth.randomize import RandomizeConfig, camera_row, intrinsic_rays, pair_draws, pair_rngs
from models.depth.real.camera import Intrinsics
from models.depth.real.mapping import embed_image, embed_nearest
from models.depth.real.report import label_panel
from models.depth.views import View, ViewpointConfig, view_plans
from sim.appearance import shade
from sim.depth_color import depth_to_color
from sim.raycast import hit_buffers, render_depth_hits
from sim.simworld import SimulatedWorld
from sim.surfaces import NONE, static_surfaces, surface_labels
from sim.world_io import load_world
from sim.worlds.catalog import world_path

U8 = npt.NDArray[np.uint8]
F32 = npt.NDArray[np.float32]

H264_CHUNK = 512
"""Views of a world whose H.264 frames go through ffmpeg together (a frame's result does not depend on it)."""


def split_meta(cfg: RandomizeConfig) -> dict[str, Any]:
    """The manifest fields of a randomised split."""
    return {
        "randomize": asdict(cfg),
        "render_size": [cfg.camera.width, cfg.camera.height],
        "intrinsics": "float32 (N, 6) hfov_deg, vfov_deg, fx, fy, cx, cy of the rendered camera (pixels of "
                      "render_size, before the flip recorded in aug)",
        "effects": list(EFFECT_COLUMNS),
        "valid": "uint8 (N, H, W) 1 where the rendered camera saw the pixel; 0 around a narrower camera's image "
                 "(depth_mm 0 there: not seen, never far)",
    }


def embed_rgb(native: U8, intr: Intrinsics, cam: CameraModel, size: int, flip: bool) -> U8:
    """A rendered image in the network's ``size x size`` input, as :func:`models.depth.real.mapping.network_pair`
    maps a real one (the edge fill), then flipped if ``flip``."""
    rgb = cv2.resize(embed_image(native, intr, cam, "edge"), (size, size), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(rgb[:, ::-1] if flip else rgb, dtype=np.uint8)


def embed_truth(
    depth_m: F32, labels: U8, intr: Intrinsics, cam: CameraModel, size: int, flip: bool
) -> tuple[F32, U8, npt.NDArray[np.bool_]]:
    """Depth (NaN outside the camera's view; ``inf`` stays no return), labels (``none`` outside) and the
    validity mask in the network's input."""
    d = embed_nearest(np.asarray(depth_m, np.float32), intr, cam, size, np.nan)
    lab = embed_nearest(np.asarray(labels, np.uint8), intr, cam, size, NONE)
    if flip:
        d, lab = d[:, ::-1], lab[:, ::-1]
    return np.ascontiguousarray(d), np.ascontiguousarray(lab), ~np.isnan(d)


class _Pending(NamedTuple):
    view: View
    native: U8 | None
    """The camera's image still to be coded as H.264 (None: ``view.rgb`` is final)."""
    qp: int
    intr: Intrinsics
    flip: bool


def _flush(pending: list[_Pending], cam: CameraModel, size: int) -> Iterator[View]:
    """The pending views in order, their H.264 frames coded, one ffmpeg round per QP."""
    idx, natives, qps = [], [], []
    for i, p in enumerate(pending):
        if p.native is not None:
            idx.append(i)
            natives.append(p.native)
            qps.append(p.qp)
    final = dict(zip(idx, h264_frames(natives, qps), strict=True)) if idx else {}
    for i, p in enumerate(pending):
        if i in final:
            yield p.view._replace(rgb=embed_rgb(final[i], p.intr, cam, size, p.flip))
        else:
            yield p.view


def randomized_views(
    world_name: str,
    n: int,
    rng: np.random.Generator,
    cfg: RandomizeConfig,
    *,
    seed: int,
    split: str,
    world_index: int,
    size: int = 128,
    flip: bool = False,
    augment: AugmentConfig | None = None,
    viewpoints: ViewpointConfig | None = None,
    camera: CameraModel | None = None,
    start: int = 0,
) -> Iterator[View]:
    """Views ``start..n-1`` of one world, randomised (module docstring).

    ``rng`` draws the viewpoints as the plain export does (with ``augment``, the plain split's
    augmentation draws are consumed and ignored, so a split of the same name has the same viewpoints);
    ``seed, split, world_index`` and the view's index seed everything else; ``flip`` allows flips.
    """
    vcfg = viewpoints or ViewpointConfig()
    world = load_world(world_path(world_name))
    cr = cfg.camera
    with SimulatedWorld(world, camera=camera) as sw:
        cam = sw.camera
        static = static_surfaces(world)
        ids, geo = hit_buffers(cr.height, cr.width)  # every pixel is rewritten by each render
        bounds, ceiling = world.bounds(), world.ceiling_z
        pending: list[_Pending] = []
        for k, pose, kind, _ in view_plans(sw, n, rng, vcfg, augment):
            if k < start:
                continue
            rngs = pair_rngs(seed, split, world_index, k, cfg.salt)
            intr, app, fx, flipped = pair_draws(rngs, cfg, static, sw.planes, sw.grid.prims, sw.crowd.primitives,
                                                sw.light, bounds, ceiling, flip)
            rays = intrinsic_rays(intr, cr.width, cr.height)
            origin, rot = cam.pose_in_world(pose[:3], pose[3], pose[4], pose[5])
            depth = render_depth_hits(sw.grid, sw.crowd.primitives, sw.planes, origin, rot, rays, cam.max_depth_m,
                                      (ids, geo))
            labels = surface_labels(ids[..., 0], ids[..., 1], static)
            linear = shade((ids, geo), rays, origin, rot, sw.grid.prims, sw.crowd.primitives, app.materials,
                           app.lights, app.env, n_planes=len(sw.planes))
            native = apply_effects(linear, fx)
            d, lab, valid = embed_truth(depth, labels, intr, cam, size, flipped)
            aug = AugmentParams(flipped, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, (0, 1, 2, 3))
            extra = {"valid": valid, "intrinsics": camera_row(intr, cr.width, cr.height), "effects": effect_row(fx)}
            coded_later = fx.h264_qp > 0
            rgb = np.zeros((size, size, 3), np.uint8) if coded_later else embed_rgb(native, intr, cam, size, flipped)
            view = View(rgb, d, pose, kind, aug, lab, extra)
            pending.append(_Pending(view, native if coded_later else None, fx.h264_qp, intr, flipped))
            if len(pending) >= H264_CHUNK:
                yield from _flush(pending, cam, size)
                pending = []
        yield from _flush(pending, cam, size)


# ---- a look at the data ---------------------------------------------------------------------------


def sample_sheet(rgb: U8, depth_m: F32, valid: npt.NDArray[np.bool_], hfov_deg: npt.ArrayLike,
                 columns: int = 8, max_m: float = 10.0) -> U8:
    """Pairs ``(N, S, S, 3)`` / ``(N, S, S)`` as a sheet: each RGB above its true depth (turbo to ``max_m``;
    black where the camera did not see), labelled with its field of view, ``columns`` pairs a row."""
    cells = []
    for i in range(len(rgb)):
        d = depth_to_color(np.where(np.isfinite(depth_m[i]), depth_m[i], max_m).astype(np.float32), max_m)
        d[~valid[i]] = 0
        top = np.ascontiguousarray(rgb[i])
        label_panel(top, f"{float(np.asarray(hfov_deg)[i]):.0f} deg")
        cells.append(np.concatenate([top, d], axis=0))
    blank = np.zeros_like(cells[0])
    cells += [blank] * (-len(cells) % columns)
    rows = [np.concatenate(cells[r : r + columns], axis=1) for r in range(0, len(cells), columns)]
    return np.ascontiguousarray(np.concatenate(rows, axis=0), dtype=np.uint8)


def write_sample_sheet(split_dir: str, out_png: str, count: int = 16, columns: int = 8) -> None:
    """:func:`sample_sheet` of ``count`` pairs spread over a randomised split, as a PNG."""
    split = load_split(split_dir)
    idx = spread_indices(len(split.rgb), min(count, len(split.rgb)))
    valid = split.valid if split.valid is not None else np.ones(split.depth_mm.shape, bool)
    sheet = sample_sheet(split.rgb[idx], depth_mm_to_m(split.depth_mm[idx]), valid[idx],
                         load_extra(split_dir, "intrinsics")[idx, 0], columns)
    if not cv2.imwrite(out_png, cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise OSError(f"could not write {out_png}")


if __name__ == "__main__":
    import sys

    if len(sys.argv) not in (3, 4):
        sys.exit("usage: python -m models.depth.randomized_views SPLIT_DIR OUT.png [COUNT]")
    write_sample_sheet(sys.argv[1], sys.argv[2], int(sys.argv[3]) if len(sys.argv) == 4 else 16)
