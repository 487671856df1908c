"""The views of the depth data: where the camera is put in a world, and what it sees there.

Viewpoints. In each world the camera (the shared :class:`flight.camera.CameraModel`, 320x240 native,
90 deg HFOV, 0.1 m ahead of the centre) is placed at heights ``U(0.9, 1.5)`` m, random yaw, roll and
pitch ``N(0, 2.5 deg)`` clipped to +-6 deg (a multirotor tilts to accelerate), with the drone's
centre at least 0.35 m from every obstacle (people included) and inside the world's enclosure
(eight horizontal rays must all hit a wall). Three kinds, mixed 40/30/30 %:

* ``free``: anywhere in the free space;
* ``near``: the same with 0.35-1.0 m clearance (close to walls, crates, poles, tables, people);
* ``look``: 0.5-4 m from a random non-wall obstacle or a person, facing it (+-15 deg).

People walk 0.2-2 s between two views of a world, so they are seen in many places.

Each view is rendered at the native size and resized to ``size x size`` exactly as the estimator
preprocesses camera frames (RGB area-averaged; depth nearest-neighbour), the squash that keeps
both FOVs (:meth:`CameraModel.resized`). Augmented splits apply :mod:`models.depth.augment` (the
paper's random flip, jitter, brightness, saturation, contrast, sharpness) to every view, each view
once (the paper augments offline too); held-out splits are never augmented.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from flight.camera import CameraModel
from models.depth.augment import IDENTITY, AugmentConfig, AugmentParams, augment_pair, draw_params, geometric_labels
from models.depth.errors import DepthDatasetError
from sim.raycast import cast_ray, hit_buffers, render_rgbd
from sim.simworld import SimulatedWorld
from sim.surfaces import static_surfaces, surface_labels
from sim.world_io import load_world
from sim.worlds.catalog import world_path

U8 = npt.NDArray[np.uint8]
F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class ViewpointConfig:
    """Where the camera is put."""

    height_m: tuple[float, float] = (0.9, 1.5)
    """Range of the drone's centre height (m)."""
    tilt_sd_deg: float = 2.5
    """Standard deviation of roll and pitch (deg)."""
    max_tilt_deg: float = 6.0
    """Roll and pitch are clipped to +- this (deg)."""
    min_clearance_m: float = 0.35
    """Least distance from the drone's centre to any obstacle (m)."""
    near_clearance_m: float = 1.0
    """``near`` views have a clearance of at most this (m)."""
    look_distance_m: tuple[float, float] = (0.5, 4.0)
    """Range of the distance to the obstacle a ``look`` view faces (m, from its nearest surface)."""
    look_yaw_sd_deg: float = 15.0
    """How far a ``look`` view may point off its target (deg, 1 sd)."""
    kind_weights: tuple[float, float, float] = (0.4, 0.3, 0.3)
    """Mix of ``free``, ``near`` and ``look`` views."""
    walk_s: tuple[float, float] = (0.2, 2.0)
    """People walk this long (s) between two views."""
    max_tries: int = 400
    """Rejection-sampling attempts per view before falling back to a ``free`` view."""


class View(NamedTuple):
    """One exported pair and where it came from."""

    rgb: U8
    """(S, S, 3) uint8."""
    depth_m: F32
    """(S, S) float32 metres, ``inf`` beyond range."""
    pose: tuple[float, float, float, float, float, float]
    """Drone x, y, z, roll, pitch, yaw."""
    kind: int
    aug: AugmentParams
    surface: U8
    """(S, S) uint8 labels (:mod:`sim.surfaces`), aligned with ``depth_m``."""
    extra: dict[str, Any] | None = None
    """Optional per-pair arrays (:data:`models.depth.dataset.EXTRA_DTYPES`), e.g. a randomised pair's ``valid``
    mask and camera."""


def view_rng(seed: int, split: str, world_index: int) -> np.random.Generator:
    """The generator of every draw for world ``world_index`` of split ``split`` (views are deterministic)."""
    return np.random.default_rng([seed, zlib.crc32(split.encode("utf-8")), world_index])


def _inside(sw: Any, point: npt.NDArray[np.float64]) -> bool:
    """Eight horizontal rays from ``point`` all hit an obstacle: inside the enclosure."""
    no_planes = np.zeros((0, 7), dtype=np.float64)
    for k in range(8):
        a = k * math.pi / 4.0
        hit = cast_ray(sw.grid, sw.crowd.primitives, no_planes, point, np.array([math.cos(a), math.sin(a), 0.0]),
                       500.0)
        if not math.isfinite(hit.t):
            return False
    return True


def _look_targets(world: Any) -> list[tuple[float, float, float]]:
    """(x, y, radius) of the static non-wall obstacles a ``look`` view may face."""
    out: list[tuple[float, float, float]] = []
    for b in world.boxes:
        if b.kind != "wall" and max(b.size[0], b.size[1]) < 4.0:
            out.append((b.center[0], b.center[1], 0.5 * math.hypot(b.size[0], b.size[1])))
    for c in world.cylinders:
        out.append((c.center[0], c.center[1], c.radius))
    return out


def _sample_pose(
    sw: Any, targets: list[tuple[float, float, float]], rng: np.random.Generator, cfg: ViewpointConfig
) -> tuple[tuple[float, float, float, float, float, float], int]:
    x0, x1, y0, y1 = sw.world.bounds()
    w = np.asarray(cfg.kind_weights, dtype=np.float64)
    kind = int(rng.choice(3, p=w / w.sum()))
    tilt = math.radians(cfg.tilt_sd_deg)
    lim = math.radians(cfg.max_tilt_deg)
    for attempt in range(cfg.max_tries * 2):
        k = kind if attempt < cfg.max_tries else 0
        z = float(rng.uniform(*cfg.height_m))
        if k == 2:
            people = sw.crowd.positions
            n_people = len(people)
            if n_people == 0 and not targets:
                k = 0
            else:
                pick = int(rng.integers(n_people + len(targets)))
                if pick < n_people:
                    tx, ty, tr = float(people[pick, 0]), float(people[pick, 1]), 0.25
                else:
                    tx, ty, tr = targets[pick - n_people]
                phi = float(rng.uniform(-math.pi, math.pi))
                r = tr + float(rng.uniform(*cfg.look_distance_m))
                x, y = tx + r * math.cos(phi), ty + r * math.sin(phi)
                yaw = phi + math.pi + float(rng.normal(0.0, math.radians(cfg.look_yaw_sd_deg)))
        if k != 2:
            x, y = float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))
            yaw = float(rng.uniform(-math.pi, math.pi))
        p = np.array([x, y, z], dtype=np.float64)
        d = sw.distance_to_obstacle(p)
        if d < cfg.min_clearance_m or (k == 1 and d > cfg.near_clearance_m):
            continue
        if not _inside(sw, p):
            continue
        roll = float(np.clip(rng.normal(0.0, tilt), -lim, lim))
        pitch = float(np.clip(rng.normal(0.0, tilt), -lim, lim))
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        return (x, y, z, roll, pitch, yaw), k
    raise DepthDatasetError(f"{sw.world.name}: no viewpoint with {cfg.min_clearance_m} m clearance found")


Pose = tuple[float, float, float, float, float, float]


def view_plans(
    sw: Any, n: int, rng: np.random.Generator, vcfg: ViewpointConfig, augment: AugmentConfig | None
) -> Iterator[tuple[int, Pose, int, AugmentParams]]:
    """``(k, pose, kind, augmentation)`` of the ``n`` views of the world in ``sw``, people walked to where
    view ``k`` sees them when it is yielded. Cheap (no rendering): an export that resumes at view ``k``
    replays the first ``k`` to reach the same state."""
    targets = _look_targets(sw.world)
    sw.reset_people(rng)
    for k in range(n):
        sw.crowd.step(float(rng.uniform(*vcfg.walk_s)), rng)
        pose, kind = _sample_pose(sw, targets, rng, vcfg)
        params = draw_params(rng, augment) if augment is not None else IDENTITY
        yield k, pose, kind, params


def world_views(
    world_name: str,
    n: int,
    rng: np.random.Generator,
    size: int = 128,
    augment: AugmentConfig | None = None,
    viewpoints: ViewpointConfig | None = None,
    camera: CameraModel | None = None,
    start: int = 0,
) -> Iterator[View]:
    """Views ``start..n-1`` of the ``n`` views of one world (augmented when ``augment`` is given), drawn from
    ``rng`` (the first ``start`` replayed unrendered)."""
    vcfg = viewpoints or ViewpointConfig()
    world = load_world(world_path(world_name))
    with SimulatedWorld(world, camera=camera) as sw:
        cam = sw.camera
        rays = sw.rays(cam.width, cam.height)
        static = static_surfaces(world)
        ids, geo = hit_buffers(cam.height, cam.width)  # every pixel is rewritten by each render
        for k, pose, kind, params in view_plans(sw, n, rng, vcfg, augment):
            if k < start:
                continue
            origin, rot = cam.pose_in_world(pose[:3], pose[3], pose[4], pose[5])
            rgb, depth = render_rgbd(sw.grid, sw.crowd.primitives, sw.planes, sw.light, origin, rot, rays,
                                     cam.max_depth_m, (ids, geo))
            r, d = augment_pair(rgb, depth, size, params)
            labels = geometric_labels(surface_labels(ids[..., 0], ids[..., 1], static), size, params)
            yield View(r, d, pose, kind, params, labels)
